"""The analytic flattening backend and its parts: delighting, lattice finding, period cuts, quilting."""

import threading
import time

import cv2
import numpy as np
import pytest

from inference.backends.analytic import SEAM_TO_CLOSE, AnalyticBackend, close_wrap_seam, output_size
from inference.delighting import delight, luminance
from inference.extraction import CancelToken, Cancelled
from inference.lattice import Lattice, cut_period_tile, find_lattice, rectangular_cell, resize_periodic
from inference.print_alpha import alpha_and_colour, print_from_generated
from inference.quilting import make_tileable
from inference.tileability import wrap_seam_ratio
from common.image_io import linear_to_srgb, read_image, srgb_to_linear

from conftest import ASSETS, TEST_DATA

MATERIALS = (TEST_DATA / "materials", ASSETS / "materials")      # 1K colour maps


# ----------------------------------------------------------------------------- inputs
def lattice_texture(a, b, size=(256, 256), seed=0, noise=0.04):
    """A colour pattern that repeats exactly on the lattice (a, b) (dx, dy in px), with thread-scale harmonics
    (so neighbouring-pixel differences are about the same everywhere) and per-pixel noise that does not repeat."""
    h, w = size
    inv = np.linalg.inv(np.array([a, b], np.float64).T)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    st = inv @ np.stack([xx.ravel(), yy.ravel()])
    s, t = st[0].reshape(h, w), st[1].reshape(h, w)
    tau = 2 * np.pi
    base = (0.5 + 0.16 * np.cos(tau * s) + 0.12 * np.cos(tau * t) + 0.07 * np.cos(tau * (s + t) + 0.7)
            + 0.05 * np.cos(tau * 5 * s + 0.3) + 0.05 * np.cos(tau * 6 * t + 1.1)
            + 0.12 * np.exp(-(((s % 1) - 0.3) ** 2 + ((t % 1) - 0.6) ** 2) / 0.01))
    rgb = np.stack([base, 0.8 * base + 0.1, 0.6 * base + 0.15 * np.cos(tau * t) ** 2], -1)
    rgb = rgb + np.random.default_rng(seed).normal(0, noise, rgb.shape)
    return np.clip(rgb, 0, 1).astype(np.float32)


def shading_field(size, strength=1.0):
    """Smooth multiplicative shading: a gradient plus a broad fold, about 0.45..1.1."""
    h, w = size
    yy, xx = np.mgrid[0:h, 0:w] / max(h, w)
    return (1.0 - 0.4 * strength * xx + 0.25 * strength * np.sin(2.5 * yy + 0.5) * np.cos(1.7 * xx)).astype(
        np.float32)


def shade(img_srgb, field):
    return linear_to_srgb(srgb_to_linear(img_srgb) * field[:, :, None])


def rotate(v, degrees):
    t = np.deg2rad(degrees)
    return np.array([np.cos(t) * v[0] - np.sin(t) * v[1], np.sin(t) * v[0] + np.cos(t) * v[1]])


def material(name, crop=None):
    path = next(m / name / f"{name}_1K-JPG_Color.jpg" for m in MATERIALS if (m / name).is_dir())
    img = read_image(path)[:, :, :3]
    return img if crop is None else img[crop]


def tweed_tile():
    """A procedural tweed whose repeat is its 96 px tile (irregular slubbed yarns, no shorter period)."""
    from inference.synth.textiles import generate_textile
    return np.ascontiguousarray(np.asarray(generate_textile("tweed", 0, 96).albedo, np.float32)[:, :, :3])


def tiled_material(name, px, reps, crop, offset=(11, 7)):
    img = cv2.resize(material(name), (px, px), interpolation=cv2.INTER_AREA)
    big = np.tile(img, (reps, reps, 1))
    return np.ascontiguousarray(big[offset[0]:offset[0] + crop, offset[1]:offset[1] + crop])


def low_frequency_std(img_srgb, sigma=20):
    y = luminance(srgb_to_linear(img_srgb))
    blurred = cv2.GaussianBlur(y, (0, 0), sigma, borderType=cv2.BORDER_REFLECT101)
    return float(blurred.std() / blurred.mean())


