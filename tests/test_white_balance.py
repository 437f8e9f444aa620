"""White balance from a neutral the designer points at: a grey card under coloured light gives back the fabric's
own colour, which no estimate from the fabric alone can (a red fabric under white light and a grey one under red
light look alike)."""

import numpy as np
import pytest

from common.image_io import linear_to_srgb
from inference.evaluation.metrics import mean_colour_delta_e
from inference.extraction import ExtractionError, ExtractOptions
from inference.white_balance import environment_colour, neutral_at, neutral_gains, white_balanced

SUNSET = np.array([1.35, 0.95, 0.55], np.float32)          # linear RGB of a warm light, luminance about 1


def _scene(light=SUNSET):
    """A 200x200 sRGB photo: a red twill (left), a mid-grey card (right top), a white wall (right bottom),
    lit by `light`, and the same under a white light of equal luminance."""
    rng = np.random.default_rng(0)
    albedo = np.empty((200, 200, 3), np.float32)
    twill = 0.08 * np.sin(np.arange(200)[:, None] * 0.9 + np.arange(200)[None, :] * 0.9)
    albedo[:, :120] = np.array([0.55, 0.08, 0.07]) * (1 + twill[:, :120, None])
    albedo[:100, 120:] = 0.18
    albedo[100:, 120:] = 0.80
    albedo *= 1 + 0.01 * rng.standard_normal(albedo.shape).astype(np.float32)
    lum = float(light @ np.array([0.2126, 0.7152, 0.0722]))
    shot = linear_to_srgb(np.clip(albedo * light / lum * 0.9, 0, 1)).astype(np.float32)
    white = linear_to_srgb(np.clip(albedo * 0.9, 0, 1)).astype(np.float32)
    return shot, white


def test_a_grey_card_gives_back_the_fabrics_colour():
    shot, white = _scene()
    fabric = np.s_[20:180, 10:110]
    before = mean_colour_delta_e(shot[fabric], white[fabric])
    for point in ((160, 50), (160, 150)):                    # the grey card, then the white wall
        neutral = neutral_at(shot, *point)
        fixed = white_balanced(shot, neutral)
        after = mean_colour_delta_e(fixed[fabric], white[fabric])
        assert before > 15 and after < 1.5, (point, before, after)
        assert np.abs(fixed[120:, 130:190] - white[120:, 130:190]).max() < 0.03     # the wall white again


def test_neutral_gains_keep_luminance_and_refuse_what_cannot_be_grey():
    gains = neutral_gains(SUNSET)
    assert np.allclose((SUNSET * gains) / (SUNSET * gains).mean(), 1.0, atol=1e-5)     # grey
    lum = np.array([0.2126, 0.7152, 0.0722])
    assert float((SUNSET * gains) @ lum) == pytest.approx(float(SUNSET @ lum), rel=1e-5)
    for bad in ((1.0, 0.0, 0.0), (0.9, 0.05, 0.05), (1, 1), (np.nan, 1, 1), (-1, 1, 1)):
        with pytest.raises(ExtractionError):
            neutral_gains(bad)
    with pytest.raises(ExtractionError, match="saturated"):
        ExtractOptions(neutral=(0.9, 0.05, 0.05))


def test_neutral_points_that_hold_no_light_are_refused():
    shot, _ = _scene()
    with pytest.raises(ExtractionError, match="outside"):
        neutral_at(shot, 200, 10)
    dark = shot.copy()
    dark[:20, :20] = 0.0
    with pytest.raises(ExtractionError, match="black"):
        neutral_at(dark, 5, 5)
    dark[:20, :20] = 1.0
    with pytest.raises(ExtractionError, match="blown out"):
        neutral_at(dark, 5, 5)


def test_extract_white_balances_the_photo_by_the_neutral_option():
    from inference.pipeline import extract
    from inference.region import Region
    shot, white = _scene()
    options = ExtractOptions(samples=1, pbr=False, photo_white=1.0)
    region = Region.box(10, 20, 100, 160)
    plain = extract(shot, region, options, estimate_scale=False)
    balanced = extract(shot, region, ExtractOptions(samples=1, pbr=False, photo_white=1.0,
                                                    neutral=tuple(neutral_at(shot, 160, 50))), estimate_scale=False)
    truth = extract(white, region, options, estimate_scale=False)
    assert mean_colour_delta_e(balanced.texture, truth.texture) < 2.0
    assert mean_colour_delta_e(plain.texture, truth.texture) > 15
    assert balanced.info["neutral"] and "neutral" not in plain.info


def test_environment_colour_is_the_mean_over_the_sphere():
    env = np.zeros((64, 128, 3), np.float32)
    env[:32] = (2.0, 1.0, 0.5)                               # the upper hemisphere lit, the lower black
    assert np.allclose(environment_colour(env), (1.0, 0.5, 0.25), rtol=1e-3)
