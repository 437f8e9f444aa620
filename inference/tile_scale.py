"""Proportion-aware tile size (paper appendix C.3): the captured region's size relative to the garment.

The paper keeps "the proportion of the captured region relative to the segmented clothing" when tiling onto
the sewing pattern. Here that proportion is taken row by row against the garment's silhouette (not its
bounding box, which a sleeve or a collar inflates):

    pixels per cm      p  = median over the region's rows of the silhouette width (px) / garment width (cm)
    tile width  (cm)      = region width (px)  * fx / p
    tile height (cm)      = region height (px) * fy / p_y,  p_y = p unless a garment height is given, then
                            the median over the region's columns of the silhouette height / garment height

* Region width/height: a box's w/h, a quad's mean top/bottom (left/right) edge length (inference.region).
* Silhouette width at a row: by default ('span') from the leftmost to the rightmost garment pixel. Rows
  through the sleeves of a T-shirt are therefore measured sleeve to sleeve, and the garment width given
  must then be the sleeve-to-sleeve width; rows below the armpits measure the torso. The width to supply is
  the garment's width *as seen in the photo at those rows* (for a frontal shot the flat front width, about
  half the circumference; an oblique view shows less of the front and more of the side).
  extent='run' measures only the contiguous garment run under the region, which drops arms that hang
  apart from the torso (it does not help where a sleeve joins the body).
* tile_fraction (fx, fy): the generated tile's extent as a fraction of the crop. A backend that returns the
  crop as one tile has (1, 1); an analytic lattice backend that cuts k periods out of a crop of n periods
  has k/n, i.e. tile_px / crop_px.

Uncertainty (one sigma, relative, combined in quadrature; sigma_cm = relative * the larger side):
* row spread: IQR/1.349 of the per-row silhouette widths over the median (the silhouette is not one width);
* garment-width prior: DEFAULT_WIDTH_REL_SIGMA when the default width is used (adult tops range roughly
  30-50 cm in silhouette width), GIVEN_WIDTH_REL_SIGMA when the caller supplies it;
* view: VIEW_REL_SIGMA for what a 2D proportion cannot see: the fabric under the region is nearer the
  camera than the silhouette's edges (bias towards larger tiles, about 8% for a torso at 1.5 m with a 70 mm
  lens) and is foreshortened where it turns away;
  Given the focal length in photo pixels (focal_px, e.g. from EXIF), that depth bias is corrected: the
  fabric under the region is taken to lie FRONT_DEPTH_FRACTION of the garment width nearer than the
  silhouette's edges, which scales the tile by 1 - FRONT_DEPTH_FRACTION * silhouette_px / focal_px
  (independent of the garment width in cm); the view term then drops to VIEW_CORRECTED_REL_SIGMA.
* truncation: when the silhouette reaches the left/right photo edge in most of the region's rows the width
  is only a lower bound (tile size an upper bound): method 'silhouette_truncated' adds TRUNCATED_REL_SIGMA.
* the garment in hand (garment_tile_scale): when its 3D model is known, its silhouette profile is matched to
  the photo's (inference.garment_profile) and gives pixels per cm directly, method 'garment'; no width is
  assumed.
* no garment pixels in the region's rows: method 'default' assumes the garment spans the photo's width
  (a framed product shot) with FALLBACK_REL_SIGMA.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from inference.extraction import ExtractionError, TileScale
from inference.region import Region

# Pixels per cm from the garment's silhouette width: about 40 cm for an adult top (reference_facts.md,
# "a physical-scale method used elsewhere with the released model").
DEFAULT_GARMENT_WIDTH_CM = 40.0
DEFAULT_WIDTH_REL_SIGMA = 0.25
GIVEN_WIDTH_REL_SIGMA = 0.05
VIEW_REL_SIGMA = 0.08
VIEW_CORRECTED_REL_SIGMA = 0.04
FRONT_DEPTH_FRACTION = 0.4    # torso: front-to-silhouette-edge depth ~ 0.4 x its seen width (ellipse model)
TRUNCATED_REL_SIGMA = 0.5
FALLBACK_REL_SIGMA = 1.0
TRUNCATED_ROW_SHARE = 0.5     # the silhouette counts as truncated when this share of rows touches a side
EXTENTS = ("span", "run")


@dataclass
class SilhouetteMeasure:
    """Per-row silhouette widths over the region's rows (NaN where the row holds no garment)."""
    rows: np.ndarray
    widths_px: np.ndarray
    truncated: np.ndarray         # bool per row: the silhouette touches the photo's left or right edge
    median_px: float = float("nan")
    iqr_px: float = float("nan")
    rows_used: int = 0

    @property
    def truncated_share(self) -> float:
        used = np.isfinite(self.widths_px)
        return float(self.truncated[used].mean()) if used.any() else 0.0