def assert_tiles(ratios):
    """Wrap-seam ratios of n candidates. A single line's mean neighbour difference varies with where the tile's
    border falls: for an exactly periodic 160 px Fabric060 tile, rolled to 300 random places, the ratio was
    1.006 +- 0.084 (95th percentile 1.15). So the mean over the candidates must be <= 1.10 and none above 1.20
    (a cut-off crop of these textures gives 1.4-1.7, a random photo crop ~2.8)."""
    assert np.mean(ratios) <= 1.10 and max(ratios) <= 1.20, ratios


LATTICES = {
    "orthogonal": ((37.3, 0.0), (0.0, 29.6)),
    "rotated_10deg": (tuple(rotate((37.3, 0.0), 10)), tuple(rotate((0.0, 29.6), 10))),
    "sheared": ((40.2, 0.0), (14.7, 33.1)),
    "half_drop": ((42.0, 0.0), (21.0, 30.0)),
    "rotated_sheared": (tuple(rotate((40.2, 0.0), -10)), tuple(rotate((14.7, 33.1), -10))),
}


def lattice_error(found: Lattice, a, b):
    """Largest relative error of the true basis vectors expressed in the found lattice, and the area ratio."""
    true = np.array([a, b], np.float64)
    basis = np.array([found.a, found.b])
    coef = np.round(true @ np.linalg.inv(basis))
    err = np.linalg.norm(coef @ basis - true, axis=1) / np.linalg.norm(true, axis=1)
    return float(err.max()), float(abs(np.linalg.det(basis)) / abs(np.linalg.det(true)))


# ----------------------------------------------------------------------------- delighting
def test_delight_removes_shading_and_keeps_the_mean_colour():
    flat = material("Fabric045", (slice(100, 356), slice(200, 456)))
    shaded = shade(flat, shading_field(flat.shape[:2]))
    out = delight(shaded)
    before, after = low_frequency_std(shaded), low_frequency_std(out)
    assert after < 0.3 * before, (before, after)
    mean_in = srgb_to_linear(shaded).reshape(-1, 3).mean(axis=0)
    mean_out = srgb_to_linear(out).reshape(-1, 3).mean(axis=0)
    np.testing.assert_allclose(mean_out, mean_in, rtol=0.02)
    # The colour's balance is kept: a near-white fabric stays near-white (no tint from the division).
    white = shade(np.full((200, 240, 3), 0.92, np.float32), shading_field((200, 240)))
    w_out = srgb_to_linear(delight(white)).reshape(-1, 3)
    assert np.ptp(w_out.mean(axis=0)) < 0.005
    assert w_out.std(axis=0).max() < 0.02          # and it is flat now


def test_delight_is_gentle_on_flat_input():
    flat = material("Fabric045", (slice(100, 356), slice(200, 456)))
    out = delight(flat)
    assert np.abs(out - flat).mean() < 0.01
    assert low_frequency_std(out) <= low_frequency_std(flat) + 0.002
    periodic = lattice_texture((37.3, 0.0), (0.0, 29.6))
    out = delight(periodic)
    assert np.abs(out - periodic).mean() < 0.02    # a strong pattern is not mistaken for shading


def test_delight_removes_a_plain_gradient():
    flat = lattice_texture((37.3, 0.0), (0.0, 29.6))
    yy, xx = np.mgrid[0:256, 0:256] / 256.0
    ramp = (1.1 - 0.6 * xx + 0.2 * yy).astype(np.float32)
    out = delight(shade(flat, ramp))
    assert low_frequency_std(out) < 0.25 * low_frequency_std(shade(flat, ramp))


# ----------------------------------------------------------------------------- lattice
@pytest.mark.parametrize("name", sorted(LATTICES))
def test_find_lattice_recovers_known_period_under_shading(name):
    a, b = LATTICES[name]
    img = delight(shade(lattice_texture(a, b), shading_field((256, 256))))
    found = find_lattice(img)
    assert found is not None
    err, area = lattice_error(found, a, b)
    assert err < 0.02, (found, err)
    assert abs(area - 1.0) < 0.02, (found, area)
    assert found.confidence > 0.8


def test_find_lattice_on_a_tiled_material():
    # Fabric048 is a grid of 8x8 cells per texture tile: the repeat found must divide the tile exactly.
    tile_px = 160
    img = tiled_material("Fabric048", tile_px, 3, 300)
    found = find_lattice(delight(img))
    assert found is not None and found.confidence > 0.6
    for v in (found.a, found.b):
        n = tile_px / np.linalg.norm(v)
        assert abs(n - round(n)) / round(n) < 0.02, (v, n)
    # A weave whose repeat is the texture tile (tweed, 96 px): found to 2 %.
    big = np.tile(tweed_tile(), (3, 3, 1))[13:269, 29:285]
    found = find_lattice(big)
    assert found is not None
    err, area = lattice_error(found, (96.0, 0.0), (0.0, 96.0))
    assert err < 0.02 and abs(area - 1) < 0.02


