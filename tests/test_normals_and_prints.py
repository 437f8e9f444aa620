"""Normal-map orientation (OpenGL vs DirectX) on a known bump, and print decals placed and clipped."""

import numpy as np
import pytest

from renderer.camera import top_down_camera
from renderer.material import Material, PanelLook, PrintDecal, TilingTransform
from renderer.primitives import make_plane
from renderer.render_settings import PunctualLight, RenderSettings, linear_measurement_settings


def bump_normal_map(size=128, convention="opengl") -> np.ndarray:
    """Encoded tangent-space normals of a Gaussian dome centred in the tile. +Y of the map = +V (up)."""
    y, x = np.mgrid[0:size, 0:size].astype(np.float64)
    cx = cy = (size - 1) / 2
    h = np.exp(-((x - cx) ** 2 + (y - cy) ** 2) / (2 * (size / 6) ** 2)) * size / 8
    dh_dx = np.gradient(h, axis=1)
    dh_dv = -np.gradient(h, axis=0)             # image rows go down, V goes up
    n = np.stack([-dh_dx, -dh_dv, np.ones_like(h)], axis=-1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    if convention == "directx":
        n[..., 1] = -n[..., 1]
    return (n * 0.5 + 0.5).astype(np.float32)


def _render_bump(renderer, normal_map, convention):
    renderer.resize(256, 256)
    renderer.set_garment(make_plane(1.0))
    mat = Material("bump", np.full((1, 1, 3), 0.8, np.float32), normal=normal_map, roughness=np.ones((1, 1)),
                   normal_convention=convention)
    renderer.set_look_all(PanelLook(mat, TilingTransform(100.0, 100.0)))     # one tile over the whole plane
    # Light from the top of the image (-Z, which is +V on the plane), grazing.
    light = PunctualLight("directional", direction=(0.0, -0.5, 1.0), intensity=3.0)
    return renderer.render_image(top_down_camera(1.0), linear_measurement_settings(ibl=False, light=light))[..., 0]


def test_opengl_normal_map_lit_from_above_is_bright_on_top(renderer):
    img = _render_bump(renderer, bump_normal_map(convention="opengl"), "opengl")
    top, bottom = img[80:120, 118:138].mean(), img[136:176, 118:138].mean()
    assert top > 1.3 * bottom, (top, bottom)


def test_directx_map_with_directx_flag_matches_opengl(renderer):
    gl = _render_bump(renderer, bump_normal_map(convention="opengl"), "opengl")
    dx = _render_bump(renderer, bump_normal_map(convention="directx"), "directx")
    assert np.abs(gl - dx).mean() < 0.01 * gl.mean()


def test_opengl_map_read_as_directx_is_inverted(renderer):
    wrong = _render_bump(renderer, bump_normal_map(convention="opengl"), "directx")
    top, bottom = wrong[80:120, 118:138].mean(), wrong[136:176, 118:138].mean()
    assert bottom > 1.3 * top


def _albedo_view(renderer, prints, size_px=500):
    renderer.resize(size_px, size_px)
    renderer.set_garment(make_plane(1.0))
    renderer.set_look_all(PanelLook(Material.solid("grey", (0.5, 0.5, 0.5)), TilingTransform(10, 10), prints))
    return renderer.render_image(top_down_camera(1.0), RenderSettings(debug_view="albedo", background="color"))


def _red_mask(img):
    return (img[..., 0] > 0.8) & (img[..., 1] < 0.3)


def _bbox_cm(mask, px_per_cm):
    rows, cols = np.nonzero(mask)
    # Image x -> panel cm x; image rows grow downwards, panel cm y (V) grows upwards.
    x0, x1 = cols.min() / px_per_cm, (cols.max() + 1) / px_per_cm
    y0, y1 = 100 - (rows.max() + 1) / px_per_cm, 100 - rows.min() / px_per_cm
    return x0, x1, y0, y1


def _red_print(h=20, w=40):
    rgba = np.zeros((h, w, 4), np.float32)
    rgba[..., 0] = 1.0
    rgba[..., 3] = 1.0
    return rgba


def test_print_is_placed_where_asked_and_not_repeated(renderer):
    decal = PrintDecal(_red_print(), center_cm=(30.0, 60.0), size_cm=(20.0, 10.0))
    img = _albedo_view(renderer, [decal])
    x0, x1, y0, y1 = _bbox_cm(_red_mask(img), 5.0)
    assert abs(x0 - 20) < 0.5 and abs(x1 - 40) < 0.5 and abs(y0 - 55) < 0.5 and abs(y1 - 65) < 0.5
    assert _red_mask(img).sum() == pytest.approx(20 * 10 * 25, rel=0.05)   # exactly one copy


def test_print_rotation_and_clipping_at_the_panel_edge(renderer):
    rotated = _albedo_view(renderer, [PrintDecal(_red_print(), center_cm=(50.0, 50.0), size_cm=(20.0, 10.0),
                                                 rotation_deg=90.0)])
    x0, x1, y0, y1 = _bbox_cm(_red_mask(rotated), 5.0)
    assert abs((x1 - x0) - 10) < 0.6 and abs((y1 - y0) - 20) < 0.6
    edge = _albedo_view(renderer, [PrintDecal(_red_print(), center_cm=(95.0, 50.0), size_cm=(20.0, 10.0))])
    x0, x1, _, _ = _bbox_cm(_red_mask(edge), 5.0)
    assert abs(x0 - 85) < 0.5 and x1 <= 100.0             # cut at the panel's edge
    assert not _red_mask(edge)[:, :10].any()               # and not wrapped round to the other side


def test_print_opacity_and_transparent_background(renderer):
    rgba = _red_print()
    rgba[:, :20, 3] = 0.0                                   # left half transparent
    img = _albedo_view(renderer, [PrintDecal(rgba, center_cm=(50.0, 50.0), size_cm=(40.0, 20.0), opacity=0.5)])
    left, right = img[245:255, 160:190], img[245:255, 310:340]
    assert np.allclose(left, 0.5, atol=0.02)               # fabric shows through the transparent part
    assert 0.6 < right[..., 0].mean() < 0.9 and right[..., 1].mean() < 0.45   # half-opaque red over grey
