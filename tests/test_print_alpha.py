"""Print alpha rules ('released' and 'paper', movable threshold), colour dilation, trimming, empty prints."""

import numpy as np
import pytest

from inference.extraction import ExtractionError
from inference.print_alpha import EmptyPrintError, alpha_and_colour, dilate_colour, print_from_generated


def pixels(*rgb):
    return np.array(rgb, np.float32).reshape(1, -1, 3)


def test_released_rule_on_hand_computed_values():
    g = pixels((0.0, 0.0, 0.0), (0.05, 0.05, 0.05), (0.1, 0.1, 0.1), (0.5, 0.5, 0.5), (1, 1, 1),
               (0.05, 0.5, 0.0), (0.02, 0.08, 0.3))
    alpha, rgb = alpha_and_colour(g, "released", 0.1)
    # alpha = mean_c clip(g / 0.1 * 1.2 - 0.2, 0, 1)
    expected_alpha = [0.0, 0.4, 1.0, 1.0, 1.0, (0.4 + 1.0 + 0.0) / 3, (0.04 + 0.76 + 1.0) / 3]
    np.testing.assert_allclose(alpha[0], expected_alpha, atol=1e-6)
    # rgb = clip((g - 0.1) / 0.9, 0, 1)
    expected_rgb = [(0, 0, 0), (0, 0, 0), (0, 0, 0), (4 / 9, 4 / 9, 4 / 9), (1, 1, 1), (0, 4 / 9, 0),
                    (0, 0, 2 / 9)]
    np.testing.assert_allclose(rgb[0], expected_rgb, atol=1e-6)


def test_paper_rule_on_hand_computed_values():
    g = pixels((0.0, 0.0, 0.0), (0.05, 0.02, 0.01), (0.1, 0.0, 0.0), (0.3, 0.05, 0.05), (0.08, 0.08, 0.08))
    alpha, rgb = alpha_and_colour(g, "paper", 0.1)
    # A = 1 where max_c g >= t else max_c g / t
    np.testing.assert_allclose(alpha[0], [0.0, 0.5, 1.0, 1.0, 0.8], atol=1e-6)
    # RGB = max(0, (g - t) / (1 - t))
    np.testing.assert_allclose(rgb[0], [(0, 0, 0), (0, 0, 0), (0, 0, 0), (2 / 9, 0, 0), (0, 0, 0)], atol=1e-6)


def test_threshold_is_movable():
    g = pixels((0.1, 0.1, 0.1), (0.2, 0.2, 0.2), (0.6, 0.6, 0.6))
    alpha, rgb = alpha_and_colour(g, "released", 0.2)
    np.testing.assert_allclose(alpha[0], [0.1 / 0.2 * 1.2 - 0.2, 1.0, 1.0], atol=1e-6)
    np.testing.assert_allclose(rgb[0, :, 0], [0.0, 0.0, (0.6 - 0.2) / 0.8], atol=1e-6)
    alpha, rgb = alpha_and_colour(g, "paper", 0.2)
    np.testing.assert_allclose(alpha[0], [0.5, 1.0, 1.0], atol=1e-6)
    np.testing.assert_allclose(rgb[0, :, 0], [0.0, 0.0, 0.5], atol=1e-6)


def test_bad_rule_or_threshold():
    g = np.zeros((4, 4, 3), np.float32)
    with pytest.raises(ValueError):
        alpha_and_colour(g, "nope")
    with pytest.raises(ValueError):
        alpha_and_colour(g, "paper", 0.0)
    with pytest.raises(ValueError):
        alpha_and_colour(g, "paper", 1.0)


def _print_on_black(size=(100, 120), box=(30, 51, 40, 71), colour=(0.2, 0.6, 0.9), t=0.1):
    """A rectangle print, encoded as a generated print on black: g = t + (1 - t) * colour inside."""
    g = np.zeros(size + (3,), np.float32)
    y0, y1, x0, x1 = box
    g[y0:y1, x0:x1] = t + (1 - t) * np.asarray(colour, np.float32)
    return g


@pytest.mark.parametrize("rule", ["released", "paper"])
def test_trim_to_the_alpha_box_with_margin(rule):
    g = _print_on_black()
    rgba = print_from_generated(g, rule=rule)
    assert rgba.shape == (21 + 4, 31 + 4, 4) and rgba.dtype == np.float32
    np.testing.assert_allclose(rgba[2:-2, 2:-2, 3], 1.0)
    np.testing.assert_allclose(rgba[2:-2, 2:-2, :3], np.broadcast_to([0.2, 0.6, 0.9], (21, 31, 3)), atol=1e-6)
    assert rgba[0, :, 3].max() == 0.0 and rgba[:, -1, 3].max() == 0.0
    # margins are clamped at the image border
    corner = print_from_generated(_print_on_black(box=(0, 10, 110, 120)), rule=rule)
    assert corner.shape == (10 + 2, 10 + 2, 4)
    assert print_from_generated(g, rule=rule, margin=0).shape == (21, 31, 4)


def test_colour_is_dilated_under_transparent_pixels():
    g = _print_on_black(colour=(0.9, 0.2, 0.1))
    g[40, 50] = 0.0                                           # a hole inside the print
    rgba = print_from_generated(g, margin=2)
    transparent = rgba[:, :, 3] == 0.0
    assert transparent.sum() > 0
    # no black under alpha = 0: the border ring and the hole carry the print's colour
    np.testing.assert_allclose(rgba[transparent][:, :3], np.broadcast_to([0.9, 0.2, 0.1], (transparent.sum(), 3)),
                               atol=1e-6)
    # and a soft (anti-aliased) edge takes the colour of the nearest pixel the rule could read
    g2 = _print_on_black(colour=(0.1, 0.8, 0.3))
    g2[29, 40:71] = 0.05                                      # a fringe row: alpha 0.4, colour unreadable
    rgba2 = print_from_generated(g2)
    fringe = rgba2[2]                                         # row 29 after trimming (box starts at 27)
    assert np.allclose(fringe[2:-2, 3], 0.4, atol=1e-6)
    np.testing.assert_allclose(fringe[2:-2, :3], np.broadcast_to([0.1, 0.8, 0.3], (31, 3)), atol=1e-6)


def test_dilate_colour_nearest():
    rgb = np.zeros((5, 5, 3), np.float32)
    rgb[0, 0] = (1, 0, 0)
    rgb[4, 4] = (0, 0, 1)
    known = np.zeros((5, 5), bool)
    known[0, 0] = known[4, 4] = True
    out = dilate_colour(rgb, known)
    np.testing.assert_array_equal(out[1, 0], (1, 0, 0))
    np.testing.assert_array_equal(out[3, 4], (0, 0, 1))


@pytest.mark.parametrize("rule", ["released", "paper"])
def test_empty_print_is_a_clear_error(rule):
    for g in (np.zeros((64, 64, 3), np.float32), np.full((64, 64, 3), 0.02, np.float32)):
        with pytest.raises(EmptyPrintError, match="nothing of the print remains"):
            print_from_generated(g, rule=rule)
    assert issubclass(EmptyPrintError, ExtractionError)      # the app shows it as a user message
