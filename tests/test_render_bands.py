"""An image drawn in bands over several calls (the app's viewport spreads a frame over frames) is the image
drawn whole, and the output shows the image before it until the last band is drawn."""

import numpy as np
import pytest

from renderer.camera import orbit_camera
from renderer.garment import load_garment
from renderer.material import Material, PanelLook, TilingTransform
from renderer.render_settings import RenderSettings

from conftest import ASSETS, checker


@pytest.fixture()
def scene(gl_ctx):
    from renderer.scene_renderer import GarmentRenderer
    r = GarmentRenderer(gl_ctx, 200, 161, samples=4, output_dtype="f1")
    garment = load_garment(ASSETS / "garments" / "gpg_tee" / "tee_sim.obj")
    r.set_garment(garment)
    r.set_look_all(PanelLook(Material("checker", checker(64, 8, a=(0.1, 0.2, 0.6))), TilingTransform(3, 3)))
    yield r, orbit_camera(*garment.bounds), orbit_camera(*garment.bounds, azimuth_deg=50)
    r.release()


def _shown(r) -> np.ndarray:
    w, h = r.output_texture.size
    return np.frombuffer(r.output_texture.read(), np.uint8).reshape(h, w, 4).astype(np.int16)


@pytest.mark.parametrize("multisample,scale", [(True, 1.0), (False, 0.5), (False, 1.0)])
def test_bands_make_the_whole_image(scene, multisample, scale):
    r, camera, other = scene
    settings = RenderSettings()
    r.render_offscreen(other, settings, multisample=multisample, scale=scale)
    before = _shown(r)
    r.render_offscreen(camera, settings, multisample=multisample, scale=scale)
    whole = _shown(r)
    assert np.abs(whole - before).max() > 50                # the two views differ
    r.render_offscreen(other, settings, multisample=multisample, scale=scale)
    for k in range(3):
        r.render_offscreen(camera, settings, multisample=multisample, scale=scale, band=(k, 3))
        if k < 2:
            assert np.array_equal(_shown(r), before), f"band {k} showed before the image was complete"
    assert np.array_equal(_shown(r), whole)
    # A band out of turn (the others not drawn, or another image drawn in between) draws those before it.
    r.render_offscreen(other, settings, multisample=multisample, scale=scale)
    r.render_offscreen(camera, settings, multisample=multisample, scale=scale, band=(2, 3))
    assert np.array_equal(_shown(r), whole)
    r.render_offscreen(camera, settings, multisample=multisample, scale=scale, band=(0, 2))
    r.render_offscreen(other, settings, multisample=multisample, scale=scale)
    r.render_offscreen(camera, settings, multisample=multisample, scale=scale, band=(1, 2))
    assert np.array_equal(_shown(r), whole)


def test_a_band_that_does_not_exist_is_refused(scene):
    r, camera, _ = scene
    with pytest.raises(ValueError, match="band 3 of 3"):
        r.render_offscreen(camera, RenderSettings(), band=(3, 3))


def test_a_read_back_image_leaves_the_shown_one(scene):
    """render_image draws into the output texture not shown: the view keeps its image (the app's Match photo
    reads two probes of the garment), and a band sequence cut by it still ends in the whole image."""
    r, camera, other = scene
    settings = RenderSettings()
    r.render_offscreen(camera, settings, multisample=False, scale=0.5)
    shown, extent = _shown(r), r.output_extent
    r.render_image(other, RenderSettings(background="color"))
    assert np.array_equal(_shown(r), shown) and r.output_extent == extent
    r.render_offscreen(other, settings, multisample=False, band=(0, 2))
    r.render_image(camera, settings)
    r.render_offscreen(other, settings, multisample=False, band=(1, 2))
    banded = _shown(r)
    r.render_offscreen(other, settings, multisample=False)
    assert np.array_equal(banded, _shown(r))


