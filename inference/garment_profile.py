"""The garment in hand as a ruler: its 3D silhouette's width profile, matched to the photo's silhouette.

Paper appendix C.3 keeps the proportion of the captured region to the segmented garment. When the 3D garment
is known (the app has it loaded; `extract --garment`), that proportion does not need an assumed garment width:
the garment's own silhouette, seen from the front and turned about its vertical axis, gives its width in cm at
every height. The photo's silhouette gives the width in pixels at every row. Matching the two profiles

    photo width (px) at row r  ≈  s · model width (cm) at height (r - r0) / s,   for a turn (yaw) of the garment

over every row where the photo's silhouette is whole (not cut by the photo's left or right edge) finds the
pixels per centimetre s, the row r0 where the garment's top lies and the yaw, at once: a uniform scale, so the
vertical proportion (how tall the garment is in the photo) and the horizontal one (how wide at each height)
must agree. The cost is the mean relative width difference over the rows where either silhouette has garment,
so a photo that shows only part of the garment (a close-up) still fits where it shows the sides. Where the
part that shows has one width all along (a torso cut off above the sleeves), scale and turn trade off and
the fit is only as good as the prior of a frontal view.

Nothing here reads files or touches GL: positions come in as arrays (metres, Y up, as renderer.garment holds
them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

STEP_CM = 0.5                        # height resolution of the profile
YAWS_DEG = tuple(range(-60, 61, 10))  # turns of the garment about its vertical axis that are tried
MAX_FIT_COST = 0.2                    # mean relative width error above which the photo is not this garment
MIN_WHOLE_ROWS = 20                   # photo rows with a whole (uncut) silhouette needed for a fit


@dataclass
class GarmentProfile:
    """Silhouette width (cm) at each height step below the garment's top, for each yaw."""
    height_cm: float
    widths_cm: np.ndarray            # (len(yaws), n) float; 0 where the garment has nothing at that height
    yaws_deg: tuple = YAWS_DEG
    step_cm: float = STEP_CM

    def width_at(self, yaw_index: int, depth_cm: np.ndarray) -> np.ndarray:
        """Width (cm) at depths below the top (0 outside the garment), linearly interpolated."""
        w = self.widths_cm[yaw_index]
        x = np.asarray(depth_cm, np.float64) / self.step_cm
        inside = (x >= 0) & (x <= len(w) - 1)
        i = np.clip(np.floor(x).astype(np.int64), 0, len(w) - 2)
        t = np.clip(x - i, 0.0, 1.0)
        out = (1 - t) * w[i] + t * w[i + 1]
        return np.where(inside, out, 0.0)


@dataclass
class ProfileFit:
    px_per_cm: float
    top_row: float                   # photo row of the garment's top
    yaw_deg: float
    cost: float                      # mean relative width error over the matched rows
    rows: int                        # rows that took part

    def depth_cm(self, rows: np.ndarray) -> np.ndarray:
        return (np.asarray(rows, np.float64) - self.top_row) / self.px_per_cm


def garment_profile(positions_m: np.ndarray, faces: np.ndarray, step_cm: float = STEP_CM,
                    yaws_deg=YAWS_DEG) -> GarmentProfile:
    """The front silhouette's width profile of a garment (vertex positions in metres, Y up, facing +Z;
    triangles as vertex indices): at each height, the extent of every triangle that reaches it."""
    p = np.asarray(positions_m, np.float64) * 100.0
    f = np.asarray(faces, np.int64)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 3 or not np.isfinite(p).all():
        raise ValueError("a garment profile needs finite (N, 3) vertex positions")
    if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0 or f.min() < 0 or f.max() >= len(p):
        raise ValueError("a garment profile needs (F, 3) triangles indexing its vertices")
    top, bottom = float(p[:, 1].max()), float(p[:, 1].min())
    height = top - bottom
    if height <= 1e-3:
        raise ValueError("the garment has no height")
    n = int(math.ceil(height / step_cm)) + 1
    depth = (top - p[:, 1]) / step_cm
    d = depth[f]                                            # (F, 3) depth in steps of each corner
    first = np.clip(np.floor(d.min(axis=1)).astype(np.int64), 0, n - 1)
    last = np.clip(np.ceil(d.max(axis=1)).astype(np.int64), 0, n - 1)
    count = last - first + 1
    tri = np.repeat(np.arange(len(f)), count)               # every (triangle, height step) it reaches
    step = np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count) + first[tri]
    widths = np.zeros((len(yaws_deg), n))
    for k, yaw in enumerate(yaws_deg):
        a = math.radians(yaw)
        x = (p[:, 0] * math.cos(a) + p[:, 2] * math.sin(a))[f]
        lo = np.full(n, np.inf)
        hi = np.full(n, -np.inf)
        np.minimum.at(lo, step, x.min(axis=1)[tri])
        np.maximum.at(hi, step, x.max(axis=1)[tri])
        widths[k] = np.where(np.isfinite(lo), hi - lo, 0.0)
    return GarmentProfile(height, widths, tuple(yaws_deg), step_cm)


