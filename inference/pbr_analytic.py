"""PBR maps from a flat tileable texture, analytically: albedo, height, normal, roughness, metallic.

Every filter is periodic (FFT Gaussians, np.roll differences), so each map tiles exactly when the texture does:
no reflect or zero padding anywhere. The whole estimate is a handful of FFTs of the luminance, well under
0.5 s at 1024 x 1024 on two cores (see tests/test_pbr_analytic.py for the measured numbers).

- height: band-pass (difference of Gaussians) of the log-luminance: fine bright/dark structure is read as
  relief (threads catch light, gaps between them are dark); the pixel noise and the large-scale colour
  variation are left out, and so is the lightness that comes with a dye's colour (dye_luminance: a print's
  stripes or spots are not ridges). Scaled by the whole band's robust range (1st-99th percentile), so a
  print whose lightness is all dye keeps little relief.
- normal: from the height with wrap-around central differences, OpenGL convention (+x right, +y = +V = up in
  the image, so toward row 0; encoded n * 0.5 + 0.5). The slope scale grows with the texture's size so the same
  fabric gives the same normals at 256 or 1024 px; normal_strength multiplies it.
- albedo: the texture, mildly: a fifth of the band-passed log-luminance (the shading of the relief, which the
  normal map now renders) is divided out, then each channel is rescaled to the texture's mean linear colour.
- roughness: a fabric prior (0.75, the paper's measured mean is 0.708) plus roughness_offset, modulated by
  +-0.1 with the local contrast of the log-luminance (coarse, contrasty weave -> rougher), clipped to [0.05, 1].
- metallic: constant.
"""

from __future__ import annotations

import numpy as np
import scipy.fft as sfft

from common.image_io import linear_to_srgb, srgb_to_linear

from .extraction import PBRMaps

LUMA = np.array([0.2126, 0.7152, 0.0722], np.float32)      # Rec. 709 luminance weights (linear RGB)
ROUGHNESS_PRIOR = 0.75
ALBEDO_RELIEF = 0.2         # fraction of the relief shading divided out of the albedo


def relief_sigmas(h: int, w: int) -> tuple[float, float]:
    """The band-pass that reads relief from log-luminance: Gaussian sigmas in pixels (fine, coarse)."""
    return 0.6, max(2.0, 0.04 * min(h, w))


def _gaussian_transfer(h: int, w: int, sigma: float) -> np.ndarray:
    fy = sfft.fftfreq(h).astype(np.float32)[:, None]
    fx = sfft.rfftfreq(w).astype(np.float32)[None, :]
    return np.exp(np.float32(-2.0 * np.pi ** 2 * sigma ** 2) * (fx * fx + fy * fy)).astype(np.float32)


def _robust_range(a: np.ndarray) -> tuple[float, float, float]:
    step = max(1, int(np.sqrt(a.size / 65536)))       # percentiles of a strided subsample are plenty
    lo, mid, hi = np.percentile(a[::step, ::step], [1.0, 50.0, 99.0])
    return float(lo), float(mid), float(hi)


