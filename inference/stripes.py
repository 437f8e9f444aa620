"""Stripes: a pattern that varies along one direction only, found by its 1-D profile and rebuilt as a tile.

A striped fabric has no 2-D repeat lattice (it is invariant along its stripes), so the lattice search finds none
and seam-cut quilting breaks the stripes into wedges. Here a stripe pattern is modelled as

    colour(x) = profile(frac(f · x)),   f = the wave vector in cycles per pixel (normal to the stripes)

find_stripes decides by the coherence of the crop's structure tensor: stripes and ribs have gradients of one
orientation (coherence near 1, even where folds bend them), checks and plaids two crossing ones, prints and
pile none (on the Cycles dev set, at blurs of 0.7 and 1.5 px: stripes and corduroy 0.86-0.99, everything
else at most 0.72). The
dominant gradient direction is the stripes' normal; the period is the shortest strong peak of the
autocorrelation of the crop averaged along the stripes, refined to the nearby peak of the crop's Fourier
magnitude (the crop's mean frequency, which the tile must repeat at); straight stripes are then refined by
maximising the share of the luminance variance a binned 1-D profile explains (R²).

stripe_tile registers every repeat the crop shows onto one period (every pixel falls in a bin of frac(f · x)),
takes the per-bin median colour (what noise, shading left over and small folds do not share), and renders a
W x H tile with a wave vector snapped to whole cycles across the tile, so the tile repeats exactly. W and H are
chosen near the crop's size where the snap changes the period and angle least.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import cv2
import numpy as np

_LUMA = np.array([0.2126, 0.7152, 0.0722], np.float32)
_WORK_PX = 256               # the search runs on a copy whose longer side is at most this
MIN_PERIODS = 2.0            # a stripe period must fit at least this often across the crop
MIN_COHERENCE = 0.85         # structure-tensor coherence for a crop to count as striped
MIN_EXPLAINED = 0.55         # R² of the 1-D profile it must reach too (a wrong period explains less)
MIN_LAG_SIGMA_PX = 3.0       # the local phase is averaged over at least this (px): finer, it follows noise
MIN_REGISTERED_EXPLAINED = 0.65   # registering fits some profile to anything striped: it must fit well
MIN_RAMP = 0.05             # a phase ramp of the local lag above this share of |f|: a sideband, not the mean
MAX_PEAK_SHIFT = 0.25        # the Fourier peak is looked for within this share of the guessed frequency
MULTIPLE_TOLERANCE = 0.1    # R² within this of the best: a multiple of the period, which fits about as well
FEW_PERIODS = 4.0            # fewer periods than this across the crop: the straight fit is a candidate too
FEW_PERIODS_FITTED = 2      # of the autocorrelation's strongest peaks (each fit is a local search of the R²)
GLOBAL_EXPLAINED = 0.6       # a period whose straight profile explains this much is chosen without registering


@dataclass
class Stripes:
    frequency: tuple[float, float]     # (fx, fy) cycles per pixel of the crop (x to the right, y down)
    explained: float                   # share of the luminance variance the 1-D profile explains
    coherence: float = 1.0             # how much the crop's gradients share one orientation
    lag: Optional[np.ndarray] = None   # local phase lag in cycles (at the search's work size), where folds bend them

    @property
    def period_px(self) -> float:
        return 1.0 / math.hypot(*self.frequency)

    @property
    def angle_deg(self) -> float:
        """Direction of the wave vector (normal to the stripes), degrees from +x, in [0, 180)."""
        return math.degrees(math.atan2(self.frequency[1], self.frequency[0])) % 180.0


def _grey(image: np.ndarray) -> np.ndarray:
    a = np.asarray(image, np.float32)
    return a[:, :, :3] @ _LUMA if a.ndim == 3 else a


def _phase(shape, f) -> np.ndarray:
    h, w = shape
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    return ((xs + 0.5) * f[0] + (ys + 0.5) * f[1]) % 1.0


def local_phase(grey: np.ndarray, f, periods: float = 0.75) -> np.ndarray:
    """The stripes' local phase lag in cycles (HxW): the phase of the image demodulated at f (its complex
    response to exp(-2πi f·x), averaged by a Gaussian of `periods` periods: wide enough to cancel the
    profile's harmonics, narrow enough to follow folds a few periods long). Subtracted from f·x it registers
    stripes that folds and drape bend or shift, so every repeat lands on the same profile."""
    g = np.asarray(grey, np.float64)
    g = g - g.mean()
    ang = 2 * np.pi * _phase(g.shape, f)
    sigma = max(MIN_LAG_SIGMA_PX, periods / math.hypot(*f))
    re = cv2.GaussianBlur((g * np.cos(ang)).astype(np.float32), (0, 0), sigma)
    im = cv2.GaussianBlur((-g * np.sin(ang)).astype(np.float32), (0, 0), sigma)
    return _phase_lag(re, im).astype(np.float64)


def _mean_slope(lag: np.ndarray) -> tuple[float, float]:
    """Mean gradient (cycles per px, x and y) of a wrapped phase-lag field, from neighbouring phasors."""
    z = np.exp(2j * np.pi * lag)
    gx = np.angle((z[:, 1:] * np.conj(z[:, :-1])).mean()) / (2 * np.pi)
    gy = np.angle((z[1:, :] * np.conj(z[:-1, :])).mean()) / (2 * np.pi)
    return float(gx), float(gy)


def registered_phase(shape, f, lag: Optional[np.ndarray]) -> np.ndarray:
    """frac(f·x - lag): where in the stripes' period each pixel lies."""
    base = _phase(shape, f)
    return base if lag is None else (base - lag) % 1.0


