"""Alpha and colour of a print generated on a black background (the print model's output, or the analytic
backend's print on black), as an RGBA image trimmed to the print.

Two rules, both with a movable threshold t (default 0.1, the published value):

- 'released' (the official release's post-processing, generalised from t = 0.1):
      alpha = mean over RGB of clip(g / t * 1.2 - 0.2, 0, 1)
      rgb   = clip((g - t) / (1 - t), 0, 1)
  At t = 0.1 this is exactly alpha = mean(clip(g / 0.1 * 1.2 - 0.2)), rgb = clip((g - 0.1) / 0.9).
- 'paper' (the paper's equations):
      A   = 1 where v >= t, else v / t, with v = max over RGB of g (per pixel)
      rgb = max(0, (g - t) / (1 - t)) (clipped to 1)
  The max, not the mean: a saturated print colour (pure red, g = (0.9, 0.1, 0.1)) is opaque rather than made
  a third transparent, and the rule stays the paper's for grey prints (where max = mean).

After the rule:
- colour is dilated under the pixels whose colour the rule cannot tell (v = max g below t: every channel was
  clamped to 0, the transparent background and the anti-aliased fringe): each takes the colour of the nearest
  pixel whose max channel is >= t. Straight alpha stays as the rule gave it; only the hidden colour changes, so
  bilinear filtering and mipmaps blend the print's own colour instead of black into its edge.
- the result is trimmed to the bounding box of alpha > 1/255, plus a margin (2 px, clamped to the image).

Nothing left (no pixel with alpha >= 0.5) raises EmptyPrintError, with a message for the user.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from .extraction import ExtractionError

RULES = ("released", "paper")


class EmptyPrintError(ExtractionError):
    """The generated print has no opaque pixel: nothing to place on the garment."""


def _check(g: np.ndarray, rule: str, threshold: float) -> np.ndarray:
    if rule not in RULES:
        raise ValueError(f"unknown print alpha rule '{rule}' (choose from {', '.join(RULES)})")
    if not 0.0 < float(threshold) < 1.0:
        raise ValueError(f"print alpha threshold must be in (0, 1), not {threshold}")
    g = np.asarray(g, np.float32)
    if g.ndim != 3 or g.shape[2] < 3:
        raise ValueError(f"expected an HxWx3 image, got shape {g.shape}")
    return np.clip(np.nan_to_num(g[:, :, :3]), 0.0, 1.0)


def alpha_and_colour(g: np.ndarray, rule: str = "released", threshold: float = 0.1
                     ) -> tuple[np.ndarray, np.ndarray]:
    """The rule alone, pixel by pixel: (alpha HxW, rgb HxWx3), both float32 in [0, 1]."""
    g = _check(g, rule, threshold)
    t = np.float32(threshold)
    rgb = np.clip((g - t) / (1 - t), 0.0, 1.0)
    if rule == "released":
        alpha = np.clip(g / t * np.float32(1.2) - np.float32(0.2), 0.0, 1.0).mean(axis=2)
    else:
        v = g.max(axis=2)
        alpha = np.where(v >= t, np.float32(1.0), v / t)
    return alpha.astype(np.float32), rgb.astype(np.float32)


def dilate_colour(rgb: np.ndarray, known: np.ndarray) -> np.ndarray:
    """Each pixel outside `known` takes the colour of the nearest pixel inside it (Euclidean)."""
    if known.all() or not known.any():
        return rgb.copy()
    _, (iy, ix) = ndimage.distance_transform_edt(~known, return_indices=True)
    return rgb[iy, ix]


def alpha_bbox(alpha: np.ndarray, margin: int = 2, level: float = 1.0 / 255.0) -> tuple[int, int, int, int]:
    """(y0, y1, x0, x1) half-open box of alpha > level, grown by margin and clamped to the image."""
    rows = np.nonzero((alpha > level).any(axis=1))[0]
    cols = np.nonzero((alpha > level).any(axis=0))[0]
    if len(rows) == 0:
        raise EmptyPrintError("the print is empty: no pixel is visible")
    h, w = alpha.shape
    return (max(0, int(rows[0]) - margin), min(h, int(rows[-1]) + 1 + margin),
            max(0, int(cols[0]) - margin), min(w, int(cols[-1]) + 1 + margin))


def print_from_generated(g: np.ndarray, rule: str = "released", threshold: float = 0.1,
                         margin: int = 2) -> np.ndarray:
    """RGBA (HxWx4 float32, straight alpha) of a print generated on black, dilated and trimmed (see above)."""
    g = _check(g, rule, threshold)
    alpha, rgb = alpha_and_colour(g, rule, threshold)
    if not (alpha >= 0.5).any():
        raise EmptyPrintError(
            "nothing of the print remains: no pixel is bright enough above the black background "
            f"(threshold {threshold:g}); lower the threshold or check the crop")
    known = g.max(axis=2) >= np.float32(threshold)
    rgb = dilate_colour(rgb, known)
    y0, y1, x0, x1 = alpha_bbox(alpha, margin)
    out = np.concatenate([rgb, alpha[:, :, None]], axis=2)[y0:y1, x0:x1]
    return np.ascontiguousarray(out, dtype=np.float32)
