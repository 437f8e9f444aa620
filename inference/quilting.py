"""Make a patch tileable by cutting its wrap-around seams where the patch agrees with a shifted copy of itself.

A window of (h + o) x (w + o) pixels is read from the patch; the output tile is h x w. Its first o columns
could come from the window's left strip (which continues into the tile's interior) or from its right strip
(columns w .. w + o - 1, which continue the tile's last column across the wrap). A minimum-error boundary cut
(Efros & Freeman 2001: dynamic programming over rows of the squared difference of the two strips) decides, row
by row, where to switch from the right strip to the left one. The same is then done for the first o rows on
the column-cut result, with a cut that closes on itself around the tile (the output wraps in x too).

The cuts never touch the strips' outer columns/rows, so every pair of pixels across the tile's wrap-around edge
is a pair of true neighbours of the patch: the result is exactly periodic, and its only seams are the two
cuts, placed where the strips agree most. With a lattice shift (the tile size a whole number of periods, as
the analytic backend uses it after rectifying) the strips are nearly identical and the cuts are invisible.

Deterministic for a seed; other seeds read other windows with other overlaps, hence other candidates.
"""

from __future__ import annotations

from typing import Optional

import cv2
import numpy as np


def _step(acc: np.ndarray, inf_pad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One DP step along the last axis: (min over the three predecessors, which one: -1, 0, +1)."""
    left = np.concatenate((inf_pad, acc[..., :-1]), axis=-1)
    right = np.concatenate((acc[..., 1:], inf_pad), axis=-1)
    best = acc.copy()
    move = np.zeros(acc.shape, np.int8)
    better = left < best
    best[better] = left[better]
    move[better] = -1
    better = right < best
    best[better] = right[better]
    move[better] = 1
    return best, move


def _min_cut(cost: np.ndarray, lo: int, hi: int) -> np.ndarray:
    """Positions c[r] in [lo, hi] per row r, |c[r+1] - c[r]| <= 1, minimising sum cost[r, c[r]]."""
    n_rows = cost.shape[0]
    c = cost[:, lo:hi + 1].astype(np.float64)
    k = c.shape[1]
    acc = c[0].copy()
    back = np.zeros((n_rows, k), np.int8)
    pad = np.full(1, np.inf)
    for r in range(1, n_rows):
        best, back[r] = _step(acc, pad)
        acc = c[r] + best
    path = np.empty(n_rows, np.int64)
    path[-1] = int(np.argmin(acc))
    for r in range(n_rows - 1, 0, -1):
        path[r - 1] = path[r] + back[r, path[r]]
    return path + lo


def _min_cut_cyclic(cost: np.ndarray, lo: int, hi: int, max_starts: int = 12) -> np.ndarray:
    """As _min_cut, and also |c[last] - c[0]| <= 1 (the path closes around a periodic axis). One DP per start
    position, run at once on a (start, position) array; the starts are the max_starts positions whose best
    open path (a backward DP) is cheapest, so the closed optimum is found unless it starts elsewhere."""
    n_rows = cost.shape[0]
    c = cost[:, lo:hi + 1].astype(np.float64)
    k = c.shape[1]
    pad1 = np.full(1, np.inf)
    if k > max_starts:
        acc = c[-1].copy()
        for r in range(n_rows - 2, -1, -1):
            acc = c[r] + _step(acc, pad1)[0]
        starts = np.sort(np.argsort(acc)[:max_starts])
    else:
        starts = np.arange(k)
    n_s = len(starts)
    acc = np.full((n_s, k), np.inf)
    acc[np.arange(n_s), starts] = c[0, starts]
    back = np.zeros((n_rows, n_s, k), np.int8)
    pad = np.full((n_s, 1), np.inf)
    for r in range(1, n_rows):
        best, back[r] = _step(acc, pad)
        acc = c[r][None, :] + best
    # end within one step of the start
    acc = np.where(np.abs(starts[:, None] - np.arange(k)[None, :]) <= 1, acc, np.inf)
    s, e = np.unravel_index(int(np.argmin(acc)), acc.shape)
    path = np.empty(n_rows, np.int64)
    path[-1] = e
    for r in range(n_rows - 1, 0, -1):
        path[r - 1] = path[r] + back[r, s, path[r]]
    return path + lo


def _blend_mask(path: np.ndarray, width: int, feather: int) -> np.ndarray:
    """rows x width mask: 1 where the first strip (the wrap side) is used, left of the cut; soft over feather."""
    j = np.arange(width)[None, :] + 0.5
    edge = path[:, None].astype(np.float64)
    if feather <= 0:
        return (j < edge).astype(np.float32)
    return np.clip((edge - j) / (2.0 * feather) + 0.5, 0.0, 1.0).astype(np.float32)


def _cut_ratio(first: np.ndarray, second: np.ndarray, path: np.ndarray, scale: float) -> float:
    """Mean difference across the hard cut (first[c-1] next to second[c]) over the patch's neighbour difference."""
    rows = np.arange(len(path))
    across = np.abs(first[rows, path - 1] - second[rows, path]).mean()
    return float(across / scale) if scale > 1e-12 else 1.0


_SEARCH_PX = 256        # the period search runs on a copy at most this wide along the searched axis
_SEARCH_ROWS = 96       # ... and at most this long along the strips


def _column_distances(img: np.ndarray) -> np.ndarray:
    """W x W matrix of squared distances between whole columns (a Gram matrix: one BLAS product)."""
    cols = np.ascontiguousarray(img.transpose(1, 0, 2).reshape(img.shape[1], -1), dtype=np.float32)
    sq = (cols ** 2).sum(axis=1)
    return np.maximum(sq[:, None] + sq[None, :] - 2.0 * (cols @ cols.T), 0.0).astype(np.float64)


def _period_candidates(img: np.ndarray, overlap: int, min_period: int, max_period: int,
                       d: Optional[np.ndarray] = None):
    """(period, offset, cost) for each local minimum over periods of the best strip mismatch
    min over offsets of sum_{k < overlap} |column(offset + k) - column(offset + period + k)|^2, best first."""
    if d is None:
        d = _column_distances(img)
    box = np.ones(overlap)
    periods = np.arange(min_period, max_period + 1)
    best_cost = np.full(len(periods), np.inf)
    best_offset = np.zeros(len(periods), np.int64)
    for i, p in enumerate(periods):
        diag = np.diagonal(d, p)                      # d[x, x + p], x in [0, n - p)
        if len(diag) < overlap:
            continue
        sums = np.convolve(diag, box, mode="valid")  # offsets 0 .. n - p - overlap
        j = int(np.argmin(sums))
        best_cost[i], best_offset[i] = sums[j] / overlap, j
    finite = np.isfinite(best_cost)
    if not finite.any():
        return []
    cost = np.where(finite, best_cost, np.inf)
    is_min = np.ones(len(cost), bool)
    is_min[1:] &= cost[1:] <= cost[:-1]
    is_min[:-1] &= cost[:-1] <= cost[1:]
    order = [i for i in np.argsort(cost) if is_min[i] and finite[i]]
    return [(int(periods[i]), int(best_offset[i]), float(cost[i])) for i in order]


def _choose_period(img: np.ndarray, overlap: int, rng, axis: int, cache: Optional[dict] = None
                   ) -> tuple[int, int]:
    """A seeded choice among the best self-matching shifts along one axis (1: x, 0: y) -> (period, offset)."""
    if axis == 0:
        img = img.transpose(1, 0, 2)
    n, rows = img.shape[1], img.shape[0]
    scale = min(1.0, _SEARCH_PX / n)
    # Along the strips (rows) a coarser copy is enough: the match of fine grain cannot be chosen anyway.
    row_scale = min(1.0, _SEARCH_ROWS / rows)
    if scale < 1.0 or row_scale < 1.0:
        small = cv2.resize(img, (max(8, int(round(n * scale))), max(4, int(round(rows * row_scale)))),
                           interpolation=cv2.INTER_AREA)
        if small.ndim == 2:
            small = small[:, :, None]
    else:
        small = img
    sn = small.shape[1]
    s_over = max(2, int(round(overlap * sn / n)))
    s_max = sn - s_over
    s_min = max(s_over + 1, int(0.6 * s_max))
    key = ("columns", axis, img.shape, small.shape)
    if cache is not None and key in cache:
        d = cache[key]
    else:
        d = _column_distances(small)
        if cache is not None:
            cache[key] = d
    found = _period_candidates(small, s_over, s_min, s_max, d)[:4]
    if not found:
        period = n - overlap
        return period, 0
    weights = np.array([8.0, 4.0, 2.0, 1.0])[:len(found)]
    k = int(rng.choice(len(found), p=weights / weights.sum()))
    period, offset, _ = found[k]
    period = int(round(period * n / sn))
    period = int(np.clip(period, overlap + 1, n - overlap))
    offset = int(np.clip(round(offset * n / sn), 0, n - overlap - period))
    return period, offset


def make_tileable(image: np.ndarray, seed: int = 0, tile_size: Optional[tuple[int, int]] = None,
                  overlap: Optional[int] = None, offset: Optional[tuple[int, int]] = None,
                  feather: int = 1, cache: Optional[dict] = None) -> tuple[np.ndarray, dict]:
    """An exactly periodic h x w tile from an H x W (x C) patch; returns (tile, info).

    overlap o defaults to a seeded 10-22 % of the shorter side. tile_size (h, w) and the window's offset
    (y0, x0) default to a seeded pick among the four best self-matching shifts per axis (the shift w at which
    an o-wide strip of columns best matches the strip w columns further, searched over 60-100 % of the patch on
    a copy of at most 256 px): the cut then has similar strips to work with, and a near-periodic weave is cut
    at about a whole number of its periods. feather blends
    the cut over that many pixels either side. info: tile_size, overlap, offset, cut_ratio (the difference across
    the cuts over the patch's mean neighbour difference: ~1 is invisible), seed. cache: a dict kept between
    calls on the same patch (other seeds) to reuse the search's column distances.
    """
    img = np.asarray(image, np.float32)
    squeeze = img.ndim == 2
    if squeeze:
        img = img[:, :, None]
    big_h, big_w = img.shape[:2]
    rng = np.random.default_rng(seed)
    if overlap is None:
        overlap = int(round(min(big_h, big_w) * rng.uniform(0.10, 0.22)))
        overlap = int(np.clip(overlap, 6, 96))
    o = int(overlap)
    feather = max(0, int(feather))
    if o < 3 + 2 * feather:
        raise ValueError(f"overlap {o} too small for feather {feather}")
    if tile_size is None:
        if min(big_h, big_w) <= 2 * o + 1:
            raise ValueError(f"a {big_h}x{big_w} patch is too small for overlap {o}")
        w, x_off = _choose_period(img, o, rng, axis=1, cache=cache)
        h, y_off = _choose_period(img, o, rng, axis=0, cache=cache)
        tile_size = (h, w)
        if offset is None:
            offset = (y_off, x_off)
    h, w = int(tile_size[0]), int(tile_size[1])
    if h <= o or w <= o or h + o > big_h or w + o > big_w:
        raise ValueError(f"a {h}x{w} tile with overlap {o} does not fit a {big_h}x{big_w} patch")
    if offset is None:
        offset = (int(rng.integers(0, big_h - h - o + 1)), int(rng.integers(0, big_w - w - o + 1)))
    y0, x0 = int(offset[0]), int(offset[1])
    win = img[y0:y0 + h + o, x0:x0 + w + o]
    scale = 0.5 * (np.abs(np.diff(win, axis=0)).mean() + np.abs(np.diff(win, axis=1)).mean())
    lo, hi = 1 + feather, o - 1 - feather

    # 1. Columns: tile columns [0, o) from the right strip (wrap side) left of the cut, the left strip after it.
    left, right = win[:, :o], win[:, w:w + o]
    path_x = _min_cut(((left - right) ** 2).sum(axis=2), lo, hi)
    mask = _blend_mask(path_x, o, feather)[:, :, None]
    cols = win[:, :w].copy()
    cols[:, :o] = mask * right + (1.0 - mask) * left
    ratio_x = _cut_ratio(right, left, path_x, scale)

    # 2. Rows, on the column result: the bottom strip (wrap side) above the cut; the cut closes around x.
    top, bottom = cols[:o], cols[h:h + o]
    path_y = _min_cut_cyclic(((top - bottom) ** 2).sum(axis=2).T, lo, hi)
    mask_y = _blend_mask(path_y, o, feather).T[:, :, None]
    tile = cols[:h].copy()
    tile[:o] = mask_y * bottom + (1.0 - mask_y) * top
    ratio_y = _cut_ratio(bottom.transpose(1, 0, 2), top.transpose(1, 0, 2), path_y, scale)

    info = {"tile_size": (h, w), "overlap": o, "offset": (y0, x0), "seed": int(seed),
            "cut_ratio": float(0.5 * (ratio_x + ratio_y))}
    return (tile[:, :, 0] if squeeze else tile), info


def quilting_confidence(cut_ratio: float) -> float:
    """A backend confidence in [0, 0.75] from the cut ratio: 0.75 at ~1 (invisible cuts), 0 at 2.5 or worse.
    Capped below a lattice cut's because a quilted tile invents the repeat rather than finding it."""
    return float(0.75 * np.clip((2.5 - cut_ratio) / 1.5, 0.0, 1.0))


def place_wrap_seam(tile: np.ndarray) -> tuple[np.ndarray, tuple[int, int]]:
    """Roll a periodic tile so its wrap-around edges fall on the quietest lines (the smallest mean difference
    between neighbouring rows / columns, averaged over three lines): the same texture, its tile border where a
    residual seam would show least and where it cuts through the fewest features. Returns (tile, (dy, dx))."""
    t = np.asarray(tile, np.float32)
    a = t if t.ndim == 3 else t[:, :, None]
    col_cost = np.abs(a - np.roll(a, 1, axis=1)).mean(axis=(0, 2))     # [p]: between columns p - 1 and p
    row_cost = np.abs(a - np.roll(a, 1, axis=0)).mean(axis=(1, 2))
    box = np.ones(3, np.float32) / 3

    def quietest(cost):
        smooth = np.convolve(np.concatenate([cost[-1:], cost, cost[:1]]), box, mode="valid")
        return int(np.argmin(smooth))

    dx, dy = quietest(col_cost), quietest(row_cost)
    return np.roll(t, (-dy, -dx), axis=(0, 1)), (dy, dx)