def _phase_lag(z_re: np.ndarray, z_im: np.ndarray) -> np.ndarray:
    """The lag in cycles of a demodulated response: for a profile P(f·x - lag) the low-passed
    response to exp(-2πi f·x) is proportional to exp(-2πi lag)."""
    return -np.arctan2(z_im, z_re) / (2 * np.pi)


def _resize_lag(lag: np.ndarray, shape) -> np.ndarray:
    """A phase-lag field at another size (resampled as a unit phasor, so wrapping does not smear it)."""
    h, w = shape
    c = cv2.resize(np.cos(2 * np.pi * lag).astype(np.float32), (w, h), interpolation=cv2.INTER_LINEAR)
    s = cv2.resize(np.sin(2 * np.pi * lag).astype(np.float32), (w, h), interpolation=cv2.INTER_LINEAR)
    return np.arctan2(s, c).astype(np.float64) / (2 * np.pi)


def _explained(grey: np.ndarray, f, bins: int, lag: Optional[np.ndarray] = None) -> float:
    """R² of the binned mean profile of grey over frac(f · x - lag)."""
    idx = np.minimum((registered_phase(grey.shape, f, lag) * bins).astype(np.int64), bins - 1).ravel()
    v = grey.ravel().astype(np.float64)
    count = np.bincount(idx, minlength=bins)
    mean = np.bincount(idx, weights=v, minlength=bins) / np.maximum(count, 1)
    sst = float(((v - v.mean()) ** 2).sum())
    if sst <= 1e-12:
        return 0.0
    sse = float(((v - mean[idx]) ** 2).sum())
    return 1.0 - sse / sst


def _bins(f) -> int:
    return int(np.clip(round(1.0 / math.hypot(*f)), 8, 256))


