"""The analytic texture is put in the flat render's light: one linear gain from the photo's white level,
with a shoulder that keeps the order of the highlights; the level read from the garment in the photo."""

import numpy as np
import pytest

from common.image_io import linear_to_srgb, srgb_to_linear
from inference.extraction import ExtractionError, ExtractOptions
from inference.flat_light import (FLAT_WHITE, LIT_WHITE, PHOTO_WHITE, PHOTO_WHITE_RANGE, SHOULDER_KNEE,
                                  crop_photo_white, garment_lit_level, highlight_shoulder, to_flat_light)


def test_a_mid_grey_gains_the_ratio_of_the_whites():
    grey = np.full((8, 8, 3), linear_to_srgb(np.float32(0.2)), np.float32)
    out = srgb_to_linear(to_flat_light(grey, photo_white=0.5))
    assert np.allclose(out, 0.4, atol=2e-3)
    assert np.array_equal(to_flat_light(grey, photo_white=FLAT_WHITE), grey)


def test_highlights_keep_their_order_below_one():
    levels = np.linspace(0.0, 3.0, 301, dtype=np.float32)
    out = highlight_shoulder(levels)
    assert np.array_equal(out[levels <= SHOULDER_KNEE], levels[levels <= SHOULDER_KNEE])
    assert np.all(np.diff(out) > 0) and out.max() < 1.0
    # Slope 1 at the knee: no kink where the shoulder starts.
    step = 1e-3
    assert abs((highlight_shoulder(np.float32(SHOULDER_KNEE + step)) - SHOULDER_KNEE) / step - 1.0) < 1e-2


def test_a_pale_weave_keeps_its_detail_where_a_clip_would_flatten_it():
    rng = np.random.default_rng(0)
    weave = np.clip(0.7 + 0.08 * rng.standard_normal((32, 32, 1)), 0, 1).repeat(3, axis=2).astype(np.float32)
    srgb = linear_to_srgb(weave)
    out = srgb_to_linear(to_flat_light(srgb, photo_white=0.6))
    clipped = np.clip(weave / 0.6, 0, 1)
    assert (clipped >= 1.0).mean() > 0.5                      # a clip makes most of the weave one white
    assert out.max() < 1.0
    rank = lambda v: np.argsort(np.argsort(v.ravel()))
    assert np.corrcoef(rank(out[..., 0]), rank(weave[..., 0]))[0, 1] > 0.999   # the weave's order kept


def test_the_photo_white_option_is_checked_and_defaults_to_the_photos_own():
    assert ExtractOptions().photo_white is None
    assert ExtractOptions(photo_white=np.float32(0.5)).photo_white == 0.5
    for bad in (0.0, -1.0, float("nan"), 10.0, "bright"):
        with pytest.raises(ExtractionError, match="photo white"):
            ExtractOptions(photo_white=bad)
    with pytest.raises(ValueError, match="positive"):
        to_flat_light(np.zeros((2, 2, 3), np.float32), photo_white=0.0)


def test_extract_puts_the_analytic_texture_in_the_flat_light():
    from inference.pipeline import extract
    from inference.region import Region
    rng = np.random.default_rng(1)
    cell = (rng.random((16, 16, 3)) * 0.3 + 0.2).astype(np.float32)
    photo = np.tile(cell, (12, 12, 1))
    region = Region.box(16, 16, 160, 160)
    as_photo = extract(photo, region, ExtractOptions(photo_white=FLAT_WHITE, pbr=False), estimate_scale=False)
    flat = extract(photo, region, ExtractOptions(photo_white=0.5, pbr=False), estimate_scale=False)
    gain = srgb_to_linear(flat.texture).mean() / srgb_to_linear(as_photo.texture).mean()
    assert abs(gain - 2.0) < 0.05
    assert flat.info["photo_white"] == 0.5


def _garment_photo(shade_of_the_fold: float):
    """A 320x320 photo: a check fabric over the middle 240x240 (the garment), lit at 1 on its left half and
    at shade_of_the_fold on its right; a mid-grey background. Returns (photo, mask, lit box, shaded box)."""
    rng = np.random.default_rng(2)
    cell = linear_to_srgb((rng.random((16, 16, 3)) * 0.3 + 0.15).astype(np.float32))
    fabric = srgb_to_linear(np.tile(cell, (15, 15, 1)))
    fabric[:, 120:] *= shade_of_the_fold
    photo = np.full((320, 320, 3), 0.5, np.float32)
    photo[40:280, 40:280] = linear_to_srgb(fabric * LIT_WHITE)    # the lit side at LIT_WHITE
    mask = np.zeros((320, 320), bool)
    mask[40:280, 40:280] = True
    return photo, mask, (48, 64, 96, 96), (176, 64, 96, 96)


