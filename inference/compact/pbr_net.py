"""The compact PBR estimator: flat texture → albedo, normal, roughness, metallic, in one forward pass.

The paper fine-tunes MatFusion (unreleased); here a small fully convolutional UNet, trained on the real
PBR sets and the procedural families with real relief, works on a 4x pixel-unshuffled grid so a 1024²
texture costs a 256² grid. Every convolution pads circularly, so every map keeps the texture's tiling,
and the network runs at any size that is a multiple of 16.
"""

from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

from ..pbr_analytic import LUMA
from .albedo_prior import analytic_albedo, linear_to_srgb, srgb_to_linear
from .pbr_config import LOG_GAIN_RANGE, MIN_BASE_Z, PBRConfig
from .res_block import conv, run_unet, unet_levels

_LUMA = torch.from_numpy(LUMA).float().view(1, 3, 1, 1)
MAPS = (("albedo", 3), ("normal", 3), ("roughness", 1), ("metallic", 1))


def gain_statistics(texture: torch.Tensor, roughness: torch.Tensor) -> torch.Tensor:
    """(B, 5): what the flat render's brightness over its albedo depends on (PBRConfig.albedo_gain)."""
    with torch.autocast(texture.device.type, enabled=False):
        luminance = (srgb_to_linear(texture.float().clamp(0.0, 1.0)) * _LUMA.to(texture.device)).sum(dim=1)
        log_y = torch.log(luminance + 1e-3)                                      # (B, H, W)
        mean_log = torch.log(luminance.mean(dim=(1, 2)) + 1e-3)
        r = roughness.float().mean(dim=(1, 2, 3))
        return torch.stack([r, r * r, mean_log, r * mean_log, log_y.std(dim=(1, 2))], dim=1)


class PBREstimator(nn.Module):
    # The gain head is 18 numbers whose fitted values are of order 10; Adam moves each by about the learning
    # rate per step, so it learns at 50 times the rate of the convolutions (training.parameter_groups).
    LR_SCALES = {"gain.": 50.0}

    def __init__(self, config: PBRConfig = PBRConfig()):
        super().__init__()
        self.config = config
        p2 = config.patch ** 2
        w = config.widths
        self.stem = conv(3 * p2, w[0])
        self.down, self.up = unet_levels(w, config.blocks_per_level, "circular")
        self.head = nn.Sequential(nn.GroupNorm(8, w[0]), nn.SiLU(), conv(w[0], 8 * p2))
        if config.albedo_base not in ("texture", "analytic"):
            raise ValueError(f"albedo_base must be 'texture' or 'analytic', not '{config.albedo_base}'")
        if config.albedo_gain and not config.albedo_residual:
            raise ValueError("albedo_gain corrects a base albedo: it needs albedo_residual")
        if config.albedo_gain:          # log-gain per channel from gain_statistics(), starting at 0
            self.gain = nn.Linear(5, 3)
            nn.init.zeros_(self.gain.weight)
            nn.init.zeros_(self.gain.bias)
        if config.albedo_residual:      # start at albedo = base, flat normal, mid roughness and metallic
            nn.init.zeros_(self.head[-1].weight)
            nn.init.zeros_(self.head[-1].bias)
        if config.normal_base not in ("none", "analytic"):
            raise ValueError(f"normal_base must be 'none' or 'analytic', not '{config.normal_base}'")
        if config.normal_base == "analytic":
            self.zero_normal_head()

    def zero_normal_head(self) -> None:
        """Zero the head's normal outputs: with normal_base='analytic' the normal is then the base's. A fine-tune
        from weights trained for another normal_base calls it, as their normal outputs meant something else."""
        p2 = self.config.patch ** 2
        with torch.no_grad():                  # pixel_shuffle: map channel c holds head channels [c p², (c+1) p²)
            self.head[-1].weight[3 * p2:6 * p2].zero_()
            self.head[-1].bias[3 * p2:6 * p2].zero_()

    def forward(self, texture: torch.Tensor, base_normal: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """texture (B, 3, H, W) sRGB in [0, 1], H and W multiples of patch * 2^(levels-1); base_normal (B, 3, H, W)
        encoded, the analytic normal map of each texture (needed with normal_base='analytic')."""
        p = self.config.patch
        x = run_unet(self.stem(F.pixel_unshuffle(texture * 2 - 1, p)), self.down, self.up)
        out = F.pixel_shuffle(self.head(x), p)                                   # (B, 8, H, W)
        if self.config.albedo_residual:
            base = analytic_albedo(texture) if self.config.albedo_base == "analytic" else texture
            local = 0.5 * torch.tanh(out[:, 0:3].float())
            if self.config.albedo_gain:
                local = local - local.mean(dim=(2, 3), keepdim=True)
                stats = gain_statistics(texture, torch.sigmoid(out[:, 6:7].float()).detach())
                gain = torch.exp(self.gain(stats).clamp(-3.0, 3.0))[:, :, None, None]
                albedo = linear_to_srgb(srgb_to_linear((base + local).clamp(0.0, 1.0)) * gain)
            else:
                albedo = (base + local).clamp(0.0, 1.0)
        else:
            albedo = torch.sigmoid(out[:, 0:3])
        if self.config.normal_base == "analytic":
            if base_normal is None:
                raise ValueError("this PBR estimator refines the analytic normal map: pass base_normal")
            b = base_normal.float() * 2 - 1
            slope = b[:, 0:2] / b[:, 2:3].clamp_min(MIN_BASE_Z)
            slope = slope * torch.exp(out[:, 5:6].float().clamp(*LOG_GAIN_RANGE)) + torch.tanh(out[:, 3:5].float())
            n = torch.cat([slope, torch.ones_like(slope[:, :1])], dim=1)
        else:
            n = torch.cat([torch.tanh(out[:, 3:5]), F.softplus(out[:, 5:6]) + 1e-3], dim=1)
        # F.normalize(n, dim=1) by hand: the same values, but torch's vector norm over the channel axis is
        # a large share of a 1024² pass on CPUs without AVX-512 (docs/experiments.md)
        normal = n / (n * n).sum(dim=1, keepdim=True).sqrt().clamp_min(1e-12) * 0.5 + 0.5   # encoded, z > 0
        return {"albedo": albedo, "normal": normal, "roughness": torch.sigmoid(out[:, 6:7]),
                "metallic": torch.sigmoid(out[:, 7:8])}

    @property
    def multiple(self) -> int:
        return self.config.patch * 2 ** (len(self.config.widths) - 1)
