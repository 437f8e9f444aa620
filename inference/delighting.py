"""Remove the low-frequency shading of a fabric crop (wrinkles, fall-off, a light gradient) in linear space.

Model: linear colour = albedo * shading, with the shading a slowly varying grey field. We estimate
log(shading) from log-luminance as (a least-squares plane) + (a very wide Gaussian blur of what is left), divide
it out, and rescale each channel so the mean linear colour of the result equals the input's (a white fabric
stays white, a red one stays the same red).

Why log space: a pattern's log-luminance averages to a constant over whole periods, so a blur wider than the
pattern period sees the shading and not the pattern, whatever its contrast. Why the plane first: a Gaussian blur
with mirrored borders flattens a gradient near the borders; fitting the plane globally removes a light gradient
exactly and leaves the blur only the curved part. On an already flat input both estimates are nearly constant,
so the division changes almost nothing (no invented shading).

The blur runs on a small copy of the luminance (the shading is smooth by construction), so the cost hardly grows
with the crop's size. Borders are mirrored: a crop is not periodic, and the shading is not either.
"""

from __future__ import annotations

from typing import Optional

import cv2
import numpy as np

from common.image_io import linear_to_srgb, srgb_to_linear

_LUMA = np.array([0.2126, 0.7152, 0.0722], np.float32)
LUMA_EPS = 1e-3        # linear floor before the log: black threads must not dominate the estimate
_WORK_PX = 128         # the shading is estimated on a copy whose longer side is at most this


def luminance(linear_rgb: np.ndarray) -> np.ndarray:
    """Rec. 709 luminance of linear RGB (HxWx3) -> HxW float32."""
    return np.asarray(linear_rgb, np.float32)[..., :3] @ _LUMA


def estimate_log_shading(image_srgb: np.ndarray, sigma: Optional[float] = None,
                         plane: bool = True, linear: Optional[np.ndarray] = None) -> np.ndarray:
    """log(shading) at the image's size (HxW float32, mean 0 over the image).

    sigma: Gaussian sigma in pixels of the input; default 0.15 * min(H, W). A pattern period up to a quarter of
    the crop leaks under 0.1 % of its fundamental into the estimate (Gaussian gain exp(-2 pi^2 sigma^2 / P^2));
    at half the crop, the longest period the lattice finder accepts, 17 %.
    linear: the image already decoded to linear RGB, if the caller has it.
    """
    img = np.asarray(image_srgb, np.float32)
    h, w = img.shape[:2]
    lin = srgb_to_linear(img[..., :3]) if linear is None else linear
    log_l = np.log(luminance(lin) + LUMA_EPS)
    if sigma is None:
        sigma = 0.15 * min(h, w)
    scale = min(1.0, _WORK_PX / max(h, w))
    small_w, small_h = max(2, int(round(w * scale))), max(2, int(round(h * scale)))
    # INTER_AREA averages whole pixel blocks: a fine pattern cannot alias into the small copy.
    small = cv2.resize(log_l, (small_w, small_h), interpolation=cv2.INTER_AREA).astype(np.float64)
    sy, sx = h / small_h, w / small_w
    yy, xx = np.mgrid[0:small_h, 0:small_w]
    yy = (yy + 0.5) * sy - 0.5 * h
    xx = (xx + 0.5) * sx - 0.5 * w
    if plane:
        design = np.stack([xx.ravel(), yy.ravel(), np.ones(xx.size)], axis=1)
        coef, *_ = np.linalg.lstsq(design, small.ravel(), rcond=None)
        plane_small = (design @ coef).reshape(small.shape)
    else:
        coef = np.array([0.0, 0.0, small.mean()])
        plane_small = np.full_like(small, small.mean())
    residual = small - plane_small
    sigma_small = max(0.5, sigma * scale)
    curved = cv2.GaussianBlur(residual, (0, 0), sigma_small, borderType=cv2.BORDER_REFLECT101)
    curved = cv2.resize(curved.astype(np.float32), (w, h), interpolation=cv2.INTER_LINEAR)
    # The plane is evaluated exactly at full resolution (no interpolation error at the borders).
    y_full = (np.arange(h, dtype=np.float32) + 0.5 - 0.5 * h)[:, None]
    x_full = (np.arange(w, dtype=np.float32) + 0.5 - 0.5 * w)[None, :]
    log_s = curved + np.float32(coef[0]) * x_full + np.float32(coef[1]) * y_full
    return (log_s - log_s.mean()).astype(np.float32)


def delight(image_srgb: np.ndarray, sigma: Optional[float] = None, strength: float = 1.0,
            plane: bool = True) -> np.ndarray:
    """Divide out the low-frequency shading of an sRGB crop; returns sRGB float32 HxWx3 in [0, 1].

    strength in [0, 1] scales the removed log-shading (1: all of it). The mean linear colour of the result equals
    the input's, channel by channel (up to the clipping at 1 of a few pixels, which is then compensated once).
    """
    img = np.asarray(image_srgb, np.float32)[..., :3]
    if img.shape[0] < 4 or img.shape[1] < 4:
        return img.copy()
    lin = srgb_to_linear(img)
    log_s = estimate_log_shading(img, sigma=sigma, plane=plane, linear=lin) * np.float32(strength)
    return divide_shading(img, log_s, linear=lin)


def divide_shading(image_srgb: np.ndarray, log_shading: np.ndarray, linear: Optional[np.ndarray] = None) -> np.ndarray:
    """An sRGB crop with a log-shading field (HxW, any estimator's) divided out, keeping its mean linear
    colour channel by channel; sRGB float32 HxWx3 in [0, 1]."""
    img = np.asarray(image_srgb, np.float32)[..., :3]
    lin = srgb_to_linear(img) if linear is None else linear
    out = lin * np.exp(-np.asarray(log_shading, np.float32))[..., None]
    target = lin.reshape(-1, 3).mean(axis=0)
    for _ in range(2):  # the second pass compensates what clipping at 1 took away
        current = out.reshape(-1, 3).mean(axis=0)
        gain = np.where(current > 1e-8, target / np.maximum(current, 1e-8), 1.0).astype(np.float32)
        out = np.clip(out * gain, 0.0, 1.0)
    return linear_to_srgb(out)
