"""A woven check seen as its warp and its weft: I(x, y) ~ A(x) + B(y).

At a photo's resolution a woven plaid or gingham shows, at each pixel, about the mean of a warp colour that
varies across the crop and a weft colour that varies along it. Folds shift each row of the warp stripes
sideways and each column of the weft stripes up or down, which bends the check's lines. `woven_check`
registers those shifts (each row's x-shift against the warp profile A, each column's y-shift against the weft
profile B, in a few rounds) and rebuilds the crop as the straight A(x) + B(y), with the crop's finest grain
(the weave, above a GRAIN_SIGMA_PX Gaussian) laid back over it. `share` says how much of the crop's fine
structure the two profiles explain: high for a woven check, low for a print, a pile or a knit, which are not
the sum of a row and a column profile.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

MIN_SHARE = 0.3          # a crop whose fine structure the two profiles explain this well is a woven check
MAX_SHIFT_PX = 6         # how far a fold moves a row (column) of stripes, per round
SHIFT_SMOOTH_PX = 8.0    # shifts are smoothed over this many rows (columns): folds are wide
FINE_SIGMA_PX = 6.0      # the fine structure the share is measured on: the crop above this Gaussian
GRAIN_SIGMA_PX = 2.0     # the grain laid back over the rebuild: the residual above this Gaussian
ROUNDS = 3


@dataclass
class WovenCheck:
    image: np.ndarray        # HxWxC, the crop rebuilt straight (same range as the crop)
    share: float             # of the crop's fine structure that A(x) + B(y) explains, in [0, 1]
    max_shift_px: float      # the largest shift of a row or a column that was undone


def _row_shifts(rows: np.ndarray, profile: np.ndarray) -> np.ndarray:
    """Per row of rows (HxW, grey), the x-shift within MAX_SHIFT_PX that best aligns it with profile (W),
    smoothed over SHIFT_SMOOTH_PX rows."""
    h, w = rows.shape
    m = MAX_SHIFT_PX
    if w <= 2 * m + 4:
        return np.zeros(h, np.float32)
    band = cv2.GaussianBlur(rows, (1, 0), sigmaX=0.01, sigmaY=3.0)
    inner = band[:, m:w - m] - band[:, m:w - m].mean(axis=1, keepdims=True)
    p = profile - profile.mean()
    shifts = np.arange(-m, m + 1)
    scores = np.stack([(inner * np.roll(p, int(s))[m:w - m]).sum(axis=1) for s in shifts], axis=1)
    best = shifts[scores.argmax(axis=1)].astype(np.float32)
    return cv2.GaussianBlur(best[:, None], (1, 0), sigmaX=0.01, sigmaY=SHIFT_SMOOTH_PX)[:, 0]


def _moved(image: np.ndarray, dx: np.ndarray, dy: np.ndarray) -> np.ndarray:
    h, w = image.shape[:2]
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    return cv2.remap(image, xs + dx, ys + dy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT101)


def woven_check(image: np.ndarray) -> WovenCheck:
    """The crop (HxWxC float) rebuilt as its registered warp and weft profiles (see the module docstring)."""
    img = np.asarray(image, np.float32)
    if img.ndim == 2:
        img = img[:, :, None]
    h, w = img.shape[:2]
    sx = np.zeros((h, 1), np.float32)                # each row's x-shift
    ty = np.zeros((1, w), np.float32)                # each column's y-shift
    zero_x, zero_y = np.zeros((h, w), np.float32), np.zeros((h, w), np.float32)
    for _ in range(ROUNDS):
        rows_straight = _moved(img, sx + zero_x, zero_y)
        cols_straight = _moved(img, zero_x, ty + zero_y)
        weft = cols_straight.mean(axis=1)                                        # H x C
        warp = (rows_straight - weft[:, None]).mean(axis=0)                      # W x C
        sx = sx + _row_shifts((rows_straight - weft[:, None]).mean(axis=2), warp.mean(axis=1))[:, None]
        cols_straight = _moved(img, zero_x, ty + zero_y)
        across = np.ascontiguousarray((cols_straight - warp[None]).mean(axis=2).T)
        ty = ty + _row_shifts(across, weft.mean(axis=1))[None, :]
    rows_straight = _moved(img, sx + zero_x, zero_y)
    cols_straight = _moved(img, zero_x, ty + zero_y)
    weft = cols_straight.mean(axis=1)
    warp = (rows_straight - weft[:, None]).mean(axis=0)
    rebuilt = warp[None, :, :] + weft[:, None, :]
    straight = _moved(img, sx + zero_x, ty + zero_y)
    residual = straight - rebuilt

    def fine(a):
        return a - cv2.GaussianBlur(a, (0, 0), FINE_SIGMA_PX).reshape(a.shape)

    share = 1.0 - float((fine(residual) ** 2).mean()) / max(float((fine(straight) ** 2).mean()), 1e-12)
    grain = residual - cv2.GaussianBlur(residual, (0, 0), GRAIN_SIGMA_PX).reshape(residual.shape)
    out = np.clip(rebuilt + grain, 0.0, 1.0).astype(np.float32)
    if np.ndim(image) == 2:
        out = out[:, :, 0]
    return WovenCheck(out, float(np.clip(share, 0.0, 1.0)), float(max(np.abs(sx).max(), np.abs(ty).max())))