def _refine(grey: np.ndarray, f, steps=((1.0, 0.01), (0.25, 0.0025))) -> tuple[tuple, float]:
    """Coordinate search over (angle, period) around f, coarse to fine, for the straight profile's R²."""
    period, angle = 1.0 / math.hypot(*f), math.atan2(f[1], f[0])
    best = _explained(grey, f, _bins(f))
    for d_angle, d_rel in steps:
        for _ in range(4):
            improved = False
            for da, dp in ((-1, 0), (1, 0), (0, -1), (0, 1)):
                a = angle + math.radians(da * d_angle)
                p = period * (1.0 + dp * d_rel)
                cand = (math.cos(a) / p, math.sin(a) / p)
                r2 = _explained(grey, cand, _bins(cand))
                if r2 > best + 1e-5:
                    best, angle, period, improved = r2, a, p, True
            if not improved:
                break
    return (math.cos(angle) / period, math.sin(angle) / period), best


def orientation_coherence(grey: np.ndarray, sigma: float = 1.0) -> tuple[float, float]:
    """(coherence, angle) of the whole image's structure tensor: coherence 1 when every gradient has one
    orientation (stripes, ribs), near 0 for two crossing orientations (checks, plaids) or none (prints, pile);
    angle of the dominant gradient direction in degrees from +x (y down)."""
    g = cv2.GaussianBlur(np.asarray(grey, np.float32), (0, 0), sigma)
    gx, gy = cv2.Sobel(g, cv2.CV_32F, 1, 0), cv2.Sobel(g, cv2.CV_32F, 0, 1)
    j11, j22, j12 = float((gx * gx).sum()), float((gy * gy).sum()), float((gx * gy).sum())
    if j11 + j22 <= 1e-12:
        return 0.0, 0.0
    return math.hypot(j11 - j22, 2 * j12) / (j11 + j22), 0.5 * math.degrees(math.atan2(2 * j12, j11 - j22))


def is_striped(image: np.ndarray, min_coherence: float = MIN_COHERENCE) -> bool:
    """Whether the crop's gradients share one orientation as stripes' do (find_stripes' first test), whether
    or not a repeat of them is then found."""
    grey = _grey(image)
    h, w = grey.shape
    s = min(1.0, _WORK_PX / max(h, w))
    if s < 1.0:
        grey = cv2.resize(grey, (max(8, round(w * s)), max(8, round(h * s))), interpolation=cv2.INTER_AREA)
    return min(grey.shape) >= 16 and float(grey.std()) >= 1e-3 and orientation_coherence(grey)[0] >= min_coherence


