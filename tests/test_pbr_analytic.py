"""Analytic PBR maps: tileable from a tileable texture, unit normals in the OpenGL convention, priors, speed."""


import numpy as np
import pytest

from inference.extraction import PBRMaps
from inference.pbr_analytic import estimate_pbr
from inference.quilting import make_tileable
from inference.tileability import wrap_seam_ratio
from common.image_io import read_image, srgb_to_linear

from conftest import TEST_DATA

MAPS = ("albedo", "normal", "roughness", "metallic", "height")


def periodic_texture(size=256, seed=0, beta=1.0):
    """Exactly periodic, statistically even colour texture: filtered noise (1/f^beta) built in the Fourier
    domain, so every line of it, the wrap-around one included, is like any other."""
    rng = np.random.default_rng(seed)
    white = rng.normal(size=(size, size, 3))
    f = np.sqrt(np.fft.fftfreq(size)[:, None] ** 2 + np.fft.fftfreq(size)[None, :] ** 2)
    spectrum = np.fft.fft2(white, axes=(0, 1)) / (f + 1.0 / size)[:, :, None] ** beta
    img = np.real(np.fft.ifft2(spectrum, axes=(0, 1)))
    img = (img - img.mean(axis=(0, 1))) / img.std() * 0.12 + np.array([0.55, 0.45, 0.4])
    return np.clip(img, 0, 1).astype(np.float32)


def quilted_fabric():
    img = read_image(TEST_DATA / "materials" / "Fabric045" / "Fabric045_1K-JPG_Color.jpg")[100:356, 200:456, :3]
    return make_tileable(img, seed=1)[0]


def test_maps_shapes_ranges_and_types():
    tex = periodic_texture(200)[:, :180]
    maps = estimate_pbr(tex)
    assert isinstance(maps, PBRMaps)
    assert maps.albedo.shape == (200, 180, 3) and maps.normal.shape == (200, 180, 3)
    for name in ("roughness", "metallic", "height"):
        assert getattr(maps, name).shape == (200, 180)
    for name in MAPS:
        m = getattr(maps, name)
        assert m.dtype == np.float32 and np.isfinite(m).all()
        assert m.min() >= 0.0 and m.max() <= 1.0