def test_a_crop_in_a_folds_shadow_gets_the_gain_the_lit_side_needs_less_of():
    from inference.pipeline import extract
    from inference.region import Region
    photo, mask, lit, shaded = _garment_photo(shade_of_the_fold=0.4)
    results = [extract(photo, Region.box(*box), ExtractOptions(pbr=False), estimate_scale=False, garment_mask=mask)
               for box in (lit, shaded)]
    assert all(r.info["photo_white_from"] == "garment" for r in results)
    levels = [float(srgb_to_linear(r.texture).mean()) for r in results]
    # Both tiles show the same fabric at the same level, as the flat render does; the constant white (the
    # crop's own exposure kept) leaves the shaded tile at 0.4 of the lit one.
    assert abs(levels[1] / levels[0] - 1.0) < 0.05
    constant = [extract(photo, Region.box(*box), ExtractOptions(pbr=False, photo_white=PHOTO_WHITE),
                        estimate_scale=False) for box in (lit, shaded)]
    assert abs(float(srgb_to_linear(constant[1].texture).mean() / srgb_to_linear(constant[0].texture).mean())
               - 0.4) < 0.05
    assert constant[0].info["photo_white_from"] == "option"
    # The lit tile's level: the fabric's at FLAT_WHITE (its mean over the lit percentile's share).
    fabric = srgb_to_linear(photo[64:160, 48:144]).mean() / LIT_WHITE
    assert abs(levels[0] / fabric - 1.0) < 0.1


def test_only_the_crops_fabric_gives_the_lit_level():
    # A portrait: the mask holds the dark jacket the crop is cut from and a white shirt and a face, far
    # brighter; the jacket's lit level is the jacket's alone.
    photo, mask, lit, shaded = _garment_photo(shade_of_the_fold=0.4)
    jacket = photo[64:160, 48:144]
    alone = garment_lit_level(photo, mask, jacket)
    portrait = photo.copy()
    portrait[200:280, 40:280] = linear_to_srgb(np.float32([0.85, 0.85, 0.85]))    # a white shirt
    portrait[170:200, 40:120] = linear_to_srgb(np.float32([0.60, 0.38, 0.28]))    # skin
    x, y, w, h = shaded
    crop = portrait[y:y + h, x:x + w]
    assert garment_lit_level(portrait, mask, crop) == pytest.approx(alone, rel=0.05)
    assert garment_lit_level(portrait, mask) > 3 * alone           # the whole mask's level is the shirt's


def test_without_a_garment_mask_the_fitted_constant_is_used_and_the_range_holds():
    from inference.pipeline import extract
    from inference.region import Region
    photo, mask, lit, _ = _garment_photo(shade_of_the_fold=0.4)
    r = extract(photo, Region.box(*lit), ExtractOptions(pbr=False), estimate_scale=False)
    assert r.info["photo_white_from"] == "default" and r.info["photo_white"] == PHOTO_WHITE
    assert garment_lit_level(photo, np.zeros_like(mask)) is None
    assert crop_photo_white(photo[64:160, 48:144], None) == PHOTO_WHITE
    # A mask that misses the garment (on the bright background only) cannot blow the tile out.
    lo, hi = PHOTO_WHITE_RANGE
    assert crop_photo_white(photo[64:160, 48:144] * 0.01, 0.9) == lo
    assert crop_photo_white(photo[64:160, 48:144], 1e-3) == hi
    with pytest.raises(ValueError, match="mask"):
        garment_lit_level(photo, mask[:10])


