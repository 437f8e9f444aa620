"""Ambient occlusion from a tileable height map, for texture sets (Unreal's ORM red channel, Unity's occlusion
and HDRP mask maps, Blender's AO).

A cavity estimate, as texture tools derive AO from height: at a few scales, how far a point lies below the
Gaussian-weighted mean height around it, in units of the map's own relief (its standard deviation), averaged
over the scales and mapped to a darkening of at most MAX_DARKENING. Every blur is periodic (FFT), so the map
tiles exactly when the height does; a flat height gives AO = 1 everywhere.
"""

from __future__ import annotations

import numpy as np

SIGMAS_FRACTION = (0.005, 0.015, 0.04)     # blur sigmas as fractions of the shorter side (fine weave to folds)
MAX_DARKENING = 0.5                        # the deepest cavity keeps half the ambient light
DEPTH_FOR_FULL = 2.0                       # cavity depth (in height std) that reaches MAX_DARKENING


def _periodic_blur(a: np.ndarray, sigma: float) -> np.ndarray:
    h, w = a.shape
    fy = np.fft.fftfreq(h)[:, None]
    fx = np.fft.rfftfreq(w)[None, :]
    transfer = np.exp(-2.0 * np.pi ** 2 * sigma ** 2 * (fx * fx + fy * fy))
    return np.fft.irfft2(np.fft.rfft2(a) * transfer, s=(h, w))


def occlusion_from_height(height: np.ndarray) -> np.ndarray:
    """AO in [1 - MAX_DARKENING, 1] (HxW float32, 1 = open) from a height map (HxW, any units, up = high)."""
    hgt = np.asarray(height, np.float64)
    if hgt.ndim == 3:
        hgt = hgt[..., 0]
    spread = float(hgt.std())
    if hgt.size == 0 or spread < 1e-6:
        return np.ones(hgt.shape, np.float32)
    side = min(hgt.shape)
    depth = np.zeros_like(hgt)
    for fraction in SIGMAS_FRACTION:
        sigma = max(0.75, fraction * side)
        depth += np.maximum(_periodic_blur(hgt, sigma) - hgt, 0.0)
    depth /= len(SIGMAS_FRACTION) * spread
    return (1.0 - MAX_DARKENING * np.clip(depth / DEPTH_FOR_FULL, 0.0, 1.0)).astype(np.float32)
