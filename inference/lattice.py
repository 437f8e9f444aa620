"""The repeat lattice of a texture crop, and a tile cut along it that repeats exactly.

find_lattice: the normalised autocorrelation of the (high-passed) luminance, computed with FFTs as a masked
correlation: the image is zero-padded to twice its size and, at every shift, the correlation over the overlap
of the image with its shifted self is divided by the energies of the two overlapping parts. A peak's height is
then a true correlation coefficient in [-1, 1] at every shift (it does not fade as the overlap shrinks) and
the crop's border cannot leak into the spectrum (nothing wraps around), which is what the periodic component of
the periodic-plus-smooth decomposition buys a circular autocorrelation. (Measured on synthetic lattices:
computing this masked correlation on the periodic component instead biased the peak positions by up to 2.3 %
at periods near half the crop, because the smooth component it removes is largest at the borders; on the
high-passed image the error stays below 0.5 %.)

Peaks: local maxima (5x5) above a floor, which must also stand above the correlation at half their shift (a
ridge of a striped pattern is not a peak). Candidate bases are pairs of the shortest peaks, Gauss-reduced; each
is scored by the mean correlation over all its lattice points inside the search window, and the best (the
smallest cell among near-ties, so a sub-lattice never wins) is refined by least squares over every lattice
point's sub-pixel (parabolic) peak position, so the period error shrinks with the number of repeats seen.

Stripes (one period direction): the other vector is put along the stripes, as long as the first.

'No lattice' (None) when the best basis correlates weakly (confidence below min_confidence) or a period does
not fit twice in the crop (the search window is half the crop in each direction).

combined_region: the tile made from the median of the crop's registered copies of it, not one cut.

Vectors are (dx, dy) in pixels of the input: dx along columns (to the right), dy along rows (down).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import cv2
import numpy as np
import scipy.fft as sfft

from .tileability import wrap_seam_ratio

_WORK_PX = 512          # the autocorrelation runs on a copy whose longer side is at most this
_PEAK_FLOOR = 0.25      # peaks below this correlation are not considered at all
_MIN_SHIFT = 2.0        # shorter shifts are the central lobe
_MAX_MULTIPLE = 8       # the whole repeat is looked for up to this many sub-periods along each vector
_SUPER_MARGIN = 0.08    # how much better a multiple of the basis must correlate to be the repeat
COMBINE_MAX_SHIFT = 0.15        # combined_region: a copy may drift this share of the tile from its place
COMBINE_MIN_CORRELATION = 0.5   # and must correlate this well with the first copy to be combined
COMBINE_MIN_COPIES = 3          # a median of fewer copies is no better than the one cut
COMBINE_MAX_COPIES = 12         # and more than this many adds time, not much else
COMBINE_MAX_TRIES = 64          # the nearest copies tried at most (most fit and register)
COMBINE_MAX_STEPS = 32          # lattice steps looked at along each vector


@dataclass
class Lattice:
    a: np.ndarray                 # (2,) first basis vector (dx, dy) in pixels: the more horizontal one, dx > 0
    b: np.ndarray                 # (2,) second basis vector, dy > 0
    confidence: float             # mean normalised autocorrelation at a, b, a+b, a-b (those in the window)
    one_dimensional: bool = False  # stripes: b was put along the stripes, not measured
    info: dict = field(default_factory=dict)

    @property
    def periods_px(self) -> tuple[float, float]:
        return float(np.hypot(*self.a)), float(np.hypot(*self.b))

    @property
    def cell_area(self) -> float:
        return float(abs(self.a[0] * self.b[1] - self.a[1] * self.b[0]))

    def as_list(self) -> list:
        return [[float(self.a[0]), float(self.a[1])], [float(self.b[0]), float(self.b[1])]]


def _grey(image: np.ndarray) -> np.ndarray:
    a = np.asarray(image, np.float32)
    if a.ndim == 3:
        a = a[..., :3].mean(axis=2) if a.shape[2] >= 3 else a[..., 0]
    return a


def _gauss_reduce(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lagrange-Gauss reduction: the shortest basis of the same lattice (|a| <= |b|, |a.b| <= |a|^2 / 2)."""
    a, b = np.asarray(a, np.float64).copy(), np.asarray(b, np.float64).copy()
    for _ in range(64):
        if a @ a > b @ b:
            a, b = b, a
        mu = np.round((a @ b) / (a @ a))
        if mu == 0:
            break
        b = b - mu * a
    if a @ a > b @ b:
        a, b = b, a
    return a, b