def height_from_luminance(log_y_spectrum: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Band-passed log-luminance (unnormalised), from its rfft2 spectrum."""
    h, w = shape
    sigma_fine, sigma_coarse = relief_sigmas(h, w)
    band = _gaussian_transfer(h, w, sigma_fine) - _gaussian_transfer(h, w, sigma_coarse)
    return sfft.irfft2(log_y_spectrum * band, s=(h, w), workers=2).astype(np.float32)


def normals_from_height(height: np.ndarray, slope_scale: float) -> np.ndarray:
    """Encoded OpenGL normal map (HxWx3 in [0, 1]) from a height map, wrap-around central differences.
    slope_scale: height units per pixel to tangent-space slope."""
    dx = 0.5 * (np.roll(height, -1, axis=1) - np.roll(height, 1, axis=1)) * np.float32(slope_scale)
    d_row = 0.5 * (np.roll(height, -1, axis=0) - np.roll(height, 1, axis=0)) * np.float32(slope_scale)
    # z-up surface h(x, v) with v pointing up the image (toward row 0): n ~ (-dh/dx, -dh/dv, 1), dh/dv = -dh/drow.
    n = np.stack([-dx, d_row, np.ones_like(dx)], axis=-1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    return (n * 0.5 + 0.5).astype(np.float32)


def slope_scale_for(shape: tuple[int, int], normal_strength: float = 1.0) -> float:
    """Height units per pixel to tangent-space slope, for a texture of this size (a fabric keeps its normals
    at 256 or 1024 px)."""
    return 3.0 * float(normal_strength) * min(shape[:2]) / 256.0


def height_from_normals(normal: np.ndarray, slope_scale: float) -> np.ndarray:
    """The height whose normals_from_height is nearest `normal` (HxWx3 encoded) in least squares, on the torus:
    the slopes integrated in Fourier space against the same wrap-around central differences (Frankot-Chellappa).
    Zero mean; the mean and the frequencies those differences do not see (Nyquist) are zero."""
    n = np.asarray(normal, np.float64)[:, :, :3] * 2.0 - 1.0
    z = np.maximum(n[:, :, 2], 0.05)
    dx, d_row = -n[:, :, 0] / z / slope_scale, n[:, :, 1] / z / slope_scale
    h, w = dx.shape
    kx = 1j * np.sin(2 * np.pi * np.fft.rfftfreq(w))[None, :]
    ky = 1j * np.sin(2 * np.pi * np.fft.fftfreq(h))[:, None]
    denominator = np.abs(kx) ** 2 + np.abs(ky) ** 2
    numerator = np.conj(kx) * np.fft.rfft2(dx) + np.conj(ky) * np.fft.rfft2(d_row)
    spectrum = np.where(denominator > 1e-9, numerator / np.maximum(denominator, 1e-9), 0.0)
    return np.fft.irfft2(spectrum, s=(h, w)).astype(np.float32)


DYE_FEATURES = 2            # polynomial degree in the log-chromaticities (dye_luminance)
# The spread (RMS over the texture) of the log-chromaticities below which colour changes are a tint of one
# yarn, not dyes (dye_luminance removes nothing), and above which they are dyes (it removes the whole fit).
DYE_CHROMA = (0.03, 0.10)


def dye_luminance(lin: np.ndarray, log_y: np.ndarray) -> np.ndarray | None:
    """The part of the log-luminance that the pixel's chromaticity predicts: a dye's, not a relief's (None:
    none, the texture being one yarn's colour). Shading scales all three channels alike, so the log-chromaticities (log R/G, log B/G) do not see it; a
    print's or a yarn-dyed check's colours do change them, and each colour comes with its own lightness. The
    least-squares fit of log_y on a quadratic in the two log-chromaticities is that lightness; what it leaves
    is relief (and the shading of an achromatic pattern, which no colour cue tells from relief). A texture
    whose chromaticities hardly vary (one yarn's tint, DYE_CHROMA) keeps all of it: there, colour and
    lightness change together in the grooves of the relief itself."""
    eps = np.float32(1e-3)
    log_rgb = np.log(lin + eps)
    c1 = (log_rgb[..., 0] - log_rgb[..., 1]).ravel()
    c2 = (log_rgb[..., 2] - log_rgb[..., 1]).ravel()
    c1, c2 = c1 - c1.mean(), c2 - c2.mean()
    spread = float(np.sqrt(np.mean(c1 * c1) + np.mean(c2 * c2)))
    share = float(np.clip((spread - DYE_CHROMA[0]) / (DYE_CHROMA[1] - DYE_CHROMA[0]), 0.0, 1.0))
    if share == 0.0:
        return None

    def terms(a, b):
        return [np.ones_like(a), a, b] + ([a * a, b * b, a * b] if DYE_FEATURES >= 2 else [])

    step = max(1, c1.size // 65536)                    # a strided subsample fits as well
    x = np.stack(terms(c1[::step], c2[::step]), axis=1).astype(np.float64)
    coef, *_ = np.linalg.lstsq(x, log_y.ravel()[::step].astype(np.float64), rcond=None)
    fit = sum(np.float32(share * k) * t for k, t in zip(coef, terms(c1, c2)))
    return fit.reshape(log_y.shape).astype(np.float32)


def _as_rgb(texture_srgb: np.ndarray) -> np.ndarray:
    img = np.clip(np.nan_to_num(np.asarray(texture_srgb, np.float32)), 0.0, 1.0)
    if img.ndim == 2:
        img = np.repeat(img[:, :, None], 3, axis=2)
    return img[:, :, :3]


def estimate_pbr(texture_srgb: np.ndarray, normal_strength: float = 1.0, roughness_offset: float = 0.0,
                 metallic: float = 0.0, relief_srgb: np.ndarray | None = None) -> PBRMaps:
    """PBR maps at the texture's size from an sRGB HxWx3 float texture in [0, 1] (see the module docstring).
    relief_srgb: the same texture at other levels to read the relief (height, normal, roughness contrast)
    from, where the texture's highlights were compressed (inference.flat_light.to_photo_light)."""
    img = _as_rgb(texture_srgb)
    h, w = img.shape[:2]
    if h < 2 or w < 2:
        raise ValueError(f"texture too small for PBR maps: {h}x{w}")
    relief = img if relief_srgb is None else _as_rgb(relief_srgb)
    if relief.shape != img.shape:
        raise ValueError(f"the relief texture is {relief.shape[1]}x{relief.shape[0]}, the texture {w}x{h}")
    lin = srgb_to_linear(img)
    relief_lin = lin if relief_srgb is None else srgb_to_linear(relief)
    log_y = np.log(relief_lin @ LUMA + np.float32(1e-3)).astype(np.float32)
    spec = sfft.rfft2(log_y, workers=2)

    # Height and normals, from the log-luminance the chromaticity does not predict (dye_luminance).
    # Scaled by the whole log-luminance's band: a print whose lightness is all dye keeps little relief.
    band = height_from_luminance(spec, (h, w))
    dye = dye_luminance(relief_lin, log_y)
    relief_band = band if dye is None else \
        band - height_from_luminance(sfft.rfft2(dye, workers=2), (h, w))      # the band-pass is linear
    lo, mid, hi = _robust_range(band)
    span = max(hi - lo, 1e-6)
    mid_relief = _robust_range(relief_band)[1]
    height = np.clip((relief_band - mid_relief + (mid - lo)) / span, 0.0, 1.0).astype(np.float32)
    slope_scale = slope_scale_for((h, w), normal_strength)
    normal = normals_from_height((relief_band - mid_relief) / span, slope_scale)

    # Albedo: a little of the band-passed log-luminance out (the relief's shading, and some of a print's
    # contrast: the compact estimator's shipped weights learnt on this base), mean linear colour kept.
    albedo_lin = lin * np.exp(np.float32(-ALBEDO_RELIEF) * band)[:, :, None]
    gain = lin.reshape(-1, 3).mean(axis=0) / np.maximum(albedo_lin.reshape(-1, 3).mean(axis=0), 1e-8)
    albedo = linear_to_srgb(np.clip(albedo_lin * gain.astype(np.float32), 0.0, 1.0))

    # Roughness: local contrast (std of log-luminance in a Gaussian window) around the fabric prior.
    sigma_local = max(2.0, 0.03 * min(h, w))
    g = _gaussian_transfer(h, w, sigma_local)
    mean_local = sfft.irfft2(spec * g, s=(h, w), workers=2)
    sq_local = sfft.irfft2(sfft.rfft2(log_y * log_y, workers=2) * g, s=(h, w), workers=2)
    contrast = np.sqrt(np.maximum(sq_local - mean_local * mean_local, 0.0)).astype(np.float32)
    c_std = float(contrast.std())
    base = ROUGHNESS_PRIOR + float(roughness_offset)
    if c_std > 1e-6:
        z = (contrast - float(contrast.mean())) / c_std
        roughness = base + 0.1 * np.tanh(z)
    else:
        roughness = np.full((h, w), base, np.float32)
    roughness = np.clip(roughness, 0.05, 1.0).astype(np.float32)

    metal = np.full((h, w), float(np.clip(metallic, 0.0, 1.0)), np.float32)
    return PBRMaps(albedo=albedo.astype(np.float32), normal=normal, roughness=roughness, metallic=metal,
                   height=height)