def _projected_signal(grey: np.ndarray, normal, step: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """The image averaged along the stripes: its mean over pixels binned by s = x · normal (step px bins),
    mean removed, and a weight per bin (0 where too few pixels fall, at the ends of a diagonal)."""
    h, w = grey.shape
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    s = (xs + 0.5) * normal[0] + (ys + 0.5) * normal[1]
    idx = ((s - s.min()) / step).astype(np.int64).ravel()
    count = np.bincount(idx)
    sig = np.bincount(idx, weights=grey.ravel().astype(np.float64)) / np.maximum(count, 1)
    ok = (count >= max(3, 0.2 * count.max())).astype(np.float64)
    sig = (sig - (sig * ok).sum() / max(ok.sum(), 1)) * ok
    return sig, ok


def _candidate_periods(sig: np.ndarray, ok: np.ndarray, step: float, max_period: float) -> list[float]:
    """Lags (px) of the peaks of the signal's normalised autocorrelation, strongest first."""
    n = len(sig)
    F, M = np.fft.rfft(sig, 2 * n), np.fft.rfft(ok, 2 * n)
    corr = np.fft.irfft(F * np.conj(F), 2 * n)[:n]
    overlap = np.fft.irfft(M * np.conj(M), 2 * n)[:n]
    norm = corr / max(corr[0], 1e-12) * overlap[0] / np.maximum(overlap, 1)
    lo, hi = int(2.0 / step), int(min(max_period, n * step / MIN_PERIODS) / step)
    peaks = [i for i in range(max(lo, 1), min(hi, n - 1))
             if norm[i] > norm[i - 1] and norm[i] >= norm[i + 1] and norm[i] > 0.2]
    kept: list[int] = []
    for i in sorted(peaks, key=lambda i: -norm[i]):     # one lag per peak: drop the shoulders of a kept one
        if all(abs(i - k) > max(2, 0.08 * k) for k in kept):
            kept.append(i)
    return [i * step for i in kept]


def _fourier_peak(grey: np.ndarray, f, span_bins: float = 1.0, rounds: int = 4, points: int = 7) -> tuple[float, float]:
    """The wave vector near f where the crop's Fourier magnitude peaks (Hann window, mean removed): the
    straight wave that fits the whole crop best. A grid search, coarse to fine, of the DFT evaluated
    directly (separable in x and y), starting span_bins Fourier bins either side of f."""
    g = np.asarray(grey, np.float64)
    h, w = g.shape
    g = (g - g.mean()) * np.outer(np.hanning(h), np.hanning(w))
    xs, ys = np.arange(w) + 0.5, np.arange(h) + 0.5
    fx, fy = float(f[0]), float(f[1])
    # A Fourier bin is a large share of a long period's frequency (a crop that holds two or three periods of
    # wide or unevenly spaced stripes): there the search keeps within MAX_PEAK_SHIFT of |f|, or it climbs to
    # the second harmonic, which is often the stronger.
    reach = MAX_PEAK_SHIFT * math.hypot(fx, fy)
    dx, dy = min(span_bins / w, reach), min(span_bins / h, reach)
    for _ in range(rounds):
        gx = fx + np.linspace(-dx, dx, points)
        gy = fy + np.linspace(-dy, dy, points)
        row = g @ np.exp(-2j * np.pi * np.outer(xs, gx))              # (h, points): the sum over x
        mags = np.abs(np.exp(-2j * np.pi * np.outer(gy, ys)) @ row)   # (points, points): then over y
        iy, ix = np.unravel_index(int(np.argmax(mags)), mags.shape)
        fx, fy = float(gx[ix]), float(gy[iy])
        dx, dy = 2 * dx / (points - 1), 2 * dy / (points - 1)
    return fx, fy


def _refine_period(sig: np.ndarray, step: float, period: float, span: float = 0.04) -> float:
    """The period near `period` where the signal's Fourier magnitude peaks (fine search over ±span)."""
    s = np.arange(len(sig)) * step
    trial = period * (1.0 + np.linspace(-span, span, 161))
    mags = np.abs(np.exp(-2j * np.pi * s[None, :] / trial[:, None]) @ sig)
    return float(trial[int(np.argmax(mags))])


def find_stripes(image: np.ndarray, min_coherence: float = MIN_COHERENCE,
                 min_explained: float = MIN_EXPLAINED, candidates: int = 6) -> Optional[Stripes]:
    """The crop's stripe wave vector, or None when it is not striped: its gradients do not share one
    orientation (coherence below min_coherence), no period repeats MIN_PERIODS times, or a 1-D profile
    explains less than min_explained of the luminance. Each candidate period (autocorrelation peak, refined
    on the Fourier magnitude) is scored by the R² of its profile, registered locally where that explains
    more; where the crop holds few periods, the straight profile's own best fit near the period (and near its
    half and third) is scored too. Straight stripes: the shortest period within MULTIPLE_TOLERANCE of the best
    R² wins (a multiple of the period fits about as well); registered ones: the best registered R²."""
    grey = _grey(image)
    h, w = grey.shape
    s = min(1.0, _WORK_PX / max(h, w))
    if s < 1.0:
        grey = cv2.resize(grey, (max(8, round(w * s)), max(8, round(h * s))), interpolation=cv2.INTER_AREA)
    if min(grey.shape) < 16 or float(grey.std()) < 1e-3:
        return None
    coherence, angle = orientation_coherence(grey)
    if coherence < min_coherence:
        return None
    normal = (math.cos(math.radians(angle)), math.sin(math.radians(angle)))
    step = 0.5
    sig, ok = _projected_signal(grey, normal, step)
    extent = abs(grey.shape[1] * normal[0]) + abs(grey.shape[0] * normal[1])     # the crop's span across them
    scored = []
    periods = _candidate_periods(sig, ok, step, max(grey.shape))[:candidates]
    for rank, period in enumerate(periods):
        period = _refine_period(sig, step, period, span=max(0.04, 0.75 * step / period))
        # The tile repeats at 1/|f|, so f must be the crop's mean frequency (a 2 % error drifts by a whole
        # period over 50 of them). Where folds bend the stripes a little, that is the peak of the crop's
        # Fourier magnitude. Where they bend them much, the peak is a sideband; the local lag then shows a
        # ramp, which goes into f.
        f = _fourier_peak(grey, (normal[0] / period, normal[1] / period))
        lag = local_phase(grey, f)
        gx, gy = _mean_slope(lag)
        if MIN_RAMP * math.hypot(*f) < math.hypot(gx, gy) < 0.25 * math.hypot(*f):
            f = (f[0] - gx, f[1] - gy)
            lag = local_phase(grey, f)
        scored.append((_explained(grey, f, _bins(f)), _explained(grey, f, _bins(f), lag), 1 / math.hypot(*f), f,
                       lag))
        if rank < FEW_PERIODS_FITTED and extent / period < FEW_PERIODS:
            # Few periods in the crop: a Fourier bin is a large share of the frequency and the peak can sit
            # on a harmonic (unevenly spaced stripes put most of their energy there). The straight profile's
            # own fit, searched around the autocorrelation's period, is a candidate too, and so are its half
            # and third, so that a multiple of the period, which fits about as well, loses to the period itself
            # (the shortest of the best is chosen below).
            f, r2 = _refine(grey, (normal[0] / period, normal[1] / period))
            scored.append((r2, r2, 1 / math.hypot(*f), f, None))
            for k in (2, 3):
                if period / k >= 2.0:
                    fk = (f[0] * k, f[1] * k)
                    r2k = _explained(grey, fk, _bins(fk))
                    scored.append((r2k, r2k, 1 / math.hypot(*fk), fk, None))
    if not scored:
        return None
    # Straight stripes are chosen by their global profile; only where no period explains much globally
    # (fine ribs whose phase drifts over the crop) by the locally registered one, which also fits a period
    # near the true one and so cannot tell them apart as well.
    if max(c[0] for c in scored) >= GLOBAL_EXPLAINED:
        top = max(c[0] for c in scored)
        r2, r2_local, _, f, lag = min((c for c in scored if c[0] >= top - MULTIPLE_TOLERANCE), key=lambda c: c[2])
    else:                                            # a multiple of the period has no energy to lock onto
        r2, r2_local, _, f, lag = max(scored, key=lambda c: (c[1], -c[2]))
        if r2_local < MIN_REGISTERED_EXPLAINED:
            return None
    if r2_local <= r2 + 0.05:                        # registering adds nothing: keep the straight profile
        f, r2 = _refine(grey, f)
        lag = None
    r2 = max(r2, r2_local)
    if r2 < min_explained:
        return None
    f = (f[0] * s, f[1] * s)                         # back to cycles per pixel of the full crop
    if f[1] < 0 or (f[1] == 0 and f[0] < 0):
        f = (-f[0], -f[1])
        lag = None if lag is None else -lag
    return Stripes((float(f[0]), float(f[1])), float(r2), float(coherence), lag)


def _snap(f, size: tuple[int, int]) -> tuple[tuple[float, float], float]:
    """f snapped to whole cycles across a (W, H) tile, and the relative change of the wave vector."""
    W, H = size
    k = (round(f[0] * W), round(f[1] * H))
    snapped = (k[0] / W, k[1] / H)
    if snapped == (0.0, 0.0):
        return snapped, float("inf")
    return snapped, math.hypot(snapped[0] - f[0], snapped[1] - f[1]) / math.hypot(*f)


def tile_size(stripes: Stripes, crop_shape, max_px: int = 1024) -> tuple[int, int]:
    """(W, H) near the crop's size (0.75-2x, within max_px) where snapping the wave vector to whole cycles
    changes it least; W and H are chosen apart (each component snaps on its own side), ties to the size
    nearest the crop's."""
    h, w = crop_shape[:2]

    def side(n: int, freq: float) -> int:
        sizes = np.arange(max(8, int(0.75 * n)), max(max(8, int(0.75 * n)) + 1, min(max_px, int(2 * n)) + 1))
        error = np.abs(np.round(freq * sizes) / sizes - freq)
        return int(sizes[np.argmin(error + 1e-9 * np.abs(sizes - n))])

    return side(w, stripes.frequency[0]), side(h, stripes.frequency[1])


def stripe_tile(image: np.ndarray, stripes: Stripes, size: Optional[tuple[int, int]] = None) -> tuple[np.ndarray, dict]:
    """The median 1-D profile of the crop rendered as a W x H tile that repeats exactly."""
    img = np.asarray(image, np.float32)
    if img.ndim == 2:
        img = img[:, :, None]
    h, w = img.shape[:2]
    f = stripes.frequency
    period = stripes.period_px
    bins = int(np.clip(round(period * 2), 16, 1024))          # two bins per pixel of the period
    lag = None if stripes.lag is None else _resize_lag(stripes.lag, (h, w))
    idx = np.minimum((registered_phase((h, w), f, lag) * bins).astype(np.int64), bins - 1).ravel()
    flat = img.reshape(-1, img.shape[2])
    order = np.argsort(idx, kind="stable")
    starts = np.searchsorted(idx[order], np.arange(bins + 1))
    profile = np.zeros((bins, img.shape[2]), np.float32)
    filled = np.zeros(bins, bool)
    for b in range(bins):
        seg = order[starts[b]:starts[b + 1]]
        if len(seg):
            profile[b] = np.median(flat[seg], axis=0)
            filled[b] = True
    if not filled.all():                                     # empty bins (tiny crops): periodic interpolation
        xs = np.nonzero(filled)[0]
        for c in range(profile.shape[1]):
            profile[:, c] = np.interp(np.arange(bins), xs, profile[xs, c], period=bins)
    W, H = size or tile_size(stripes, (h, w))
    snapped, change = _snap(f, (W, H))
    # The tile's origin sits where the profile is flattest: a single tile (a preview, a swatch) then does not
    # start on a stripe's edge. The tile is exactly periodic, so where it starts changes nothing tiled.
    edge = np.abs(np.roll(profile, -1, axis=0) - np.roll(profile, 1, axis=0)).sum(axis=1)
    edge = np.convolve(np.concatenate([edge[-2:], edge, edge[:2]]), np.ones(5) / 5, mode="valid")
    quiet = (int(np.argmin(edge)) + 0.5) / bins
    origin = 0.5 * snapped[0] + 0.5 * snapped[1]
    phase = ((_phase((H, W), snapped) + quiet - origin) % 1.0) * bins - 0.5
    i0 = np.floor(phase).astype(np.int64)
    t = (phase - i0).astype(np.float32)[:, :, None]
    tile = (1 - t) * profile[i0 % bins] + t * profile[(i0 + 1) % bins]
    tile = tile[:, :, 0] if np.asarray(image).ndim == 2 else tile
    info = {"period_px": float(period), "angle_deg": float(stripes.angle_deg), "explained": float(stripes.explained),
            "registered": stripes.lag is not None,
            "tile_px": [int(W), int(H)], "snap_change": float(change)}
    return np.clip(tile, 0.0, 1.0).astype(np.float32), info