def photo_widths(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per photo row: the silhouette's span width in px (0 where the row has no garment), and whether the
    span touches the photo's left or right edge (then it is only a lower bound)."""
    m = np.asarray(mask, bool)
    h, w = m.shape
    has = m.any(axis=1)
    first = np.argmax(m, axis=1)
    last = w - 1 - np.argmax(m[:, ::-1], axis=1)
    width = np.where(has, last - first + 1, 0).astype(np.float64)
    cut = has & ((first == 0) | (last == w - 1))
    return np.arange(h), width, cut


def fit_profile(mask: np.ndarray, profile: GarmentProfile, max_rows: int = 160) -> Optional[ProfileFit]:
    """The scale, top row and yaw that best match the garment's profile to the photo's silhouette, or None
    when too few rows show the whole silhouette or no match is close (cost above MAX_FIT_COST). A coarse
    search over every yaw, scales within 0.45-2.2x of the median-width guess and top rows from well above
    the photo's silhouette to its top, then two finer searches around each of the three best turns."""
    rows, width, cut = photo_widths(mask)
    usable = ~cut                                   # rows cut by the photo's sides say nothing exact
    if int(((width > 0) & usable).sum()) < MIN_WHOLE_ROWS:
        return None
    step = max(1, int(math.ceil(usable.sum() / max_rows)))
    r = rows[usable][::step].astype(np.float64)
    w_px = width[usable][::step]
    top_px = float(r[w_px > 0].min())
    frontal = profile.yaws_deg.index(0) if 0 in profile.yaws_deg else 0
    s0 = float(np.median(w_px[w_px > 0])) / max(float(np.median(profile.widths_cm[frontal])), 1e-6)
    span = profile.height_cm * s0 * 2.3
    coarse = [_search(profile, r, w_px, s0 * np.exp(np.linspace(-0.8, 0.8, 33)),
                      np.linspace(top_px - span, top_px + 0.05 * span, 41), [k], None)
              for k in range(len(profile.yaws_deg))]
    found = []
    for best in sorted(coarse)[:3]:                 # the three best turns, each refined
        for width_rel in (0.06, 0.015):
            _, s, r0, k = best
            scales = s * np.exp(np.linspace(-width_rel, width_rel, 13))
            offsets = r0 + np.linspace(-1, 1, 17) * width_rel * profile.height_cm * s
            best = _search(profile, r, w_px, scales, offsets, [k], best)
        found.append(best)
    cost, s, r0, k = min(found)
    if cost > MAX_FIT_COST:
        return None
    return ProfileFit(float(s), float(r0), float(profile.yaws_deg[k]), float(cost), int(len(r)))


def _search(profile, r, w_px, scales, offsets, yaws, best):
    """The (cost, scale, top row, yaw index) of the grid's best match, or best when none beats it."""
    for k in yaws:
        for s in scales:
            depth = (r[None, :] - offsets[:, None]) / s           # (offsets, rows) cm below the top
            model = s * profile.width_at(k, depth)
            either = (model > 0) | (w_px[None, :] > 0)
            rel = np.abs(model - w_px[None, :]) / np.maximum(np.maximum(model, w_px[None, :]), 1e-6)
            cost = np.where(either, rel, 0.0).sum(axis=1) / np.maximum(either.sum(axis=1), 1)
            j = int(np.argmin(cost))
            if best is None or cost[j] < best[0]:
                best = (float(cost[j]), float(s), float(offsets[j]), int(k))
    return best
