"""Numpy mirror of shaders/lib/brdf.glsl and the split-sum integral, under the same names, so tests can check
the shader's numbers against an independent evaluation (and the furnace test knows the energy it expects)."""

from __future__ import annotations

import numpy as np


def F_Schlick(f0, f90, VoH):
    return f0 + (f90 - f0) * np.clip(1.0 - VoH, 0.0, 1.0) ** 5


def D_GGX(NoH, alphaRoughness):
    a2 = alphaRoughness * alphaRoughness
    f = NoH * NoH * (a2 - 1.0) + 1.0
    return a2 / (np.pi * f * f)


def V_SmithGGXCorrelated(NoL, NoV, alphaRoughness):
    a2 = alphaRoughness * alphaRoughness
    ggxV = NoL * np.sqrt(NoV * NoV * (1.0 - a2) + a2)
    ggxL = NoV * np.sqrt(NoL * NoL * (1.0 - a2) + a2)
    ggx = ggxV + ggxL
    return np.where(ggx > 0, 0.5 / np.maximum(ggx, 1e-12), 0.0)


def Fd_Lambert(diffuseColor):
    return np.asarray(diffuseColor) / np.pi


def hammersley2d(n: int) -> np.ndarray:
    i = np.arange(n, dtype=np.uint32)
    bits = i.copy()
    bits = (bits << 16) | (bits >> 16)
    bits = ((bits & 0x55555555) << 1) | ((bits & 0xAAAAAAAA) >> 1)
    bits = ((bits & 0x33333333) << 2) | ((bits & 0xCCCCCCCC) >> 2)
    bits = ((bits & 0x0F0F0F0F) << 4) | ((bits & 0xF0F0F0F0) >> 4)
    bits = ((bits & 0x00FF00FF) << 8) | ((bits & 0xFF00FF00) >> 8)
    return np.stack([i / n, bits.astype(np.float64) * 2.3283064365386963e-10], axis=1)


def integrate_dfg(NoV: float, perceptualRoughness: float, samples: int = 1024) -> tuple[float, float]:
    """Split-sum scale and bias (A, B) of the GGX lobe, as shaders/brdf_lut.glsl computes them."""
    NoV = max(NoV, 1e-4)
    alpha = max(perceptualRoughness ** 2, 1e-3)
    v = np.array([np.sqrt(1 - NoV * NoV), 0.0, NoV])
    xi = hammersley2d(samples)
    a2 = alpha * alpha
    phi = 2 * np.pi * xi[:, 0]
    cos_t = np.sqrt(np.clip((1 - xi[:, 1]) / (1 + (a2 - 1) * xi[:, 1]), 0, 1))
    sin_t = np.sqrt(np.clip(1 - cos_t ** 2, 0, 1))
    h = np.stack([sin_t * np.cos(phi), sin_t * np.sin(phi), cos_t], axis=1)
    VoH_raw = h @ v
    l = 2 * VoH_raw[:, None] * h - v
    l /= np.linalg.norm(l, axis=1, keepdims=True)
    NoL = np.clip(l[:, 2], 0, 1)
    NoH = np.clip(h[:, 2], 0, 1)
    VoH = np.clip(VoH_raw, 0, 1)
    ok = NoL > 0
    G_Vis = V_SmithGGXCorrelated(NoL, NoV, alpha) * 4 * VoH * NoL / np.maximum(NoH, 1e-6)
    Fc = (1 - VoH) ** 5
    A = np.sum(np.where(ok, (1 - Fc) * G_Vis, 0)) / samples
    B = np.sum(np.where(ok, Fc * G_Vis, 0)) / samples
    return float(A), float(B)
