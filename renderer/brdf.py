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


def D_Charlie(sheenRoughness, NoH):
    alpha = np.maximum(np.asarray(sheenRoughness, np.float64) ** 2, 1e-3)
    inv = 1.0 / alpha
    sin2h = np.maximum(1.0 - np.asarray(NoH, np.float64) ** 2, 0.0078125)
    return (2.0 + inv) * sin2h ** (inv * 0.5) / (2.0 * np.pi)


def V_Neubelt(NoV, NoL):
    return 1.0 / (4.0 * np.maximum(NoL + NoV - NoL * NoV, 1e-4))


def BRDF_specularSheen(sheenRoughness, NoL, NoV, NoH):
    return D_Charlie(sheenRoughness, NoH) * V_Neubelt(NoV, NoL)


def sheen_directional_albedo(NoV, sheenRoughness, samples: int = 32) -> np.ndarray:
    """E(NoV): the share of light the sheen lobe reflects for a view at NoV (arrays broadcast together), by
    midpoint quadrature over the hemisphere (samples in cos(theta), 2 x samples in phi over the half the lobe
    is symmetric in), capped at 1. KHR_materials_sheen scales the layers below by 1 - max(sheenColor) * E so
    that sheen adds no energy; Charlie with Neubelt visibility exceeds 1 at grazing views, where the cap
    keeps that scale at >= 0."""
    NoV = np.maximum(np.asarray(NoV, np.float64), 1e-4)[..., None, None]
    rough = np.asarray(sheenRoughness, np.float64)[..., None, None]
    mu = ((np.arange(samples) + 0.5) / samples)[:, None]               # cos(theta_l), uniform in solid angle
    phi = ((np.arange(2 * samples) + 0.5) / (2 * samples) * np.pi)[None, :]
    s = np.sqrt(1.0 - mu * mu)
    # h = normalize(l + v) with v = (sin_v, 0, NoV) and l = (s cos phi, s sin phi, mu): only h.z is needed.
    sin_v = np.sqrt(1.0 - NoV * NoV)
    hx, hy, hz = s * np.cos(phi) + sin_v, s * np.sin(phi), mu + NoV
    NoH = hz / np.sqrt(hx * hx + hy * hy + hz * hz)
    f = BRDF_specularSheen(rough, mu, NoV, NoH) * mu
    return np.minimum(f.mean(axis=(-2, -1)) * 2.0 * np.pi, 1.0)    # d(omega) = d(mu) d(phi) over 2 pi


def sheen_albedo_lut(size: int = 32, samples: int = 32) -> np.ndarray:
    """(size, size) float32 of sheen_directional_albedo: row = sheen roughness, column = NoV, at texel
    centres (the layout of the split-sum LUT)."""
    centres = (np.arange(size) + 0.5) / size
    return sheen_directional_albedo(centres[None, :], centres[:, None], samples).astype(np.float32)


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