def test_find_lattice_reports_none_without_a_clear_repeat():
    rng = np.random.default_rng(1)
    assert find_lattice(rng.random((256, 256, 3)).astype(np.float32)) is None
    assert find_lattice(np.full((128, 128, 3), 0.5, np.float32)) is None
    assert find_lattice(material("Fabric045", (slice(100, 356), slice(200, 456)))) is None
    # A period longer than half the crop cannot be confirmed (fewer than two repeats).
    assert find_lattice(lattice_texture((150.0, 0.0), (0.0, 150.0))) is None


def test_find_lattice_on_stripes_puts_the_second_vector_along_them():
    x = np.arange(256)
    stripes = np.repeat((0.5 + 0.4 * np.cos(2 * np.pi * x / 23.3))[None, :, None], 256, 0).repeat(3, 2)
    found = find_lattice(stripes.astype(np.float32))
    assert found is not None and found.one_dimensional
    assert abs(np.linalg.norm(found.a) - 23.3) / 23.3 < 0.02
    assert abs(found.a @ found.b) < 1e-6 * np.linalg.norm(found.a) * np.linalg.norm(found.b) + 1e-9


def test_rectangular_cell_keeps_the_motif_undistorted_where_possible():
    half_drop = Lattice(np.array([42.0, 0.0]), np.array([21.0, 30.0]), 1.0)
    u, v, rect = rectangular_cell(half_drop)
    assert rect and np.allclose(u, [42, 0]) and np.allclose(v, [0, 60])
    diagonal = Lattice(np.array([8.0, 8.0]), np.array([-8.0, 8.0]), 1.0)   # keeps its orientation
    u, v, rect = rectangular_cell(diagonal)
    assert rect and np.allclose(u, [16, 0]) and np.allclose(v, [0, 16])
    sheared = Lattice(np.array([40.2, 0.0]), np.array([14.7, 33.1]), 1.0)
    assert not rectangular_cell(sheared)[2]