def test_maps_are_shift_equivariant_so_they_tile_exactly():
    """A map of the rolled texture is the rolled map: no filter sees a border (wrap everywhere)."""
    tex = quilted_fabric()
    shift = (tex.shape[0] // 3, tex.shape[1] // 2 + 5)
    a = estimate_pbr(tex)
    b = estimate_pbr(np.roll(tex, shift, axis=(0, 1)))
    for name in MAPS:
        np.testing.assert_allclose(getattr(b, name), np.roll(getattr(a, name), shift, axis=(0, 1)), atol=2e-4,
                                   err_msg=name)


@pytest.mark.parametrize("source", ["periodic_noise", "quilted_fabric"])
def test_maps_keep_the_wrap_seam_ratio(source):
    tex = periodic_texture(256, seed=2) if source == "periodic_noise" else quilted_fabric()
    maps = estimate_pbr(tex)
    ratios = {name: wrap_seam_ratio(getattr(maps, name)) for name in MAPS}
    print(f"PBR wrap seams ({source}, input {wrap_seam_ratio(tex):.3f}): "
          + ", ".join(f"{k} {v:.3f}" for k, v in ratios.items()))
    if source == "periodic_noise":
        # every line of this input is alike, so every map's wrap line is like its interior
        for name, r in ratios.items():
            assert r <= 1.05, (name, r)
    else:
        # the detailed maps follow the input; roughness is a smooth local statistic whose single line varies
        # more with where the border falls (exactness is the equivariance test above)
        for name in ("albedo", "normal", "height"):
            assert ratios[name] <= 1.05 * max(1.0, wrap_seam_ratio(tex)), (name, ratios[name])
        assert ratios["metallic"] == 1.0


def test_normals_are_unit_vectors_pointing_out():
    maps = estimate_pbr(periodic_texture(128, seed=3), normal_strength=2.0)
    n = maps.normal.astype(np.float64) * 2.0 - 1.0
    np.testing.assert_allclose(np.linalg.norm(n, axis=2), 1.0, atol=1e-5)
    assert n[:, :, 2].min() > 0.0
    assert n[:, :, 2].mean() < 0.99                    # not flat


def test_normal_orientation_is_opengl_on_a_bump():
    """A bright round bump in the middle (bright = high): above it (toward row 0) the normal leans up the image
    (+V, green > 0.5), below it down, right of it +x (red > 0.5), left of it -x."""
    size, c = 128, 64
    yy, xx = np.mgrid[0:size, 0:size]
    bump = np.exp(-((xx - c) ** 2 + (yy - c) ** 2) / (2 * 4.0 ** 2))
    tex = np.repeat((0.3 + 0.5 * bump)[:, :, None], 3, axis=2).astype(np.float32)
    n = estimate_pbr(tex).normal
    d = 4
    assert n[c - d, c, 1] > 0.55 and n[c + d, c, 1] < 0.45         # green: up the image is +V
    assert n[c, c + d, 0] > 0.55 and n[c, c - d, 0] < 0.45         # red: right is +x
    assert abs(n[c - d, c, 0] - 0.5) < 0.02 and abs(n[c, c + d, 1] - 0.5) < 0.02
    assert estimate_pbr(tex).height[c, c] > 0.9                    # the bump is the highest point


def test_normal_strength_scales_the_relief():
    tex = periodic_texture(128, seed=4)
    flat = estimate_pbr(tex, normal_strength=0.0).normal
    np.testing.assert_allclose(flat, np.broadcast_to([0.5, 0.5, 1.0], flat.shape), atol=1e-6)
    tilt = [1.0 - (estimate_pbr(tex, normal_strength=s).normal[:, :, 2] * 2 - 1).mean() for s in (0.5, 1.0, 2.0)]
    assert tilt[0] < tilt[1] < tilt[2]


def test_roughness_prior_offset_and_metallic():
    tex = quilted_fabric()
    maps = estimate_pbr(tex)
    assert 0.7 <= maps.roughness.mean() <= 0.8
    assert maps.roughness.std() > 0.01                            # it does follow the texture
    shifted = estimate_pbr(tex, roughness_offset=-0.2, metallic=0.3)
    assert abs(shifted.roughness.mean() - (maps.roughness.mean() - 0.2)) < 0.01
    np.testing.assert_array_equal(shifted.metallic, np.full(tex.shape[:2], 0.3, np.float32))
    flat = estimate_pbr(np.full((64, 64, 3), 0.5, np.float32))
    np.testing.assert_allclose(flat.roughness, 0.75, atol=1e-6)
    np.testing.assert_allclose(flat.normal, np.broadcast_to([0.5, 0.5, 1.0], flat.normal.shape), atol=1e-6)


def test_albedo_is_mild_and_keeps_the_mean_colour():
    tex = quilted_fabric()
    albedo = estimate_pbr(tex).albedo
    mean_in = srgb_to_linear(tex).reshape(-1, 3).mean(axis=0)
    mean_out = srgb_to_linear(albedo).reshape(-1, 3).mean(axis=0)
    np.testing.assert_allclose(mean_out, mean_in, rtol=0.02)
    assert np.abs(albedo - tex).mean() < 0.03                     # the texture is already flat



def _tilt_deg(maps: PBRMaps) -> float:
    n = maps.normal * 2.0 - 1.0
    return float(np.degrees(np.arccos(np.clip(n[..., 2], -1.0, 1.0))).mean())


def test_a_prints_colours_are_not_read_as_relief_and_a_ribs_shading_is():
    """A flat print's stripes change colour and lightness together: the lightness its colours predict is the
    dye's, so its normal map stays nearly flat. A one-colour rib with the same lightness swing, which no
    colour explains, keeps its relief, and a white weave's faint tint in its grooves does not flatten it."""
    x = np.arange(128, dtype=np.float32)
    wave = (0.5 + 0.5 * np.sin(2 * np.pi * x / 8.0))[None, :, None] * np.ones((128, 1, 1), np.float32)
    navy, cream = np.array([0.10, 0.15, 0.40], np.float32), np.array([0.85, 0.80, 0.65], np.float32)
    print_ = navy + (cream - navy) * wave                                    # striped print, sRGB
    grey = np.array([0.45, 0.45, 0.45], np.float32)
    luminance = (print_ * np.array([0.2126, 0.7152, 0.0722], np.float32)).sum(axis=2, keepdims=True)
    rib = grey / grey.mean() * luminance                                     # the same lightness, one colour
    tinted = np.clip(rib * (1.0 + 0.004 * (wave - 0.5) * np.array([1.0, 0.0, -1.0], np.float32)), 0, 1)
    flat, ridged, white = estimate_pbr(print_), estimate_pbr(rib), estimate_pbr(tinted)
    assert _tilt_deg(ridged) > 15.0
    assert _tilt_deg(flat) < 0.2 * _tilt_deg(ridged), (_tilt_deg(flat), _tilt_deg(ridged))
    assert abs(_tilt_deg(white) - _tilt_deg(ridged)) < 0.5


def test_height_from_normals_inverts_normals_from_height():
    """Integrating a normal map on the torus gives back the height it came from, up to its mean."""
    from inference.pbr_analytic import height_from_normals, normals_from_height
    rng = np.random.default_rng(3)
    height = np.real(np.fft.ifft2(np.fft.fft2(rng.standard_normal((48, 80))) *
                                  np.exp(-0.5 * (np.fft.fftfreq(48)[:, None] ** 2 + np.fft.fftfreq(80) ** 2) / 0.01)))
    height = (0.2 * height / height.std()).astype(np.float32)
    normal = normals_from_height(height, 2.0)
    back = height_from_normals(normal, 2.0)
    assert np.abs(back - (height - height.mean())).max() < 1e-3 * float(np.ptp(height)) + 1e-4
    assert np.abs(normals_from_height(back, 2.0) - normal).max() < 1e-4
