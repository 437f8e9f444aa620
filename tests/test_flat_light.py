"""The analytic texture is put in the flat render's light: one linear gain from the photo's white level,
with a shoulder that keeps the order of the highlights."""

import numpy as np
import pytest

from common.image_io import linear_to_srgb, srgb_to_linear
from inference.extraction import ExtractionError, ExtractOptions
from inference.flat_light import FLAT_WHITE, PHOTO_WHITE, SHOULDER_KNEE, highlight_shoulder, to_flat_light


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


def test_the_photo_white_option_is_checked_and_defaults_to_the_fitted_level():
    assert ExtractOptions().photo_white == PHOTO_WHITE
    for bad in (0.0, -1.0, float("nan"), 10.0):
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
