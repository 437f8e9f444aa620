"""Procedural textiles: every family tiles, is deterministic and sane, and normals follow OpenGL (+Y = +V)."""

import json

import numpy as np
import pytest

from inference.synth import textiles as tx
from inference.synth.textiles import FAMILIES, RELIEF_FAMILIES, generate_textile, normal_from_height, random_textile
from inference.tileability import wrap_seam_ratio

SEEDS = (0, 1, 2)
SIZES = (256, 200)          # a power of two and a size that is not
REQUIRED = {"plaid", "gingham", "stripes", "pinstripe", "polka_dots", "houndstooth", "herringbone", "twill",
            "plain_weave", "stockinette", "rib_knit", "jacquard", "floral", "camouflage", "animal", "argyle",
            "chevron"}


@pytest.fixture(scope="module")
def made():
    return {(f, s, n): generate_textile(f, s, n) for f in FAMILIES for s in SEEDS for n in SIZES}


def test_registry():
    assert len(FAMILIES) >= 16 and len(set(FAMILIES)) == len(FAMILIES)
    assert REQUIRED <= set(FAMILIES)
    assert {"plain_weave", "twill", "herringbone", "houndstooth", "stockinette", "rib_knit"} <= RELIEF_FAMILIES
    assert RELIEF_FAMILIES <= set(FAMILIES)


@pytest.mark.parametrize("family", FAMILIES)
def test_every_family_tiles(made, family):
    for seed in SEEDS:
        for size in SIZES:
            t = made[family, seed, size]
            assert wrap_seam_ratio(t.albedo) <= 1.05, (seed, size, wrap_seam_ratio(t.albedo))
            if t.height is None:
                continue
            assert wrap_seam_ratio(t.height) <= 1.05, (seed, size)
            assert wrap_seam_ratio(t.roughness) <= 1.05, (seed, size)
            if family != "corduroy":
                # Yarn-scale relief varies at every pixel, so a phase slip at the border would look like
                # any pixel pair (ratio ~1). The border runs along yarn / stitch centres instead, where the
                # relief is mirror-symmetric: the seam must be much calmer than the interior.
                assert wrap_seam_ratio(t.height) <= 0.55, (seed, size, wrap_seam_ratio(t.height))
            # The normal map is the wrap-around derivative of the height, so it tiles exactly when the
            # height does. Its seam ratio is not held to 1.05: the border runs along yarn centres, where
            # the slope changes sign (for a sinusoidal relief that alone gives pi/2 there, while the
            # height's ratio is ~0), and no phase makes both ratios <= 1.05 for a sinusoid.
            np.testing.assert_array_equal(t.normal, normal_from_height(t.height, t.params["normal_strength"]))
            assert wrap_seam_ratio(t.normal) <= 2.0, (seed, size)


@pytest.mark.parametrize("family", ["plaid", "houndstooth", "tweed", "jacquard", "camouflage", "animal", "argyle",
                                    "chevron", "ikat"])
def test_seam_check_catches_a_non_tiling_crop(made, family):
    """Negative control: cutting a texture at an arbitrary size breaks its period, and the check sees it."""
    assert wrap_seam_ratio(made[family, 0, 256].albedo[:219, :219]) > 1.5


@pytest.mark.parametrize("family", sorted(RELIEF_FAMILIES - {"corduroy"}))
def test_relief_seam_check_catches_a_non_tiling_crop(made, family):
    for seed in SEEDS:
        assert wrap_seam_ratio(made[family, seed, 256].height[:219, :219]) > 0.6


def test_noise_and_cells_are_periodic():
    """The periodic helpers, exactly: shifting the noise's sampling by k pixels rolls it by k (wrap-around
    grid), and nearest-point distances (1-Lipschitz) change across the border no more than one pixel."""
    size = 200
    base = tx._field(np.random.default_rng(3), size, 5, 3, rough=0.4, warp=(0.0, 0.0))
    moved = tx._field(np.random.default_rng(3), size, 5, 3, rough=0.4, warp=(37 / size, 11 / size))
    np.testing.assert_allclose(moved, np.roll(base, (-11, -37), (0, 1)), atol=1e-4)
    f1, f2, _ = tx._worley(np.random.default_rng(4), size, 7)
    step = 7 / size * (1 + 1e-4)
    for f in (f1, f2):
        assert np.abs(f[:, 0] - f[:, -1]).max() <= step and np.abs(f[0] - f[-1]).max() <= step


def test_deterministic(made):
    for family in FAMILIES:
        a, b = made[family, 1, 200], generate_textile(family, 1, 200)
        for m in ("albedo", "height", "normal", "roughness"):
            x, y = getattr(a, m), getattr(b, m)
            assert (x is None) == (y is None) and (x is None or np.array_equal(x, y)), (family, m)
        assert a.params == b.params
        assert not np.array_equal(a.albedo, made[family, 2, 200].albedo), family


