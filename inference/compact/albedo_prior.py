"""The analytic albedo (inference.pbr_analytic) in torch, batched, so the compact PBR estimator can learn a
correction on top of it rather than on the raw texture: the analytic estimate already divides out part of the
relief shading and keeps the mean colour, and scores a lower albedo MSE than the flat texture itself.

Same steps and constants as `pbr_analytic.estimate_pbr` (tests/test_compact_models.py checks the two agree):
log-luminance, a periodic difference-of-Gaussians band-pass by FFT, a fifth of it divided out of the linear
colour, each channel rescaled to the texture's mean linear colour.
"""

from __future__ import annotations

import math

import torch

from ..pbr_analytic import ALBEDO_RELIEF, LUMA, relief_sigmas


def srgb_to_linear(c: torch.Tensor) -> torch.Tensor:
    return torch.where(c <= 0.04045, c / 12.92, ((c.clamp_min(0.0) + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(c: torch.Tensor) -> torch.Tensor:
    c = c.clamp(0.0, 1.0)
    return torch.where(c <= 0.0031308, c * 12.92, 1.055 * c.clamp_min(1e-12) ** (1 / 2.4) - 0.055)


def _gaussian_transfer(h: int, w: int, sigma: float, device) -> torch.Tensor:
    fy = torch.fft.fftfreq(h, device=device)[:, None]
    fx = torch.fft.rfftfreq(w, device=device)[None, :]
    return torch.exp(-2.0 * math.pi ** 2 * sigma ** 2 * (fx * fx + fy * fy))


def analytic_albedo(texture: torch.Tensor) -> torch.Tensor:
    """(B, 3, H, W) sRGB in [0, 1] → the analytic albedo, (B, 3, H, W) sRGB in [0, 1]; always in float32."""
    with torch.autocast(texture.device.type, enabled=False):
        return _analytic_albedo(texture.float().clamp(0.0, 1.0))


def _analytic_albedo(img: torch.Tensor) -> torch.Tensor:
    h, w = img.shape[-2:]
    lin = srgb_to_linear(img)
    luma = torch.from_numpy(LUMA).to(img.device).view(1, 3, 1, 1)
    log_y = torch.log((lin * luma).sum(dim=1) + 1e-3)                                   # (B, H, W)
    fine, coarse = relief_sigmas(h, w)
    band_pass = _gaussian_transfer(h, w, fine, img.device) - _gaussian_transfer(h, w, coarse, img.device)
    band = torch.fft.irfft2(torch.fft.rfft2(log_y) * band_pass, s=(h, w))
    albedo_lin = lin * torch.exp(-ALBEDO_RELIEF * band)[:, None]
    gain = lin.mean(dim=(2, 3), keepdim=True) / albedo_lin.mean(dim=(2, 3), keepdim=True).clamp_min(1e-8)
    return linear_to_srgb(albedo_lin * gain)
