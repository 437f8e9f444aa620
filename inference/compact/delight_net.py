"""The compact delighting network: a fabric crop → its log-shading, pixel-aligned, in the crop's own frame.

The synthetic pairs carry the renderer's albedo pass (PairConfig.crop_passes): for every crop pixel the base
colour the shader sampled. Their log-luminance difference is the shading (folds, fall-off, relief, sheen) up to
one exposure constant per crop, so delighting becomes a supervised problem with no alignment in the loss. The
network predicts that field with its mean removed (the exposure is not knowable from a crop), and the caller
divides it out keeping the crop's mean colour, as inference.delighting does with its analytic estimate.

A small UNet on a 4x pixel-unshuffled grid (the shading is smooth next to the weave); reflect padding, because a crop is not periodic. Fully
convolutional: any size that is a multiple of `multiple` runs (learned_delighting pads to it).
"""

from __future__ import annotations

import math

import torch
import torch.nn as nn
import torch.nn.functional as F

from . import res_block
from .albedo_prior import srgb_to_linear
from .delight_config import LOG_EPS, LUMA, DelightConfig
from .res_block import run_unet, unet_levels


def conv(cin: int, cout: int, k: int = 3) -> nn.Conv2d:
    return res_block.conv(cin, cout, k, padding_mode="reflect")


def log_luminance(srgb: torch.Tensor) -> torch.Tensor:
    """(B, 3, H, W) sRGB → (B, 1, H, W) log of linear Rec. 709 luminance."""
    luma = torch.tensor(LUMA, dtype=srgb.dtype, device=srgb.device).view(1, 3, 1, 1)
    return torch.log((srgb_to_linear(srgb.clamp(0.0, 1.0)) * luma).sum(dim=1, keepdim=True) + LOG_EPS)


def zero_mean(field: torch.Tensor) -> torch.Tensor:
    return field - field.mean(dim=(2, 3), keepdim=True)


class DelightNet(nn.Module):
    def __init__(self, config: DelightConfig = DelightConfig()):
        super().__init__()
        self.config = config
        p2 = config.patch ** 2
        w = config.widths
        self.stem = conv(4 * p2, w[0])                      # sRGB and log-luminance
        self.down, self.up = unet_levels(w, config.blocks_per_level, "reflect")
        self.head = nn.Sequential(nn.GroupNorm(8, w[0]), nn.SiLU(), conv(w[0], p2))
        nn.init.zeros_(self.head[-1].weight)                # starts at "no shading": the identity
        nn.init.zeros_(self.head[-1].bias)

    def forward(self, crop: torch.Tensor) -> torch.Tensor:
        """crop (B, 3, H, W) sRGB in [0, 1], H and W multiples of `multiple` → zero-mean log-shading
        (B, 1, H, W)."""
        p = self.config.patch
        log_y = log_luminance(crop)
        features = torch.cat([crop * 2 - 1, zero_mean(log_y)], dim=1)
        x = run_unet(self.stem(F.pixel_unshuffle(features, p)), self.down, self.up)
        return zero_mean(F.pixel_shuffle(self.head(x), p).float())

    @property
    def multiple(self) -> int:
        return self.config.patch * 2 ** (len(self.config.widths) - 1)


def shading_target(crop: torch.Tensor, albedo: torch.Tensor, sigma_px: float = 0.0) -> torch.Tensor:
    """The renderer's zero-mean log-shading of a crop, from its albedo pass: log Y(crop) - log Y(albedo),
    smoothed by a Gaussian of sigma_px (reflected borders) when it is above 0."""
    target = log_luminance(crop) - log_luminance(albedo)
    if sigma_px > 0:
        radius = int(math.ceil(3 * sigma_px))
        x = torch.arange(-radius, radius + 1, dtype=target.dtype, device=target.device)
        kernel = torch.exp(-0.5 * (x / sigma_px) ** 2)
        kernel = kernel / kernel.sum()
        target = F.pad(target, (radius, radius, radius, radius), mode="reflect")
        target = F.conv2d(target, kernel.view(1, 1, 1, -1))
        target = F.conv2d(target, kernel.view(1, 1, -1, 1))
    return zero_mean(target)


def delight_loss(model: DelightNet, crop: torch.Tensor, albedo: torch.Tensor) -> torch.Tensor:
    """L1 on the zero-mean log-shading, weighted down where the albedo is near black (its log is noise there),
    plus L1 on its gradients (the fold edges a blur would keep). model may be wrapped in DistributedDataParallel
    (torchrun), which holds it as .module."""
    core = model.module if hasattr(model, "module") else model
    target = shading_target(crop, albedo, core.config.shading_sigma_px)
    with torch.no_grad():
        y = torch.exp(log_luminance(albedo))
        weight = y / (y + 0.01)
    pred = model(crop)
    error = pred - target
    error = error - (error * weight).sum(dim=(2, 3), keepdim=True) / weight.sum(dim=(2, 3), keepdim=True)
    loss = (error.abs() * weight).mean()
    gx = (error[:, :, :, 1:] - error[:, :, :, :-1]).abs() * torch.minimum(weight[:, :, :, 1:], weight[:, :, :, :-1])
    gy = (error[:, :, 1:] - error[:, :, :-1]).abs() * torch.minimum(weight[:, :, 1:], weight[:, :, :-1])
    return loss + 0.5 * (gx.mean() + gy.mean())