def silhouette_widths(mask: np.ndarray, region: Region, extent: str = "span") -> SilhouetteMeasure:
    """Horizontal extent of the garment mask in each pixel row the region covers."""
    mask = _check_mask(mask)
    if extent not in EXTENTS:
        raise ExtractionError(f"unknown silhouette extent '{extent}' (choose from {', '.join(EXTENTS)})")
    h, w = mask.shape
    region.validate(w, h)
    rows = region.rows(h)
    widths = np.full(len(rows), np.nan)
    truncated = np.zeros(len(rows), bool)
    if len(rows):
        sub = mask[rows]
        has = sub.any(axis=1)
        if extent == "span":
            first = np.argmax(sub, axis=1)
            last = w - 1 - np.argmax(sub[:, ::-1], axis=1)
            widths[has] = (last - first + 1)[has]
            truncated[has] = ((first == 0) | (last == w - 1))[has]
        else:
            xl, xr = region.width_px_at_rows(rows)
            for i in np.nonzero(has)[0]:
                centre = 0.5 * (xl[i] + xr[i]) if np.isfinite(xl[i]) else w / 2
                a, b = _run_around(sub[i], centre)
                widths[i] = b - a
                truncated[i] = a == 0 or b == w
    used = np.isfinite(widths)
    m = SilhouetteMeasure(rows=rows, widths_px=widths, truncated=truncated, rows_used=int(used.sum()))
    if used.any():
        q1, med, q3 = np.percentile(widths[used], [25, 50, 75])
        m.median_px, m.iqr_px = float(med), float(q3 - q1)
    return m


def silhouette_heights(mask: np.ndarray, region: Region) -> np.ndarray:
    """Vertical extent (top to bottom garment pixel) of the mask in each column the region covers."""
    mask = _check_mask(mask)
    h, w = mask.shape
    cols = region.columns(w)
    out = np.full(len(cols), np.nan)
    if len(cols):
        sub = mask[:, cols]
        has = sub.any(axis=0)
        first = np.argmax(sub, axis=0)
        last = h - 1 - np.argmax(sub[::-1], axis=0)
        out[has] = (last - first + 1)[has]
    return out


def garment_tile_scale(fit, profile, region: Region, tile_fraction=(1.0, 1.0),
                       focal_px: Optional[float] = None) -> TileScale:
    """Tile size from the garment in hand: pixels per cm from its silhouette profile matched to the photo's
    (inference.garment_profile.fit_profile); method 'garment'. The uncertainty is the fit's mean relative width
    error with the view term (the fabric under the region is nearer the camera than the silhouette's edges)."""
    fx, fy = _check_fraction(tile_fraction)
    depth = 1.0
    view_rel = VIEW_REL_SIGMA
    rows = region.rows()
    centre = float(np.median(rows)) if len(rows) else fit.top_row
    k = profile.yaws_deg.index(int(round(fit.yaw_deg))) if int(round(fit.yaw_deg)) in profile.yaws_deg else 0
    width_cm = float(profile.width_at(k, fit.depth_cm(np.array([centre])))[0])
    if focal_px is not None and width_cm > 0:
        focal_px = _check_positive(focal_px, "focal length in pixels")
        depth = max(0.5, 1.0 - FRONT_DEPTH_FRACTION * width_cm * fit.px_per_cm / focal_px)
        view_rel = VIEW_CORRECTED_REL_SIGMA
    rel = math.hypot(fit.cost, view_rel)
    tile_w = region.width_px * fx / fit.px_per_cm * depth
    tile_h = region.height_px * fy / fit.px_per_cm * depth
    return TileScale(float(tile_w), float(tile_h), float(rel * max(tile_w, tile_h)), "garment", width_cm)


