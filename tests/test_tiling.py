"""Tiling is metric: a tile size in centimetres is centimetres on the garment, whatever the UV scale."""

import numpy as np
import pytest

from renderer.camera import top_down_camera
from renderer.garment import build_garment, load_garment
from renderer.material import Material, PanelLook, TilingTransform
from renderer.primitives import make_plane
from renderer.render_settings import RenderSettings

from conftest import ASSETS, checker


def _period_px(row: np.ndarray) -> float:
    """Dominant period of a 1-D signal from its spectrum peak, refined by parabolic interpolation."""
    x = row - row.mean()
    spectrum = np.abs(np.fft.rfft(x * np.hanning(len(x))))
    spectrum[:2] = 0
    k = int(np.argmax(spectrum))
    a, b, c = np.log(spectrum[k - 1:k + 2] + 1e-12)
    k_refined = k + 0.5 * (a - c) / (a - 2 * b + c)
    return len(x) / k_refined


def _render_albedo(renderer, garment, tiling, size_m):
    renderer.resize(1024, 1024)
    renderer.set_garment(garment)
    renderer.set_look_all(PanelLook(Material("checker", checker(256, 2)), tiling))
    return renderer.render_image(top_down_camera(size_m), RenderSettings(debug_view="albedo", background="color"))


@pytest.mark.parametrize("tile_cm,uv_scale", [(10.0, 1.0), (7.0, 1.0), (12.5, 3.7), (4.0, 0.21)])
def test_checker_period_matches_tile_size(renderer, tile_cm, uv_scale):
    plane = make_plane(1.0)
    # Same plane, UVs stretched: the measured metres-per-UV must cancel the stretch.
    garment = build_garment("plane", plane.positions, plane.normals, plane.uvs * uv_scale, plane.faces,
                            np.zeros(len(plane.faces), int), ["plane"])
    img = _render_albedo(renderer, garment, TilingTransform(tile_cm, tile_cm), 1.0)
    px_per_cm = img.shape[1] / 100.0
    for axis_img in (img[:, :, 0], img[:, :, 0].T):
        periods = [_period_px(axis_img[r]) for r in range(100, 1000, 150)]
        measured_cm = np.median(periods) / px_per_cm
        assert abs(measured_cm - tile_cm) / tile_cm < 0.02, f"period {measured_cm:.3f} cm for {tile_cm} cm tiles"


def test_anisotropic_tiles_and_rotation(renderer):
    img = _render_albedo(renderer, make_plane(1.0), TilingTransform(10.0, 5.0), 1.0)
    px_per_cm = img.shape[1] / 100.0
    assert abs(_period_px(img[512, :, 0]) / px_per_cm - 10.0) < 0.2
    assert abs(_period_px(img[:, 512, 0]) / px_per_cm - 5.0) < 0.1
    rotated = _render_albedo(renderer, make_plane(1.0), TilingTransform(10.0, 5.0, rotation_deg=90.0), 1.0)
    assert abs(_period_px(rotated[512, :, 0]) / px_per_cm - 5.0) < 0.1
    assert abs(_period_px(rotated[:, 512, 0]) / px_per_cm - 10.0) < 0.2


def test_tiling_change_is_a_uniform_update_only(renderer):
    from renderer.camera import orbit_camera

    renderer.set_garment(make_plane(1.0))
    look = PanelLook(Material("checker", checker(64, 2)), TilingTransform(10, 10))
    renderer.set_look_all(look)
    cam = orbit_camera(*renderer.garment.bounds, elevation_deg=60)
    first = renderer.render_image(cam, RenderSettings())
    uploads = renderer.texture_uploads
    look.tiling = TilingTransform(3.0, 6.0, rotation_deg=30, offset_cm=(1.0, 2.0))
    renderer.set_look_all(look)
    second = renderer.render_image(cam, RenderSettings())
    assert renderer.texture_uploads == uploads
    assert np.abs(first - second).mean() > 0.01          # and the picture did change