@pytest.mark.parametrize("name", ["orthogonal", "rotated_10deg", "sheared", "half_drop"])
def test_cut_period_tile_repeats(name):
    a, b = LATTICES[name]
    img = lattice_texture(a, b, noise=0.0)
    found = find_lattice(img)
    u, v, _ = rectangular_cell(found)
    one = cut_period_tile(img, found)
    assert abs(one.shape[1] - np.linalg.norm(u)) <= 1 and abs(one.shape[0] - np.linalg.norm(v)) <= 1
    # Two periods per side at an even size: the halves must be the same pixels (the cut is exactly k periods),
    # and the wrap-around lines look like the same lines one period inside. (A smooth motif's single line can
    # differ from the mean neighbour difference either way, so the plain wrap-seam ratio is not the check.)
    th, tw = 2 * int(round(np.linalg.norm(v))), 2 * int(round(np.linalg.norm(u)))
    tile = cut_period_tile(img, found, periods=(2, 2), size=(th, tw))
    assert np.abs(tile[:, :tw // 2] - tile[:, tw // 2:]).mean() < 0.004
    assert np.abs(tile[:th // 2] - tile[th // 2:]).mean() < 0.004
    col = np.abs(tile - np.roll(tile, 1, axis=1)).mean(axis=(0, 2))
    row = np.abs(tile - np.roll(tile, 1, axis=0)).mean(axis=(1, 2))
    assert abs(col[0] / col[tw // 2] - 1) < 0.1 and abs(row[0] / row[th // 2] - 1) < 0.1
    print(f"cut_period_tile {name}: wrap seam {wrap_seam_ratio(tile):.3f} "
          f"(wrap/inner same-phase line: x {col[0] / col[tw // 2]:.3f}, y {row[0] / row[th // 2]:.3f})")


def test_resize_periodic_keeps_a_tile_tileable():
    tile, _ = make_tileable(material("Fabric060", (slice(300, 556), slice(300, 556))), seed=0)
    for size in ((128, 100), (400, 333)):
        out = resize_periodic(tile, size)
        assert out.shape[:2] == size
        assert wrap_seam_ratio(out) <= 1.10


# ----------------------------------------------------------------------------- quilting
@pytest.mark.parametrize("name,crop", [("Fabric045", (slice(100, 356), slice(200, 456))),
                                       ("Fabric060", (slice(300, 556), slice(300, 556)))])
def test_quilting_makes_natural_textures_periodic(name, crop):
    img = material(name, crop)
    assert wrap_seam_ratio(img) > 1.3                 # the crop itself does not tile
    ratios = []
    for seed in range(3):
        tile, info = make_tileable(img, seed=seed)
        ratios.append(wrap_seam_ratio(tile))
        assert info["cut_ratio"] < 1.3                 # and the cuts inside are about as quiet
    print(f"quilting {name}: wrap seams {np.round(ratios, 3).tolist()}")
    assert_tiles(ratios)


def test_quilting_on_a_weave():
    crop = np.ascontiguousarray(np.tile(tweed_tile(), (3, 3, 1))[13:213, 29:229])     # 200 px, off the grid
    ratios = [wrap_seam_ratio(make_tileable(crop, seed=s)[0]) for s in range(3)]
    print(f"quilting tweed: wrap seams {np.round(ratios, 3).tolist()}")
    # a structured weave of 96 px yarn repeats: one line's difference varies with where the border falls
    assert np.mean(ratios) <= 1.10 and max(ratios) <= 1.3


def test_quilting_is_deterministic_and_seeds_differ():
    img = material("Fabric045", (slice(100, 356), slice(200, 456)))
    a, _ = make_tileable(img, seed=3)
    b, _ = make_tileable(img, seed=3)
    c, _ = make_tileable(img, seed=4)
    assert np.array_equal(a, b)
    assert a.shape != c.shape or not np.allclose(a, c)


def test_quilting_with_a_whole_period_leaves_an_exact_repeat_untouched():
    weave = tweed_tile()
    big = np.tile(weave, (2, 2, 1))[:96 + 20, :96 + 20]
    tile, info = make_tileable(big, tile_size=(96, 96), overlap=20, offset=(0, 0))
    assert info["cut_ratio"] < 1e-6 or np.allclose(tile, weave, atol=1e-6)
    np.testing.assert_allclose(tile, weave, atol=1e-6)


# ----------------------------------------------------------------------------- backend: textures
def _flatten(img, **kw):
    kw = {"kind": "texture", "samples": 3, "seed": 0, "steps": 20, "guidance": 1.5, **kw}
    return AnalyticBackend().flatten(img, **kw)


@pytest.mark.parametrize("name", ["rotated_10deg", "sheared"])
def test_backend_lattice_path_tiles(name):
    a, b = LATTICES[name]
    img = shade(lattice_texture(a, b, size=(300, 300)), shading_field((300, 300)))
    candidates, details = _flatten(img)
    assert details["method"] == "lattice"
    assert 0.5 < details["confidence"] <= 1.0
    assert len(details["lattice"]) == 2
    ratios = [wrap_seam_ratio(c) for c in candidates]
    print(f"backend lattice {name}: wrap seams {np.round(ratios, 3).tolist()}")
    for c in candidates:
        assert c.dtype == np.float32 and c.ndim == 3 and c.shape[2] == 3
        assert 128 <= min(c.shape[:2]) and max(c.shape[:2]) <= 1024
    assert_tiles(ratios)


def test_backend_lattice_path_on_a_tiled_material():
    img = tiled_material("Fabric048", 160, 2, 300)
    candidates, details = _flatten(img)
    assert details["method"] == "lattice"
    # the last of three samples is the whole crop made tileable (the crop may hold a bigger repeat)
    assert details["candidates"][-1]["method"] == "periodic" and details["candidates"][-1]["tile_fraction"] == [1, 1]
    assert details["scores"][-1] < details["scores"][0]
    for c, info in zip(candidates[:-1], details["candidates"][:-1]):
        assert info["cut_ratio"] < 1.2               # the repeats agree where the wrap seam was cut
        assert min(c.shape[:2]) >= 128
        # Whole 20 px grid cells out of the 300 px crop: the lattice is the grid's cell, or a multiple of it
        # where the material's variation repeats only there (its 160 px tile holds 8 x 8 cells).
        cells = np.asarray(info["tile_fraction"]) * 300 / 20
        np.testing.assert_allclose(cells, np.round(cells), rtol=0.02)
        assert np.all(np.round(cells) >= info["periods"])
    assert details["tile_fraction"] == details["candidates"][0]["tile_fraction"]
    # Printed only: on this grid (flat white cells, thin grey lines) a border along a grid line reads 1.5-2.5
    # and one through the white 0.2-0.4, whatever the tile's quality.
    print(f"backend lattice Fabric048 grid: wrap seams {[round(wrap_seam_ratio(c), 3) for c in candidates]}, "
          f"cut ratios {[round(i['cut_ratio'], 2) for i in details['candidates'][:-1]]}")


def test_backend_without_a_lattice_tiles():
    """No repeat: the first candidate is the whole delit crop made tileable (its periodic component, tile
    fraction 1), the others seam-cut quilting of part of it; every one tiles."""
    img = shade(material("Fabric060", (slice(300, 556), slice(300, 556))), shading_field((256, 256)))
    candidates, details = _flatten(img)
    assert details["method"] == "periodic" and details["lattice"] is None
    assert 0.0 < details["confidence"] <= 0.9
    assert details["candidates"][0]["tile_fraction"] == [1.0, 1.0]
    for c, info in zip(candidates[1:], details["candidates"][1:]):
        h, w = info["tile_size"]
        assert info["tile_fraction"] == [w / 256, h / 256] and 0.45 < w / 256 < 1 and 0.45 < h / 256 < 1
    ratios = [wrap_seam_ratio(c) for c in candidates]
    print(f"backend periodic + quilting Fabric060 (shaded): wrap seams {np.round(ratios, 3).tolist()}")
    assert_tiles(ratios)
    for c in candidates:
        assert 128 <= min(c.shape[:2]) and max(c.shape[:2]) <= 1024


def test_backend_without_a_lattice_on_an_unshaded_photo_crop():
    img = material("Fabric045", (slice(100, 356), slice(200, 456)))
    candidates, details = _flatten(img)
    assert details["method"] == "periodic"
    ratios = [wrap_seam_ratio(c) for c in candidates]
    print(f"backend periodic + quilting Fabric045: wrap seams {np.round(ratios, 3).tolist()}")
    assert_tiles(ratios)


@pytest.mark.parametrize("shape", [(16, 16, 3), (80, 90), (64, 64, 4), (40, 300, 3)])
def test_backend_accepts_odd_inputs(shape):
    img = np.random.default_rng(0).random(shape).astype(np.float32)
    for kind in ("texture", "print"):
        candidates, details = _flatten(img, kind=kind, samples=2)
        assert len(candidates) == 2 and 0.0 <= details["confidence"] <= 1.0
        for c in candidates:
            assert c.ndim == 3 and c.shape[2] == 3 and np.isfinite(c).all()
            assert max(c.shape[:2]) <= 1024 and (min(c.shape[:2]) >= 128 or max(c.shape[:2]) == 1024)


def test_backend_samples_are_distinct_and_reproducible():
    for img in (material("Fabric045", (slice(100, 356), slice(200, 456))),
                lattice_texture(*LATTICES["orthogonal"], size=(300, 300))):
        first, _ = _flatten(img, samples=4, seed=7)
        again, _ = _flatten(img, samples=4, seed=7)
        other, _ = _flatten(img, samples=4, seed=8)
        assert len(first) == 4
        for x, y in zip(first, again):
            assert np.array_equal(x, y)
        for i in range(4):
            for j in range(i + 1, 4):
                assert first[i].shape != first[j].shape or np.abs(first[i] - first[j]).mean() > 1e-3
        assert any(x.shape != y.shape or not np.array_equal(x, y) for x, y in zip(first, other))


def test_backend_cancel_is_prompt():
    img = material("Fabric045", (slice(100, 612), slice(200, 712)))
    token = CancelToken()
    token.cancel()
    with pytest.raises(Cancelled):
        _flatten(img, cancel=token)

    token = CancelToken()
    seen = []
    stamp = {}

    def progress(stage, done, total):
        seen.append(stage)
        if stage == "lattice" and "t" not in stamp:
            token.cancel()
            stamp["t"] = time.perf_counter()

    with pytest.raises(Cancelled):
        _flatten(img, cancel=token, progress=progress)
    assert time.perf_counter() - stamp["t"] < 1.5           # one stage's worth, even on a loaded machine
    assert "tile" not in seen                      # stopped before making any candidate


def test_backend_cancel_from_another_thread():
    img = material("Fabric045", (slice(0, 1024), slice(0, 1024)))
    token = CancelToken()
    timer = threading.Timer(0.05, token.cancel)
    timer.start()
    t0 = time.perf_counter()
    with pytest.raises(Cancelled):
        _flatten(img, samples=16, cancel=token)
    timer.join()
    assert time.perf_counter() - t0 < 4.0                   # 16 samples at 1024² take many times longer


def test_backend_progress_reports_stages():
    calls = []
    _flatten(lattice_texture(*LATTICES["orthogonal"]), samples=2, progress=lambda s, d, t: calls.append((s, d, t)))
    stages = [c[0] for c in calls]
    assert stages[0] == "delight" and "lattice" in stages and "tile" in stages
    assert calls[-1][1] == calls[-1][2]
    assert all(0 <= d <= t for _, d, t in calls)


def test_a_residual_wrap_seam_is_closed_and_a_tileable_tile_passes_unchanged():
    rng = np.random.default_rng(3)
    weave = lattice_texture((16, 0), (0, 16), size=(128, 128), seed=3).astype(np.float32)
    assert wrap_seam_ratio(weave) <= SEAM_TO_CLOSE
    assert close_wrap_seam(weave) is weave
    # A cut across a fold's drift: the levels ramp across the tile, so its border jumps.
    ramp = np.linspace(0.0, 0.25, 128, dtype=np.float32)[None, :, None]
    drifted = np.clip(weave * 0.7 + ramp + 0.01 * rng.standard_normal(weave.shape), 0, 1).astype(np.float32)
    assert wrap_seam_ratio(drifted) > 2.0
    closed = close_wrap_seam(drifted)
    assert wrap_seam_ratio(closed) <= 1.1
    # the weave inside is kept: only a smooth field changes
    high = lambda a: a - cv2.GaussianBlur(a, (0, 0), 3)
    assert np.abs(high(closed) - high(drifted))[8:-8, 8:-8].mean() < 0.01


def test_output_size_policy():
    assert output_size(256, 256) == (256, 256)
    assert output_size(64, 80) == (128, 160)
    assert output_size(2048, 1024) == (1024, 512)
    assert output_size(40, 2000) == (20, 1024)     # the cap wins over the floor


# ----------------------------------------------------------------------------- backend: prints
def _print_scene(print_rgb=(0.8, 0.1, 0.1), fabric_rgb=(0.85, 0.83, 0.80), size=256, seed=0):
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:size, 0:size] / float(size)
    mask = np.zeros((size, size), np.uint8)
    cv2.circle(mask, (100, 120), 45, 1, -1)
    cv2.rectangle(mask, (150, 60), (210, 90), 1, -1)
    cv2.putText(mask, "AB", (130, 200), cv2.FONT_HERSHEY_SIMPLEX, 2, 1, 6)
    gradient = (1 - 0.2 * xx)[:, :, None]
    img = np.where(mask[:, :, None] > 0, np.array(print_rgb) * gradient, np.array(fabric_rgb) * gradient)
    img = img + rng.normal(0, 0.015, img.shape)
    return np.clip(img, 0, 1).astype(np.float32), mask.astype(bool)


@pytest.mark.parametrize("print_rgb,fabric_rgb", [((0.8, 0.1, 0.1), (0.85, 0.83, 0.80)),
                                                 ((0.05, 0.05, 0.1), (0.9, 0.9, 0.9)),
                                                 ((0.95, 0.95, 0.9), (0.1, 0.15, 0.3))])
def test_backend_print_isolates_the_print_on_black(print_rgb, fabric_rgb):
    img, mask = _print_scene(print_rgb, fabric_rgb)
    candidates, details = _flatten(img, kind="print")
    assert details["method"] == "print" and details["confidence"] > 0.5
    for g in candidates:
        # (the second candidate would also take in large enclosed parts; the letters' counters are small)
        visible = alpha_and_colour(g, "released")[0] > 0.5
        iou = (visible & mask).sum() / (visible | mask).sum()
        assert iou > 0.85, iou
        far = cv2.dilate(mask.astype(np.uint8), np.ones((9, 9), np.uint8)) == 0
        assert g[far].max() < 1e-3                                   # the fabric is black
        rgba = print_from_generated(g)                               # and the alpha rule applies
        inside = rgba[:, :, 3] > 0.99
        assert inside.sum() > 0.8 * mask.sum()
        colour = rgba[:, :, :3][inside].mean(axis=0)
        assert np.abs(colour - np.array(print_rgb) * 0.9).max() < 0.12   # about the print's own colour
    assert not np.array_equal(candidates[0], candidates[2])


@pytest.mark.parametrize("side", [90, 1400])
def test_a_resized_print_has_no_dark_outline(side):
    """A white logo on a navy shirt in a crop that the output size enlarges (a short box) or shrinks: the
    colour and alpha are resampled apart, so the edge blends the logo's own white, not the black it is
    encoded on (resampled once encoded, the in-between values read as opaque and dark: a grey outline)."""
    img = np.empty((side, 2 * side, 3), np.float32)
    img[:] = (0.1, 0.15, 0.3)
    mask = np.zeros((side, 2 * side), np.uint8)
    cv2.putText(mask, "FAB", (side // 6, int(side * 0.75)), cv2.FONT_HERSHEY_SIMPLEX, side / 40, 1,
                max(2, side // 12))
    img[mask > 0] = (0.92, 0.92, 0.9)
    img += np.random.default_rng(0).normal(0, 0.01, img.shape).astype(np.float32)
    candidates, _ = _flatten(np.clip(img, 0, 1), kind="print", samples=1)
    assert candidates[0].shape[:2] != img.shape[:2]                # it was resized
    rgba = print_from_generated(candidates[0])
    opaque = rgba[:, :, 3] > 0.99
    level = rgba[:, :, :3].mean(axis=2)
    assert opaque.sum() > 100
    dark = opaque & (level < 0.5 * np.median(level[opaque]))
    assert dark.sum() < 0.005 * opaque.sum(), dark.sum() / opaque.sum()
    # the colour under the transparent pixels is the logo's too, so a viewer's mipmaps do not darken it
    assert rgba[:, :, :3][rgba[:, :, 3] < 0.01].mean() > 0.6 * np.median(level[opaque])


def test_a_prints_edge_pixels_are_unmixed_from_the_fabric():
    """A photo's pixels on a logo's edge are part logo and part shirt: they get the logo's colour and the share
    of it they hold as alpha, instead of their in-between colour at full alpha (a grey ring round a white
    logo on a navy shirt, whatever garment it is placed on)."""
    big = np.zeros((1024, 2048), np.uint8)
    cv2.putText(big, "FAB", (170, 770), cv2.FONT_HERSHEY_SIMPLEX, 25, 1, 90)
    cover = cv2.resize(big.astype(np.float32), (512, 256), interpolation=cv2.INTER_AREA)   # mixed at the edge
    navy, white = np.float32([0.1, 0.15, 0.3]), np.float32([0.92, 0.92, 0.9])
    img = navy * (1 - cover[:, :, None]) + white * cover[:, :, None]
    img += np.random.default_rng(1).normal(0, 0.01, img.shape).astype(np.float32)
    candidates, _ = _flatten(np.clip(img, 0, 1), kind="print", samples=1)
    assert candidates[0].shape[:2] == img.shape[:2]                # not resized: the edge is the photo's
    rgba = print_from_generated(candidates[0])
    level = rgba[:, :, :3].mean(axis=2)
    opaque = rgba[:, :, 3] > 0.99
    ring = opaque & (level < 0.8)                                  # the logo is 0.91 here, the shirt 0.17
    assert ring.sum() < 0.005 * opaque.sum(), ring.sum() / opaque.sum()
    soft = (rgba[:, :, 3] > 0.05) & (rgba[:, :, 3] < 0.95)
    assert soft.sum() > 0.05 * opaque.sum()                        # the edge is soft, in the logo's colour
    assert np.median(level[soft]) > 0.8


def test_backend_print_without_a_print_is_empty():
    yy, xx = np.mgrid[0:200, 0:200] / 200.0
    fabric = (np.array([0.6, 0.5, 0.4]) * (1 - 0.2 * xx)[:, :, None]
              + np.random.default_rng(0).normal(0, 0.01, (200, 200, 3)))
    candidates, details = _flatten(np.clip(fabric, 0, 1).astype(np.float32), kind="print", samples=1)
    assert details["confidence"] == 0.0
    from inference.print_alpha import EmptyPrintError
    with pytest.raises(EmptyPrintError):
        print_from_generated(candidates[0])