def estimate_tile_scale(mask: np.ndarray, region: Region, garment_width_cm: Optional[float] = None,
                        garment_height_cm: Optional[float] = None, tile_fraction=(1.0, 1.0),
                        extent: str = "span", focal_px: Optional[float] = None) -> TileScale:
    """Physical size of one output tile from the garment silhouette (see the module docstring).

    garment_width_cm: the garment's width as seen at the region's rows (None: DEFAULT_GARMENT_WIDTH_CM).
    garment_height_cm: optional; sets the vertical pixels per cm from the silhouette height instead.
    tile_fraction: (fx, fy), the output tile's extent as a fraction of the crop (tile_px / crop_px).
    focal_px: optional focal length in photo pixels, to correct the front-versus-silhouette depth bias.
    """
    mask = _check_mask(mask)
    fx, fy = _check_fraction(tile_fraction)
    given = garment_width_cm is not None
    width_cm = _check_cm(garment_width_cm, "garment width") if given else DEFAULT_GARMENT_WIDTH_CM
    height_cm = _check_cm(garment_height_cm, "garment height") if garment_height_cm is not None else None
    prior_rel = GIVEN_WIDTH_REL_SIGMA if given else DEFAULT_WIDTH_REL_SIGMA

    meas = silhouette_widths(mask, region, extent)
    if meas.rows_used == 0:
        px_per_cm = mask.shape[1] / width_cm
        rel = math.hypot(FALLBACK_REL_SIGMA, prior_rel)
        tw, th = region.width_px * fx / px_per_cm, region.height_px * fy / px_per_cm
        return TileScale(float(tw), float(th), float(rel * max(tw, th)), "default", float(width_cm))

    px_per_cm = meas.median_px / width_cm
    spread_rel = (meas.iqr_px / 1.349) / meas.median_px
    view_rel = VIEW_REL_SIGMA
    depth = 1.0
    if focal_px is not None:
        focal_px = _check_positive(focal_px, "focal length in pixels")
        depth = max(0.5, 1.0 - FRONT_DEPTH_FRACTION * meas.median_px / focal_px)
        view_rel = VIEW_CORRECTED_REL_SIGMA
    rel_w = math.sqrt(spread_rel ** 2 + prior_rel ** 2 + view_rel ** 2)
    method = "silhouette"
    if meas.truncated_share >= TRUNCATED_ROW_SHARE:
        method = "silhouette_truncated"
        rel_w = math.hypot(rel_w, TRUNCATED_REL_SIGMA)
    tile_w = region.width_px * fx / px_per_cm * depth

    rel_h = rel_w
    px_per_cm_y = px_per_cm
    if height_cm is not None:
        heights = silhouette_heights(mask, region)
        ok = np.isfinite(heights)
        if ok.any():
            q1, med, q3 = np.percentile(heights[ok], [25, 50, 75])
            px_per_cm_y = med / height_cm
            rel_h = math.sqrt(((q3 - q1) / 1.349 / med) ** 2 + GIVEN_WIDTH_REL_SIGMA ** 2 + view_rel ** 2)
            h_img = mask.shape[0]
            cols = region.columns(mask.shape[1])[ok]
            sub = mask[:, cols]
            touches = sub[0] | sub[h_img - 1]
            if touches.mean() >= TRUNCATED_ROW_SHARE:
                rel_h = math.hypot(rel_h, TRUNCATED_REL_SIGMA)
                method = "silhouette_truncated"
    tile_h = region.height_px * fy / px_per_cm_y * depth
    sigma = max(rel_w * tile_w, rel_h * tile_h)
    return TileScale(float(tile_w), float(tile_h), float(sigma), method, float(width_cm))


# ---- helpers ---------------------------------------------------------------------------------------------

def _run_around(row: np.ndarray, centre: float) -> tuple[int, int]:
    """[start, end) of the run of True in row that contains column centre, else the nearest run."""
    padded = np.concatenate([[False], row, [False]]).astype(np.int8)
    d = np.diff(padded)
    starts, ends = np.nonzero(d == 1)[0], np.nonzero(d == -1)[0]
    c = centre - 0.5
    inside = (starts <= c) & (ends > c)
    if inside.any():
        k = int(np.argmax(inside))
    else:
        dist = np.minimum(np.abs(starts - c), np.abs(ends - 1 - c))
        k = int(np.argmin(dist))
    return int(starts[k]), int(ends[k])


def _check_mask(mask) -> np.ndarray:
    mask = np.asarray(mask)
    if mask.ndim == 3 and mask.shape[2] == 1:
        mask = mask[:, :, 0]
    if mask.ndim != 2 or mask.size == 0:
        raise ExtractionError(f"the garment mask must be a 2D array, not shape {mask.shape}")
    return mask.astype(bool, copy=False)


def _check_fraction(tile_fraction) -> tuple[float, float]:
    try:
        if np.isscalar(tile_fraction):
            fx = fy = float(tile_fraction)
        else:
            fx, fy = (float(v) for v in tile_fraction)
    except (TypeError, ValueError):
        raise ExtractionError("tile_fraction must be a number or a pair (fx, fy)") from None
    for v in (fx, fy):
        if not math.isfinite(v) or not 0.0 < v <= 16.0:
            raise ExtractionError(f"tile_fraction must be finite and in (0, 16], not {v}")
    return fx, fy


def _check_positive(v, what: str) -> float:
    try:
        v = float(v)
    except (TypeError, ValueError):
        raise ExtractionError(f"the {what} must be a number") from None
    if not math.isfinite(v) or v <= 0:
        raise ExtractionError(f"the {what} must be a positive finite number, not {v}")
    return v


def _check_cm(v, what: str) -> float:
    try:
        v = float(v)
    except (TypeError, ValueError):
        raise ExtractionError(f"the {what} must be a number of centimetres") from None
    if not math.isfinite(v) or not 1.0 <= v <= 500.0:
        raise ExtractionError(f"the {what} must be between 1 and 500 cm, not {v}")
    return v