def test_ranges_dtypes_and_relief(made):
    for (family, seed, size), t in made.items():
        assert t.family == family and t.seed == seed
        assert t.albedo.shape == (size, size, 3) and t.albedo.dtype == np.float32
        assert 0.0 <= t.albedo.min() and t.albedo.max() <= 1.0 and np.isfinite(t.albedo).all()
        assert t.albedo.std() > 0.01, (family, seed)                              # not flat
        json.dumps(t.params)
        if family not in RELIEF_FAMILIES:
            assert t.height is None and t.normal is None and t.roughness is None
            continue
        assert t.height.shape == (size, size) and t.height.dtype == np.float32
        assert t.height.min() >= 0.0 and t.height.max() <= 1.0 and t.height.std() > 0.05
        assert t.normal.shape == (size, size, 3) and t.normal.dtype == np.float32
        n = t.normal * 2 - 1
        np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-3)
        assert n[..., 2].min() > 0.0
        assert t.roughness.shape == (size, size) and t.roughness.dtype == np.float32
        assert 0.5 <= t.roughness.min() and t.roughness.max() <= 0.95 and t.roughness.std() > 0.005
        # yarn tops (high) are a little smoother than the gaps (low)
        assert t.roughness[t.height > 0.7].mean() < t.roughness[t.height < 0.3].mean()


def test_normal_orientation_is_opengl():
    """Row 0 is the top of the texture (+V). A dome's upper flank faces +V (green > 0.5), its right flank
    +U (red > 0.5); a slope rising towards the top faces down the slope, -V (green < 0.5)."""
    size = 64
    y, x = np.mgrid[0:size, 0:size].astype(np.float32)
    dome = np.exp(-((x - 31.5) ** 2 + (y - 31.5) ** 2) / (2 * 8.0 ** 2))
    n = normal_from_height(dome, 4.0)
    assert n[16:28, 26:38, 1].mean() > 0.55 and n[36:48, 26:38, 1].mean() < 0.45
    assert n[26:38, 36:48, 0].mean() > 0.55 and n[26:38, 16:28, 0].mean() < 0.45
    ramp = normal_from_height(1 - y / size, 4.0)[2:-2]                      # higher towards row 0
    assert (ramp[..., 1] < 0.5).all() and np.allclose(ramp[..., 0], 0.5)
    # the same as the textbook normal of z = s*h with v = -row, away from the wrapped border
    s = 4.0
    gv, gu = np.gradient(dome)
    ref = np.stack([-s * gu, s * gv, np.ones_like(dome)], -1)
    ref /= np.linalg.norm(ref, axis=-1, keepdims=True)
    np.testing.assert_allclose((n * 2 - 1)[1:-1, 1:-1], ref[1:-1, 1:-1], atol=1e-5)


def test_normal_from_height_wraps_around():
    h = np.random.default_rng(0).random((40, 56)).astype(np.float32)
    np.testing.assert_array_equal(normal_from_height(np.roll(h, (7, -5), (0, 1)), 3.0),
                                  np.roll(normal_from_height(h, 3.0), (7, -5), (0, 1)))
    u = (np.arange(120) + 0.5) / 120
    wave = 0.5 + 0.5 * np.sin(2 * np.pi * (3 * u[None, :] + 2 * u[:, None]))
    assert abs(wrap_seam_ratio(normal_from_height(wave, 20.0)) - 1.0) < 0.05


def test_pinstripes_are_antialiased():
    """Sub-pixel lines keep their ink: every line of a tile carries about the same brightness, where a hard
    threshold would draw some 1 px, some 2 px wide and drop others."""
    for seed in range(12):
        t = generate_textile("pinstripe", seed, 300)
        if t.params["style"] != "single":
            continue
        k, ground = t.params["lines"], np.asarray(t.params["ground"])
        excess = np.abs(t.albedo - ground).sum(-1).mean(0)
        centres = ((np.arange(k) + 0.5) * 300 / k).astype(int)
        ink = np.array([excess[max(c - 4, 0):c + 5].sum() for c in centres])
        assert ink.std() / ink.mean() < 0.05, (seed, ink)


def test_arguments_and_odd_sizes():
    with pytest.raises(ValueError, match="plaid"):
        generate_textile("tartan-ish", 0)
    with pytest.raises(ValueError):
        generate_textile("plaid", 0, 16)
    for family in FAMILIES:
        for size in (37, 101):
            t = generate_textile(family, 5, size)
            assert t.albedo.shape == (size, size, 3) and wrap_seam_ratio(t.albedo) <= 1.05, (family, size)


def test_random_textile():
    a, b = random_textile(11, 64), random_textile(11, 64)
    assert a.family in FAMILIES and a.family == b.family and np.array_equal(a.albedo, b.albedo)
    assert len({random_textile(s, 32).family for s in range(40)}) >= 10