def test_a_mask_that_misses_the_box_does_not_set_its_level():
    """An automatic mask of a portrait can hold the face and the flag and miss the dark jacket the box is on;
    the same colours, brighter, elsewhere in that mask would then give the crop a gain of 4 and turn the navy
    grey-blue. Where the mask covers under half the box, the fitted constant is used."""
    from inference.flat_light import MIN_BOX_ON_MASK, box_share_on_mask
    from inference.pipeline import extract
    from inference.region import Region
    photo, _, _, shaded = _garment_photo(shade_of_the_fold=1.0)
    portrait = photo.copy()
    portrait[40:62, 40:280] = linear_to_srgb(np.clip(srgb_to_linear(photo[40:62, 40:280]) * 3.5, 0, 1))
    elsewhere = np.zeros(photo.shape[:2], bool)
    elsewhere[40:62, 40:280] = True                # the mask: only the brighter band, not the box's rows
    box = Region.box(*shaded)
    assert box_share_on_mask(elsewhere, box.corners()) == 0.0
    r = extract(portrait, box, ExtractOptions(pbr=False), estimate_scale=False, garment_mask=elsewhere)
    assert r.info["photo_white_from"] == "default" and r.info["photo_white"] == PHOTO_WHITE
    # the level that band would have set: the bottom of the range, a gain of 4
    crop = portrait[64:160, 176:272]
    assert crop_photo_white(crop, garment_lit_level(portrait, elsewhere, crop)) == PHOTO_WHITE_RANGE[0]
    # the share itself: whole, half and a turned quad
    full = np.zeros((200, 200), bool)
    full[:, :100] = True
    assert box_share_on_mask(full, Region.box(10, 10, 60, 60).corners()) == 1.0
    assert abs(box_share_on_mask(full, Region.box(70, 20, 60, 60).corners()) - 0.5) < 0.05
    diamond = Region.from_quad([(100, 20), (160, 80), (100, 140), (40, 80)])
    assert abs(box_share_on_mask(full, diamond.corners()) - 0.5) < 0.05
    assert box_share_on_mask(full, Region.box(300, 300, 20, 20).corners()) == 0.0
    assert MIN_BOX_ON_MASK == 0.5


def test_a_print_comes_out_in_the_flat_light_as_its_fabric_does():
    """A pale print on a dark garment: its colour is put in the flat render's light by the garment's level,
    read from the fabric around it, as a texture of that fabric is; it kept the photo's exposure (0.72 of its
    albedo here) and sat darker beside the fabric's texture in the viewport."""
    from inference.pipeline import extract
    from inference.region import Region
    photo = np.full((320, 320, 3), 0.5, np.float32)
    fabric = np.full((240, 240, 3), 0.06, np.float32)                 # navy-ish, linear albedo
    fabric[..., 2] = 0.12
    fabric[100:140, 70:170] = 0.6                                    # the print: a pale bar, albedo 0.6
    photo[40:280, 40:280] = linear_to_srgb(fabric * LIT_WHITE)       # lit as the dev set's garments are
    mask = np.zeros((320, 320), bool)
    mask[40:280, 40:280] = True
    r = extract(photo, Region.box(90, 120, 140, 80), ExtractOptions(kind="print", pbr=False),
                estimate_scale=False, garment_mask=mask)
    assert r.info["photo_white_from"] == "garment"
    assert r.info["photo_white"] == pytest.approx(LIT_WHITE, rel=0.05)
    rgba = r.print_rgba
    opaque = rgba[..., 3] > 0.99
    assert opaque.mean() > 0.3
    level = float(np.median(srgb_to_linear(rgba[..., :3][opaque]) @ np.float32([0.2126, 0.7152, 0.0722])))
    assert level == pytest.approx(0.6, rel=0.06)


def test_the_normal_map_keeps_the_relief_the_shoulder_compresses():
    from inference.flat_light import shoulder_inverse, to_photo_light
    from inference.pipeline import estimate_pbr
    levels = np.linspace(0.0, 0.995, 200, dtype=np.float32)
    assert np.allclose(highlight_shoulder(shoulder_inverse(levels)), levels, atol=1e-4)
    rng = np.random.default_rng(4)
    yy, xx = np.mgrid[0:128, 0:128]
    ribs = 0.55 + 0.12 * np.sin(2 * np.pi * xx / 8) + 0.02 * rng.standard_normal((128, 128))
    photo_tile = linear_to_srgb(np.repeat(ribs[:, :, None], 3, axis=2).astype(np.float32))
    flat = to_flat_light(photo_tile, photo_white=0.5)            # most of the ribs above the knee
    assert np.allclose(to_photo_light(flat, 0.5), photo_tile, atol=2e-3)
    options = ExtractOptions(pbr_estimator="analytic")
    # The ribs' slopes, bright crests and dark troughs alike, as the photo's levels give them: with the
    # photo_white the texture was put in the flat light with, the normal map is the photo's; without, the
    # shoulder flattens the crests against the troughs.
    as_photo = estimate_pbr(photo_tile, options).normal
    kept = estimate_pbr(flat, options, photo_white=0.5).normal
    compressed = estimate_pbr(flat, options).normal
    error = lambda n: float(np.abs(n[..., 0] - as_photo[..., 0]).mean())
    assert error(kept) < 0.2 * error(compressed)
