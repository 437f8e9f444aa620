"""The periodic component of the crop (Moisan's periodic-plus-smooth decomposition, as in
inference.tileability, here batched in torch): the base the texture normaliser's residual is added to.

The crop itself does not tile (wrap-seam ratio 6.1 on the test split's first 128 pairs); its periodic
component does (0.67),
keeps every detail and loses only the smooth part that carries the border discontinuity, which with one
tile per crop is mostly the large-scale shading. On the test split it already scores a better MS-SSIM and
FLIP than the analytic backend (`fabricdiffusion eval --backends periodic,analytic`), so a network that learns a correction on top of it starts from there
rather than from noise. The decomposition is linear and leaves constants alone, so it commutes with the
[-1, 1] encoding and with the space-to-depth shuffle applied after it.
"""

from __future__ import annotations

import math

import torch


def periodic_component(images: torch.Tensor) -> torch.Tensor:
    """(B, C, H, W) → the periodic component, same shape; float32 whatever comes in."""
    with torch.autocast(images.device.type, enabled=False):
        a = images.float()
        h, w = a.shape[-2:]
        v = torch.zeros_like(a)
        v[..., 0, :] += a[..., -1, :] - a[..., 0, :]
        v[..., -1, :] += a[..., 0, :] - a[..., -1, :]
        v[..., :, 0] += a[..., :, -1] - a[..., :, 0]
        v[..., :, -1] += a[..., :, 0] - a[..., :, -1]
        q = torch.arange(h, device=a.device, dtype=torch.float32)[:, None]
        r = torch.arange(w // 2 + 1, device=a.device, dtype=torch.float32)[None, :]
        denominator = 2 * torch.cos(2 * math.pi * q / h) + 2 * torch.cos(2 * math.pi * r / w) - 4
        denominator[0, 0] = 1.0
        s_hat = torch.fft.rfft2(v) / denominator
        s_hat[..., 0, 0] = 0.0
        return a - torch.fft.irfft2(s_hat, s=(h, w))