def test_garment_units_and_panels():
    tee = load_garment(ASSETS / "garments/gpg_tee/tee_sim.obj")
    width = tee.bounds[1][0] - tee.bounds[0][0]
    assert 0.55 < width < 0.65                           # 1 unit = 1/300 m from the pattern spec
    assert sorted(p.name for p in tee.panels) == sorted(["front", "back", "lfsleeve", "rfsleeve", "lbsleeve", "rbsleeve"])
    front = tee.panels[tee.panel_index("front")]
    assert 40 < front.size_cm[0] < 90 and 50 < front.size_cm[1] < 90
    suit = load_garment(ASSETS / "garments/makehuman_male_casualsuit01/male_casualsuit01.obj")
    height = suit.bounds[1][1] - suit.bounds[0][1]
    assert 1.3 < height < 1.6                            # decimetres detected
    for p in tee.panels + suit.panels:
        assert p.metres_per_uv > 0 and np.isfinite(p.metres_per_uv)


def test_plane_panel_is_measured_exactly():
    p = make_plane(0.8).panels[0]
    assert abs(p.cm_per_uv - 80.0) < 1e-6 and p.grain_deg == 0.0


@pytest.mark.parametrize("garment_name", ["plane", "tee"])
def test_numpy_tiling_matches_the_shader_per_pixel(renderer, garment_name):
    """renderer.tiling (used by export, the baker, the app and the synth) samples the material where the
    shader does: a smooth periodic texture rendered through the albedo view equals the texture looked up at
    tiling.tile_coordinates(tiling.panel_cm(uv)) for every garment pixel away from panel borders."""
    import cv2
    from renderer.camera import orbit_camera
    from renderer.tiling import panel_cm, tile_coordinates
    n = 16                                     # texels per tile: magnified, so no mip level blurs it
    y, x = (np.mgrid[0:n, 0:n] + 0.5) / n
    tex = np.stack([0.5 + 0.4 * np.cos(2 * np.pi * x), 0.5 + 0.4 * np.sin(2 * np.pi * y),
                    0.5 + 0.3 * np.cos(2 * np.pi * (x + y))], axis=-1).astype(np.float32)
    garment = make_plane(1.0) if garment_name == "plane" else load_garment(ASSETS / "garments/gpg_tee/tee_sim.obj")
    tiling = TilingTransform(7.0, 4.0, rotation_deg=30.0, offset_cm=(1.5, -2.0))
    renderer.resize(384, 384)
    renderer.set_garment(garment)
    renderer.set_look_all(PanelLook(Material("smooth", tex), tiling))
    camera = top_down_camera(1.0) if garment_name == "plane" else orbit_camera(*garment.bounds)
    img = renderer.render_image(camera, RenderSettings(debug_view="albedo", background="color"))
    gb = renderer.render_gbuffer(camera, 384, 384, with_uv=True)
    inner = cv2.erode((gb.panel >= 0).astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    same = np.ones_like(inner)
    for dy in (-2, 0, 2):                      # away from the border between two panels as well
        for dx in (-2, 0, 2):
            same &= np.roll(gb.panel, (dy, dx), axis=(0, 1)) == gb.panel
    ok = inner & same
    expected = np.zeros_like(img[:, :, :3])
    for i, panel in enumerate(garment.panels):
        m = ok & (gb.panel == i)
        if not m.any():
            continue
        t = tile_coordinates(panel_cm(gb.uv[m], panel), panel, tiling)
        # The texture's row 0 is v = 1 (images are stored top row first; pbr.glsl samples (t.x, 1 - t.y)).
        u, v = t[:, 0] % 1.0, (1.0 - t[:, 1]) % 1.0
        expected[m] = np.stack([0.5 + 0.4 * np.cos(2 * np.pi * u), 0.5 + 0.4 * np.sin(2 * np.pi * v),
                                0.5 + 0.3 * np.cos(2 * np.pi * (u + v))], axis=-1)
    assert ok.sum() > 2000
    err = np.abs(img[:, :, :3][ok] - expected[ok])
    assert np.median(err) < 0.01 and np.percentile(err, 99) < 0.05, (np.median(err), np.percentile(err, 99))


def test_a_print_at_angle_zero_reads_upright_on_every_panel():
    """On every panel of the tee, however the panel lies in the UV layout (the front is turned 127° there), a
    print's top (its +y: textures go up from their bottom row) points up the garment (world +Y) at rotation 0,
    it is not mirrored, and +30 turns it 30° counter-clockwise as seen from outside the garment."""
    import math
    from renderer.assets import DEFAULT_GARMENT
    from renderer.garment import load_garment
    from renderer.material import PrintDecal
    from renderer.tiling import print_coordinates
    garment = load_garment(DEFAULT_GARMENT)
    rgba = np.ones((8, 8, 4), np.float32)
    for panel in garment.panels:
        faces = garment.faces[panel.face_start:panel.face_start + panel.face_count]
        idx = np.unique(faces)
        cm = (garment.uvs[idx] - panel.uv_min) * panel.cm_per_uv
        fit, *_ = np.linalg.lstsq(np.column_stack([cm, np.ones(len(idx))]), garment.positions[idx], rcond=None)
        to_3d = fit[:2].T                                      # d(position) / d(cm), 3x2
        outward = garment.normals[idx].mean(axis=0)
        outward /= np.linalg.norm(outward)
        up = np.array([0.0, 1.0, 0.0]) - outward[1] * outward
        up /= np.linalg.norm(up)
        centre = cm.mean(axis=0)
        for rotation in (0.0, 30.0):
            decal = PrintDecal(rgba, center_cm=tuple(centre), size_cm=(10.0, 10.0), rotation_deg=rotation)
            p0 = print_coordinates(centre, panel, decal)
            step = np.column_stack([print_coordinates(centre + e, panel, decal) - p0 for e in np.eye(2)])
            print_up = to_3d @ np.linalg.solve(step, [0.0, 1.0])
            print_right = to_3d @ np.linalg.solve(step, [1.0, 0.0])
            print_up -= (print_up @ outward) * outward
            angle = math.degrees(math.atan2(np.cross(up, print_up) @ outward, up @ print_up))
            assert np.cross(print_right, print_up) @ outward > 0, (panel.name, "mirrored")
            assert abs(angle - rotation) < 8.0, (panel.name, rotation, angle)   # the grain is a least-squares fit


def test_the_picked_panel_is_outlined(renderer):
    """highlight_panel draws that panel with a rim in the selection colour: its pixels change, strongest at
    its silhouette, and every other panel's stay as they were."""
    from renderer.assets import DEFAULT_GARMENT
    from renderer.camera import orbit_camera
    garment = load_garment(DEFAULT_GARMENT)
    renderer.resize(256, 320)
    renderer.set_garment(garment)
    renderer.set_look_all(PanelLook(Material("grey", np.full((4, 4, 3), 0.5, np.float32)), TilingTransform(8, 8)))
    camera = orbit_camera(*garment.bounds)
    front = [p.name for p in garment.panels].index("front")
    plain = renderer.render_image(camera, RenderSettings(background="color"))
    picked = renderer.render_image(camera, RenderSettings(background="color", highlight_panel=front))
    changed = np.abs(picked - plain).max(axis=2) > 1e-3
    assert changed.mean() > 0.05                                         # the front covers much of the view
    warmer = (picked[..., 0] - picked[..., 2]) - (plain[..., 0] - plain[..., 2])
    assert warmer[changed].mean() > 0.05                                 # towards the orange selection colour
    back = [p.name for p in garment.panels].index("back")                # hidden behind the front from here
    behind = renderer.render_image(camera, RenderSettings(background="color", highlight_panel=back))
    assert (np.abs(behind - plain).max(axis=2) > 1e-3).mean() < 0.2 * changed.mean()
    np.testing.assert_array_equal(renderer.render_image(camera, RenderSettings(background="color")), plain)
