"""What the compact UNets share (PBR estimator, delighting network): the residual block (GroupNorm, SiLU, 3x3
convolution, twice, plus a 1x1 skip where the width changes) and the levels built from it, each halving the
grid on the way down and doubling it on the way up with a skip connection. The padding is the model's:
circular for maps that must tile, reflect for crops, which do not."""

from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F


def conv(cin: int, cout: int, k: int = 3, padding_mode: str = "circular") -> nn.Conv2d:
    return nn.Conv2d(cin, cout, k, padding=k // 2, padding_mode=padding_mode)


class ResBlock(nn.Module):
    def __init__(self, cin: int, cout: int, padding_mode: str = "circular"):
        super().__init__()
        self.norm1 = nn.GroupNorm(8, cin)
        self.conv1 = conv(cin, cout, padding_mode=padding_mode)
        self.norm2 = nn.GroupNorm(8, cout)
        self.conv2 = conv(cout, cout, padding_mode=padding_mode)
        self.skip = nn.Conv2d(cin, cout, 1) if cin != cout else nn.Identity()

    def forward(self, x):
        h = self.conv1(F.silu(self.norm1(x)))
        h = self.conv2(F.silu(self.norm2(h)))
        return h + self.skip(x)


def unet_levels(widths, blocks_per_level: int, padding_mode: str = "circular") -> tuple[nn.ModuleList, nn.ModuleList]:
    """The down levels (one per width) and the up levels (one fewer) of a UNet."""
    w = widths
    down = nn.ModuleList()
    for i in range(len(w)):
        cin = w[i - 1] if i else w[0]
        down.append(nn.Sequential(*[ResBlock(cin if j == 0 else w[i], w[i], padding_mode)
                                    for j in range(blocks_per_level)]))
    up = nn.ModuleList()
    for i in reversed(range(len(w) - 1)):
        up.append(nn.Sequential(*[ResBlock(w[i + 1] + w[i] if j == 0 else w[i], w[i], padding_mode)
                                  for j in range(blocks_per_level)]))
    return down, up


def run_unet(x: torch.Tensor, down: nn.ModuleList, up: nn.ModuleList) -> torch.Tensor:
    """Down the levels (average pooling between them), then up (nearest upsampling, the skip concatenated)."""
    skips = []
    for i, level in enumerate(down):
        if i:
            x = F.avg_pool2d(x, 2)
        x = level(x)
        skips.append(x)
    for level, skip in zip(up, reversed(skips[:-1])):
        x = F.interpolate(x, scale_factor=2, mode="nearest")
        x = level(torch.cat([x, skip], dim=1))
    return x