def _canonical(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """a the more horizontal vector with dx > 0, b with dy > 0."""
    if abs(a[0]) / (np.hypot(*a) + 1e-12) < abs(b[0]) / (np.hypot(*b) + 1e-12):
        a, b = b, a
    if a[0] < 0:
        a = -a
    if b[1] < 0:
        b = -b
    return a, b


class _Ncc:
    """The normalised autocorrelation map, centred: value(dx, dy) = map[cy + dy, cx + dx]."""

    def __init__(self, f: np.ndarray, max_fraction: float):
        h, w = f.shape
        sh, sw = sfft.next_fast_len(2 * h, real=True), sfft.next_fast_len(2 * w, real=True)
        f = f.astype(np.float64)
        spec = sfft.rfft2(f, s=(sh, sw))
        spec2 = sfft.rfft2(f * f, s=(sh, sw))
        mask = sfft.rfft2(np.ones_like(f), s=(sh, sw))
        num = sfft.irfft2(spec.conj() * spec, s=(sh, sw))
        e_a = sfft.irfft2(spec2.conj() * mask, s=(sh, sw))
        e_b = sfft.irfft2(mask.conj() * spec2, s=(sh, sw))
        ry, rx = int(np.ceil(h * max_fraction)) + 3, int(np.ceil(w * max_fraction)) + 3
        ry, rx = min(ry, h - 1), min(rx, w - 1)
        iy = np.arange(-ry, ry + 1) % sh
        ix = np.arange(-rx, rx + 1) % sw
        sub = np.ix_(iy, ix)
        # Floor: an overlap with (almost) no energy, e.g. a flat part of the image, correlates with nothing.
        floor = (1e-4 * float((f * f).sum())) ** 2 + 1e-30
        denom = np.sqrt(np.maximum(e_a[sub] * e_b[sub], floor))
        self.map = np.clip(num[sub] / denom, -1.0, 1.0).astype(np.float32)
        self.cy, self.cx = ry, rx
        self.limit = (w * max_fraction, h * max_fraction)   # |dx|, |dy| allowed for a lattice vector

    def inside(self, v, margin: float = 0.0) -> bool:
        return abs(v[0]) <= self.limit[0] - margin and abs(v[1]) <= self.limit[1] - margin

    def value(self, v) -> float:
        """Bilinear sample at a sub-pixel shift (0 outside the map)."""
        x, y = v[0] + self.cx, v[1] + self.cy
        hh, ww = self.map.shape
        if not (0 <= x <= ww - 1 and 0 <= y <= hh - 1):
            return 0.0
        x0, y0 = min(int(x), ww - 2), min(int(y), hh - 2)
        fx, fy = x - x0, y - y0
        m = self.map
        return float((1 - fy) * ((1 - fx) * m[y0, x0] + fx * m[y0, x0 + 1])
                     + fy * ((1 - fx) * m[y0 + 1, x0] + fx * m[y0 + 1, x0 + 1]))

    def values(self, pts: np.ndarray) -> np.ndarray:
        """Bilinear samples at K sub-pixel shifts (Kx2)."""
        pts = np.asarray(pts, np.float32).reshape(-1, 1, 2) + np.array([self.cx, self.cy], np.float32)
        return cv2.remap(self.map, pts[..., 0], pts[..., 1], cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_CONSTANT, borderValue=0.0).ravel()

    def peak_near(self, v, radius: int = 2) -> tuple[np.ndarray, float]:
        """Sub-pixel position and height of the maximum within radius of a predicted shift."""
        hh, ww = self.map.shape
        x0, y0 = int(round(v[0])) + self.cx, int(round(v[1])) + self.cy
        xa, xb = max(1, x0 - radius), min(ww - 2, x0 + radius)
        ya, yb = max(1, y0 - radius), min(hh - 2, y0 + radius)
        if xa > xb or ya > yb:
            return np.asarray(v, np.float64), 0.0
        window = self.map[ya:yb + 1, xa:xb + 1]
        j = int(np.argmax(window))
        py, px = ya + j // window.shape[1], xa + j % window.shape[1]
        return self._subpixel(py, px), float(self.map[py, px])

    def _subpixel(self, py: int, px: int) -> np.ndarray:
        m = self.map

        def offset(lo, mid, hi):
            d = lo - 2 * mid + hi
            return 0.0 if d >= -1e-9 else float(np.clip(0.5 * (lo - hi) / d, -0.5, 0.5))

        dx = offset(m[py, px - 1], m[py, px], m[py, px + 1])
        dy = offset(m[py - 1, px], m[py, px], m[py + 1, px])
        return np.array([px - self.cx + dx, py - self.cy + dy], np.float64)

    def peaks(self) -> list[tuple[np.ndarray, float]]:
        """Local maxima in the upper half plane (dy > 0, or dy == 0 and dx > 0), shortest first."""
        m = self.map
        dil = cv2.dilate(m, np.ones((5, 5), np.uint8))
        ys, xs = np.nonzero((m >= dil) & (m > _PEAK_FLOOR))
        out = []
        for py, px in zip(ys, xs):
            dx, dy = px - self.cx, py - self.cy
            if dy < 0 or (dy == 0 and dx <= 0) or np.hypot(dx, dy) < _MIN_SHIFT:
                continue
            if not (1 <= py < m.shape[0] - 1 and 1 <= px < m.shape[1] - 1):
                continue
            v = self._subpixel(py, px)
            if not self.inside(v):
                continue
            height = float(m[py, px])
            if not _stands_out(ncc=self, v=v, height=height):     # on a ridge: not a peak
                continue
            out.append((v, height))
        out.sort(key=lambda p: p[0] @ p[0])
        return out


_MN = np.array([(m, n) for m in range(-8, 9) for n in range(-8, 9) if (m, n) != (0, 0)], np.float64)


def _stands_out(ncc: "_Ncc", v, height: Optional[float] = None) -> bool:
    """A period stands above the correlation at half its shift (not so for a point on a stripe's ridge)."""
    if height is None:
        height = ncc.value(v)
    return ncc.value(np.asarray(v) / 2) < height - 0.1


def _lattice_points(ncc: _Ncc, a, b, margin: float = 0.0):
    """(coefficients Kx2, points Kx2) of the lattice inside the window, one of each +-pair (upper half plane)."""
    pts = _MN @ np.stack([a, b])
    upper = (pts[:, 1] > 1e-9) | ((np.abs(pts[:, 1]) <= 1e-9) & (pts[:, 0] > 0))
    inside = (np.abs(pts[:, 0]) <= ncc.limit[0] - margin) & (np.abs(pts[:, 1]) <= ncc.limit[1] - margin)
    keep = upper & inside
    return _MN[keep], pts[keep]


def _score(ncc: _Ncc, a, b) -> float:
    _, pts = _lattice_points(ncc, a, b)
    if len(pts) == 0:
        return -1.0
    return float(ncc.values(pts).mean())


def _refine(ncc: _Ncc, a, b, floor: float):
    for _ in range(3):
        rows, targets = [], []
        coefs, pts = _lattice_points(ncc, a, b, margin=2.0)
        for mn, p in zip(coefs, pts):
            q, height = ncc.peak_near(p, radius=2)
            if height >= floor:
                rows.append(mn)
                targets.append(q)
        if len(rows) < 2 or np.linalg.matrix_rank(np.asarray(rows, np.float64)) < 2:
            break
        basis, *_ = np.linalg.lstsq(np.asarray(rows, np.float64), np.asarray(targets), rcond=None)
        a, b = basis[0], basis[1]
    return a, b


def _full_repeat(ncc: _Ncc, a, b, score: float):
    """The lattice of the whole repeat where (a, b) is a sub-period of it: a gingham's small check under a larger
    over-check correlates well at one check's shift, and better at the over-check's. The shortest peaks
    (where the bases come from) are all multiples of the small check there, so multiples m a, n b that fit
    in the window are scored too; one that correlates clearly better (SUPER_MARGIN) than the basis replaces
    it, the smallest cell among near-ties. A plainly periodic pattern scores alike at every multiple, and one
    distorted by folds scores lower at the longer shifts, so neither is replaced.

    Every multiple's lattice points are points of the basis's lattice: the correlation is sampled once at
    those (coefficients i, j), and multiple (m, n) averages the ones with m | i and n | j."""
    reach = int(np.ceil(max(ncc.limit) / max(min(np.hypot(*a), np.hypot(*b)), 1e-6)))
    i, j = np.meshgrid(np.arange(-reach, reach + 1), np.arange(0, reach + 1), indexing="ij")
    i, j = i.ravel(), j.ravel()
    pts = i[:, None] * np.asarray(a, np.float64) + j[:, None] * np.asarray(b, np.float64)
    keep = ((j > 0) | (i > 0)) & (np.abs(pts[:, 0]) <= ncc.limit[0]) & (np.abs(pts[:, 1]) <= ncc.limit[1])
    i, j, values = i[keep], j[keep], ncc.values(pts[keep])
    best = (score, 1, 1, 1)
    for m in range(1, _MAX_MULTIPLE + 1):
        for n in range(1, _MAX_MULTIPLE + 1):
            if m * n == 1 or not (ncc.inside(m * np.asarray(a)) and ncc.inside(n * np.asarray(b))):
                continue
            on = (i % m == 0) & (j % n == 0)
            if not on.any():                  # no lattice point of this multiple inside the window
                continue
            s = float(values[on].mean())
            if s > best[0] + 0.02 or (s > best[0] - 0.02 and m * n < best[1] and s > score + _SUPER_MARGIN):
                best = (s, m * n, m, n)
    if best[0] < score + _SUPER_MARGIN:
        return a, b, score
    s, _, m, n = best
    a2, b2 = _refine(ncc, m * np.asarray(a), n * np.asarray(b), floor=max(_PEAK_FLOOR, 0.5 * s))
    return a2, b2, s


def _confidence(ncc: _Ncc, a, b) -> float:
    values = []
    for v in (a, b, a + b, a - b):
        if ncc.inside(v, margin=1.0):
            values.append(ncc.peak_near(v, radius=1)[1])
    return float(np.clip(np.mean(values), 0.0, 1.0)) if values else 0.0


def _highpass(grey: np.ndarray, sigma: float) -> np.ndarray:
    """grey minus a wide Gaussian blur (mirrored borders), the blur computed on a small copy: removes the shading
    that delighting left without touching periods up to half the crop much (gain >= 0.9 at a period of half)."""
    h, w = grey.shape
    scale = min(1.0, 64.0 / min(h, w))
    small = cv2.resize(grey, (max(4, int(round(w * scale))), max(4, int(round(h * scale)))),
                       interpolation=cv2.INTER_AREA)
    low = cv2.GaussianBlur(small, (0, 0), max(0.5, sigma * scale), borderType=cv2.BORDER_REFLECT101)
    low = cv2.resize(low, (w, h), interpolation=cv2.INTER_LINEAR)
    f = grey - low
    return f - f.mean()


def find_lattice(image: np.ndarray, min_confidence: float = 0.5, max_fraction: float = 0.5) -> Optional[Lattice]:
    """The repeat lattice of a crop (HxW or HxWxC, any range), or None when there is no convincing one.

    max_fraction: the longest period component allowed, as a fraction of the crop (0.5: two repeats).
    """
    grey = _grey(image)
    h, w = grey.shape
    if min(h, w) < 16:
        return None
    scale = min(1.0, _WORK_PX / max(h, w))
    if scale < 1.0:
        grey = cv2.resize(grey, (max(16, int(round(w * scale))), max(16, int(round(h * scale)))),
                          interpolation=cv2.INTER_AREA)
    sh, sw = grey.shape
    sx, sy = sw / w, sh / h            # vectors found at the small size are divided by these
    f = _highpass(grey.astype(np.float32), sigma=min(sh, sw) / 5.0).astype(np.float64)
    if f.std() < 1e-6:
        return None                     # flat: no pattern to lock onto
    ncc = _Ncc(f, max_fraction)
    peaks = ncc.peaks()
    if not peaks:
        return None
    best_height = max(p[1] for p in peaks)
    strong = [p for p in peaks if p[1] >= max(_PEAK_FLOOR, 0.6 * best_height)][:10]

    candidates = []
    for i, (va, _) in enumerate(strong):
        for vb, _ in strong[i + 1:]:
            cross = abs(va[0] * vb[1] - va[1] * vb[0])
            if cross < 0.25 * np.hypot(*va) * np.hypot(*vb):
                continue
            a, b = _gauss_reduce(va, vb)
            if _stands_out(ncc, a) and _stands_out(ncc, b):   # a reduced vector on a ridge is no period
                candidates.append((a, b, False))
        # Stripes: a vector along the stripes, as long as the period, if the pattern is constant along it.
        along = np.array([-va[1], va[0]])
        if all(ncc.value(along * t) > 0.9 * ncc.value(va) for t in (0.25, 0.5, 0.75, 1.0)):
            candidates.append((va.copy(), along, True))
    if not candidates:
        return None
    scored = [(_score(ncc, a, b), abs(a[0] * b[1] - a[1] * b[0]), a, b, one_d) for a, b, one_d in candidates]
    top = max(s[0] for s in scored)
    near = [s for s in scored if s[0] >= top - 0.05]
    score, _, a, b, one_d = min(near, key=lambda s: s[1])
    if not one_d:
        a, b = _refine(ncc, a, b, floor=max(_PEAK_FLOOR, 0.5 * score))
        a, b, score = _full_repeat(ncc, a, b, score)
    conf = _confidence(ncc, a, b)
    if one_d:
        conf = min(conf, ncc.peak_near(a, radius=1)[1])
    if not (ncc.inside(a) and ncc.inside(b)) or min(np.hypot(*a), np.hypot(*b)) < _MIN_SHIFT:
        return None
    a_full = np.array([a[0] / sx, a[1] / sy])
    b_full = np.array([b[0] / sx, b[1] / sy])
    a_full, b_full = _canonical(a_full, b_full)
    if conf < min_confidence:
        return None
    return Lattice(a_full, b_full, conf, one_dimensional=one_d, info={"score": score, "work_scale": scale})


def rectangular_cell(lattice: Lattice, max_coefficient: int = 4, max_cells: int = 4,
                     tolerance: float = 0.03) -> tuple[np.ndarray, np.ndarray, bool]:
    """Two lattice vectors at a right angle (within tolerance, as |cos|) spanning at most max_cells basis cells,
    so a rectangle repeats without shearing the motif (a rotated or half-drop lattice); its aspect ratio at
    most 3 (2 beyond two cells). Among those, the one
    closest to the image axes wins (a diagonal lattice keeps its orientation rather than being turned by 45
    degrees), then the smallest. Falls back to the basis itself (sheared into a rectangle by the caller) when
    there is none. Returns (u, v, is_rectangular), canonical (u the more horizontal, dx > 0; v with dy > 0)."""
    a, b = np.asarray(lattice.a, np.float64), np.asarray(lattice.b, np.float64)
    cell = lattice.cell_area
    best = None
    vectors = []
    for m in range(-max_coefficient, max_coefficient + 1):
        for n in range(0, max_coefficient + 1):
            if (n > 0 or m > 0) and np.gcd(m, n) == 1:
                vectors.append(m * a + n * b)
    for i, u in enumerate(vectors):
        for v in vectors[i + 1:]:
            lu, lv = np.hypot(*u), np.hypot(*v)
            if abs(u @ v) > tolerance * lu * lv:
                continue
            area = abs(u[0] * v[1] - u[1] * v[0])
            if area > max_cells * cell * 1.001 or area < 0.5 * cell:
                continue
            aspect = max(lu, lv) / min(lu, lv)
            # A long thin rectangle is a poor tile (and is mostly a tolerance accident): the more cells it
            # spans, the squarer it must be.
            if aspect > (3.0 if area <= 2.001 * cell else 2.0):
                continue
            cu, cv = _canonical(u, v)
            rotation = np.degrees(abs(np.arctan2(cu[1], cu[0])))
            key = (round(rotation / 2.0), round(area / cell, 3), max(lu, lv) / min(lu, lv))
            if best is None or key < best[0]:
                best = (key, cu, cv)
    if best is None:
        u, v = _canonical(a, b)
        return u, v, False
    return best[1], best[2], True


def _cell(lattice: Lattice, periods, rectangular: bool) -> tuple[np.ndarray, np.ndarray]:
    if rectangular:
        u, v, _ = rectangular_cell(lattice)
    else:
        u, v = _canonical(np.asarray(lattice.a, np.float64), np.asarray(lattice.b, np.float64))
    return u * int(periods[0]), v * int(periods[1])


def rectify_region(image: np.ndarray, lattice: Lattice, periods=(1, 1), phase=(0.0, 0.0), extra: int = 0,
                   rectangular: bool = True, size: Optional[tuple[int, int]] = None
                   ) -> tuple[np.ndarray, tuple[int, int], int]:
    """Resample periods=(k1, k2) cells of the lattice, plus `extra` pixels more on the right and at the bottom at
    the same spacing, into an axis-aligned image. Returns (region, (th, tw), extra_used): region[:th, :tw] is
    the repeating tile and region[:, tw:] / region[th:] continue it (for a seam-cut at the wrap; see
    inference.quilting). extra is shrunk when the region would not fit inside the crop.

    The cell is a rectangle of lattice vectors where one exists (rectangular=True: a rotated lattice comes out
    un-rotated and undistorted), else the basis parallelogram sheared into a rectangle. Tile size ~ the cell's
    side lengths in pixels (or size=(th, tw)). phase shifts the cut by fractions of the basis vectors (a, b); a
    phase that would read outside the crop is shrunk. Borders wrap when the crop itself tiles, else they are
    mirrored (which a region inside the crop never reaches).
    """
    img = np.asarray(image, np.float32)
    cut = _Cut.of(img, lattice, periods, phase, extra, rectangular, size)
    return cut.warp(img, cut.matrix), (cut.th, cut.tw), cut.extra


def combined_region(image: np.ndarray, lattice: Lattice, periods=(1, 1), phase=(0.0, 0.0), extra: int = 0,
                    rectangular: bool = True, max_shift: float = COMBINE_MAX_SHIFT
                    ) -> tuple[np.ndarray, tuple[int, int], int, int]:
    """rectify_region's region made from its copies a whole number of lattice vectors apart that lie inside the
    crop (at most COMBINE_MAX_COPIES, the nearest). Each copy is registered to the first by the shift (at most
    max_shift of the tile's shorter side) at which it correlates best with it, and the per-pixel median of the
    registered copies replaces the single cut: noise, a blemish and the shading left in one repeat do not
    survive it; the repeat's own pattern does. Returns (region, (th, tw), extra_used, copies): copies is 1
    where fewer than COMBINE_MIN_COPIES fit or register, and the region is then rectify_region's."""
    img = np.asarray(image, np.float32)
    cut = _Cut.of(img, lattice, periods, phase, extra, rectangular, None)
    reference = cut.warp(img, cut.matrix)
    h, w = img.shape[:2]
    step = cut.matrix[:, :2]                                       # crop pixels per region pixel
    r = int(np.ceil(max_shift * min(cut.th, cut.tw)))
    # A copy lies a whole number of lattice vectors away (not only whole tiles: the tile may span several
    # periods), the nearest first.
    a, b = np.asarray(lattice.a, np.float64), np.asarray(lattice.b, np.float64)
    n = int(min(np.ceil(max(w, h) / max(min(np.hypot(*a), np.hypot(*b)), 1.0)), COMBINE_MAX_STEPS))
    ij = np.stack(np.meshgrid(np.arange(-n, n + 1), np.arange(-n, n + 1)), axis=-1).reshape(-1, 2)
    shifts = ij[:, :1] * a + ij[:, 1:] * b
    length = np.hypot(shifts[:, 0], shifts[:, 1])
    keep = (length > 0) & (length <= np.hypot(w, h))
    offsets = shifts[keep][np.argsort(length[keep], kind="stable")][:COMBINE_MAX_TRIES]
    template = _grey(reference)
    copies = [reference]
    for t in offsets:
        wide = cut.matrix.copy()
        wide[:, 2] += t - step @ np.array([r, r], np.float64)     # the copy with r pixels more on every side
        if not cut.inside(wide, w, h, margin=2 * r):
            continue
        around = cut.warp(img, wide, grow=2 * r)
        score = cv2.matchTemplate(_grey(around), template, cv2.TM_CCOEFF_NORMED)
        _, best, _, (ox, oy) = cv2.minMaxLoc(score)
        if best < COMBINE_MIN_CORRELATION or not (0 < ox < 2 * r and 0 < oy < 2 * r):
            continue                      # unlike the first, or drifted as far as the search reaches: not it
        d = np.array([ox + _vertex(score[oy, max(ox - 1, 0)], score[oy, ox], score[oy, min(ox + 1, 2 * r)]),
                      oy + _vertex(score[max(oy - 1, 0), ox], score[oy, ox], score[min(oy + 1, 2 * r), ox])])
        moved = cut.matrix.copy()
        moved[:, 2] += t + step @ (d - r)
        copies.append(cut.warp(img, moved))
        if len(copies) == COMBINE_MAX_COPIES:                      # the nearest ones: enough for a median
            break
    if len(copies) < COMBINE_MIN_COPIES:
        return reference, (cut.th, cut.tw), cut.extra, 1
    return np.median(np.stack(copies), axis=0).astype(np.float32), (cut.th, cut.tw), cut.extra, len(copies)


def _vertex(left: float, mid: float, right: float) -> float:
    """Sub-pixel offset of a parabola's peak through three samples (0 where they do not bend down)."""
    bend = left - 2.0 * mid + right
    return float(np.clip(0.5 * (left - right) / bend, -0.5, 0.5)) if bend < 0 else 0.0


@dataclass
class _Cut:
    """Where rectify_region reads a region: dst pixel (x, y) -> src matrix @ (x, y, 1); the tile vectors u, v
    in crop pixels; the tile's size and the extra pixels kept; the border mode."""
    matrix: np.ndarray
    u: np.ndarray
    v: np.ndarray
    th: int
    tw: int
    extra: int
    border: int

    @staticmethod
    def of(img, lattice, periods, phase, extra, rectangular, size) -> "_Cut":
        h, w = img.shape[:2]
        u, v = _cell(lattice, periods, rectangular)
        if size is None:
            tw, th = max(2, int(round(np.hypot(*u)))), max(2, int(round(np.hypot(*v))))
        else:
            th, tw = int(size[0]), int(size[1])
        centre = np.array([(w - 1) / 2.0, (h - 1) / 2.0])
        base_shift = float(phase[0]) * np.asarray(lattice.a) + float(phase[1]) * np.asarray(lattice.b)
        extra = max(0, int(extra))

        def fits(origin, ue, ve):
            pts = np.array([[0, 0], ue, ve, ue + ve]) + origin
            return (pts[:, 0].min() >= 0 and pts[:, 0].max() <= w - 1
                    and pts[:, 1].min() >= 0 and pts[:, 1].max() <= h - 1)

        origin = None
        while origin is None:
            ue, ve = u * (tw + extra) / tw, v * (th + extra) / th
            shift = base_shift
            for _ in range(8):
                candidate = centre - (ue + ve) / 2.0 + shift
                if fits(candidate, ue, ve):
                    origin = candidate
                    break
                shift = shift * 0.5
            if origin is None:
                if extra == 0:
                    origin = centre - (ue + ve) / 2.0       # does not fit at all: mirrored borders fill in
                else:
                    extra //= 2
        matrix = np.array([[u[0] / tw, v[0] / th, origin[0]],
                           [u[1] / tw, v[1] / th, origin[1]]], np.float64)
        try:
            periodic_source = wrap_seam_ratio(img) < 1.2
        except ValueError:
            periodic_source = False
        return _Cut(matrix, u, v, th, tw, extra, cv2.BORDER_WRAP if periodic_source else cv2.BORDER_REFLECT101)

    def inside(self, matrix: np.ndarray, w: int, h: int, margin: int = 0) -> bool:
        n, m = self.tw + self.extra + margin, self.th + self.extra + margin
        pts = np.array([[0, 0, 1], [n, 0, 1], [0, m, 1], [n, m, 1]], np.float64) @ matrix.T
        return bool(pts[:, 0].min() >= 0 and pts[:, 0].max() <= w - 1 and pts[:, 1].min() >= 0
                    and pts[:, 1].max() <= h - 1)

    def warp(self, img: np.ndarray, matrix: np.ndarray, grow: int = 0) -> np.ndarray:
        size = (self.tw + self.extra + grow, self.th + self.extra + grow)
        out = cv2.warpAffine(img, matrix, size, flags=cv2.INTER_CUBIC | cv2.WARP_INVERSE_MAP,
                             borderMode=self.border)
        return np.clip(out, float(img.min()), float(img.max())).astype(np.float32)


def cut_period_tile(image: np.ndarray, lattice: Lattice, periods=(1, 1), phase=(0.0, 0.0),
                    rectangular: bool = True, size: Optional[tuple[int, int]] = None) -> np.ndarray:
    """Resample exactly periods=(k1, k2) cells of the lattice into an axis-aligned tile that repeats
    (size ~ the cell's side lengths in pixels). See rectify_region for the cell, the phase and the borders."""
    region, (th, tw), _ = rectify_region(image, lattice, periods, phase, 0, rectangular, size)
    return region[:th, :tw]


def resize_periodic(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Resize a tile to size=(h, w) keeping it tileable: every interpolation and prefilter wraps around."""
    img = np.asarray(image, np.float32)
    h, w = img.shape[:2]
    th, tw = int(size[0]), int(size[1])
    if (th, tw) == (h, w):
        return img.copy()
    fy, fx = h / th, w / tw
    if max(fx, fy) > 1.0:                       # downscaling: a wrapped Gaussian prefilter against aliasing
        pad = int(np.ceil(3 * 0.5 * max(fx, fy))) + 1
        padded = cv2.copyMakeBorder(img, pad, pad, pad, pad, cv2.BORDER_WRAP)
        sx, sy = max(1e-3, 0.5 * np.sqrt(max(fx ** 2 - 1, 0))), max(1e-3, 0.5 * np.sqrt(max(fy ** 2 - 1, 0)))
        padded = cv2.GaussianBlur(padded, (0, 0), sigmaX=sx, sigmaY=sy)
        img = padded[pad:pad + h, pad:pad + w]
    xs = ((np.arange(tw, dtype=np.float32) + 0.5) * fx - 0.5)[None, :].repeat(th, axis=0)
    ys = ((np.arange(th, dtype=np.float32) + 0.5) * fy - 0.5)[:, None].repeat(tw, axis=1)
    out = cv2.remap(img, xs, ys, interpolation=cv2.INTER_CUBIC, borderMode=cv2.BORDER_WRAP)
    return np.clip(out, float(img.min()), float(img.max())).astype(np.float32)