def test_a_fast_frame_reads_the_environment_from_its_nearest_level_on_the_garment_only(scene):
    """A fast frame (the view moving) samples the prefiltered environment without blending two levels on the
    garment; the blurred background reads the same texture and keeps its blur exactly."""
    from renderer.assets import bundled_environments
    from renderer.environment import load_environment
    r, camera, _ = scene
    r.set_environment(load_environment(bundled_environments()[0]))
    r.set_look_all(PanelLook(Material("satin", np.full((4, 4, 3), 0.7, np.float32),
                                      roughness=np.full((4, 4), 0.5, np.float32)), TilingTransform(3, 3)))
    settings = RenderSettings(background="blurred", background_blur=0.5)   # between two levels
    garment = r.render_gbuffer(camera, *r.size).panel >= 0
    r.render_offscreen(camera, settings, multisample=False)
    fast = _shown(r)[::-1, :, :3]
    r._filter_materials(fast=False)                         # the same frame with trilinear reads everywhere
    r.render(r._offscreen.outputs[r._front].fbo_direct, camera, settings, viewport=(0, 0, *r.size))
    still = _shown(r)[::-1, :, :3]
    assert np.array_equal(fast[~garment], still[~garment])
    diff = np.abs(fast[garment] - still[garment])
    assert 0 < diff.max() <= 24 and diff.mean() < 2.0, (diff.max(), diff.mean())


def test_mipmap_variants_are_prepared_a_few_at_a_time(scene):
    """prepare_mipmaps builds each format and power-of-two variant once (the app: one a quiet frame), so that
    the driver's first-use compile of mipmap generation does not land in a frame that shows a new material."""
    r, _, _ = scene
    from renderer.scene_renderer import MIPMAP_VARIANT_SIZES
    variants = 2 * len(MIPMAP_VARIANT_SIZES)
    assert r.prepare_mipmaps(count=0)                       # nothing built yet, all left
    assert r.prepare_mipmaps(count=variants - 1)            # one left
    assert not r.prepare_mipmaps(count=5)                   # the last, and nothing more to do
    assert not r.prepare_mipmaps()


def test_the_paired_passes_are_each_pass_drawn_alone(gl_ctx):
    """The data builder's albedo and tile-coordinate passes, drawn once into two targets (or with the lit crop,
    into three), are the views drawn one at a time, code for code; a view with no pair draws alone."""
    from dataclasses import replace
    from renderer.scene_renderer import GarmentRenderer
    garment = load_garment(ASSETS / "garments" / "gpg_tee" / "tee_sim.obj")
    camera = orbit_camera(*garment.bounds, azimuth_deg=30)
    settings = RenderSettings(background="color", background_color=(0.2, 0.3, 0.4))
    r = GarmentRenderer(gl_ctx, 120, 97, samples=0, output_dtype="f1")
    try:
        r.set_garment(garment)
        r.set_look_all(PanelLook(Material("checker", checker(64, 8, a=(0.1, 0.2, 0.6))), TilingTransform(3, 3)))
        alone = {v: r.render_image_u8(camera, replace(settings, debug_view=v)) for v in ("albedo", "tiles")}
        paired = r.render_passes_u8(camera, settings, ("tiles", "albedo"))
        assert list(paired) == ["tiles", "albedo"]
        for view in ("albedo", "tiles"):
            assert paired[view].shape == (97, 120, 3)
            np.testing.assert_array_equal(paired[view], alone[view])
        assert paired["tiles"][..., :2].std() > 10 and paired["albedo"].std() > 10     # both drawn, and apart
        together = r.render_passes_u8(camera, settings, ("lit", "albedo", "tiles"))   # with the lit image too
        np.testing.assert_array_equal(together["lit"], r.render_image_u8(camera, settings))
        for view in ("albedo", "tiles"):
            np.testing.assert_array_equal(together[view], alone[view])
        r.resize(64, 48)                                             # the paired targets follow the size
        assert r.render_passes_u8(camera, settings, ("albedo", "tiles"))["tiles"].shape == (48, 64, 3)
        single = r.render_passes_u8(camera, settings, ("albedo",))
        np.testing.assert_array_equal(single["albedo"], r.render_image_u8(camera, replace(settings, debug_view="albedo")))
    finally:
        r.release()
