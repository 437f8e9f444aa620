"""The low band: a space for a diffusion model that corrects the analytic result's colour and shading and
leaves its detail alone (DenoiserConfig.space = 'low_band').

Why (session-7 closing note): every compact model that drew 8x8-pixel cells through 64 features at its first
convolution left coloured blotches and noise in its samples, and lost to the analytic tile it started from.
What the analytic tile gets most wrong on the texture test split is not detail but the mean colour: the flat
render x0 is 0.10 brighter than the photographed crop (0.399 against 0.302 in sRGB on pairs 128-175), and the
analytic tile with x0's mean colour put in gains 0.05 SSIM and 0.11 FLIP (colour_shift_study.py). In the low
band each 8x8 cell is one RGB value (32² x 3 at 256²), which the network can carry through at full
precision; the output is the analytic tile's high band (the tile minus its own low band, upsampled) plus the
sampled low band, upsampled. The detail is the analytic backend's, so the sampler cannot add pixel noise.

Upsampling is bilinear between cell centres, wrapping around for textures (so the output still tiles) and
clamped at the edges for prints.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


def cell_means(encoded: torch.Tensor) -> torch.Tensor:
    """(B, 3·p², g, g) pixel-unshuffled encoding → (B, 3, g, g): the mean of each colour over each cell."""
    b, c, h, w = encoded.shape
    return encoded.view(b, 3, c // 3, h, w).mean(dim=2)


def upsample(low: torch.Tensor, patch: int, wrap: bool) -> torch.Tensor:
    """(B, C, g, g) → (B, C, g·p, g·p), bilinear between cell centres; wrap: periodic at the borders."""
    padded = F.pad(low, (1, 1, 1, 1), mode="circular" if wrap else "replicate")
    up = F.interpolate(padded, scale_factor=patch, mode="bilinear", align_corners=False)
    return up[:, :, patch:-patch, patch:-patch]


def merge(low: torch.Tensor, base_encoded: torch.Tensor, patch: int, wrap: bool) -> torch.Tensor:
    """The image, in [-1, 1] (B, 3, H, W), whose low band is `low` and whose high band is the base's:
    base + up(low - the base's own low band)."""
    base = F.pixel_shuffle(base_encoded, patch)
    return base + upsample(low - cell_means(base_encoded), patch, wrap)
