"""The low band: a space for a diffusion model that corrects the analytic result's colour and shading and
leaves its detail alone (DenoiserConfig.space = 'low_band').

Why: a compact model that draws 8x8-pixel cells through 64 features at its first convolution leaves coloured
blotches and noise in its samples, and loses to the analytic tile it starts from. What the analytic tile gets
most wrong on the synthetic texture test split is not detail but the mean colour (the flat render is brighter
than the photographed crop; docs/experiments.md). In the low band each 8x8 cell is one RGB value (32² x 3 at 256²), which the network can carry through at full
precision; the output is the analytic tile's high band (the tile minus its own low band, upsampled) plus the
sampled low band, upsampled. The detail is the analytic backend's, so the sampler cannot add pixel noise.

Upsampling is bilinear between cell centres, wrapping around for textures (so the output still tiles) and
clamped at the edges for prints.

The cutoff (DenoiserConfig.low_band_cutoff): a pattern whose motifs are 16-60 px across lives partly in the
low band, and the training targets are not in register with the analytic tile (another scale, the cloth's
distortion), so a model free to change the whole low band learns to blur the motifs into ghosts (better
scores, visibly worse spots). With a cutoff the correction is kept to its smooth part, a few cycles per tile:
colour and shading, not the pattern (measurements in docs/experiments.md).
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


def smooth(field: torch.Tensor, cutoff: int) -> torch.Tensor:
    """(B, C, g, g) periodic field → its Fourier series up to `cutoff` cycles per image on each axis (an
    idempotent projection: smoothing a smooth field changes nothing)."""
    spectrum = torch.fft.rfft2(field.float())
    k = torch.fft.fftfreq(field.shape[-2], 1.0 / field.shape[-2]).abs()
    keep = (k[:, None] <= cutoff) & (torch.arange(spectrum.shape[-1])[None, :] <= cutoff)
    return torch.fft.irfft2(spectrum * keep.to(spectrum.device), s=field.shape[-2:]).to(field.dtype)


def merge(low: torch.Tensor, base_encoded: torch.Tensor, patch: int, wrap: bool, cutoff: int = 0) -> torch.Tensor:
    """The image, in [-1, 1] (B, 3, H, W), whose low band is `low` and whose high band is the base's:
    base + up(low - the base's own low band). cutoff > 0: only the smooth part of that correction (up to
    `cutoff` cycles per image) is applied, so the base's pattern stays where it is (textures only)."""
    base = F.pixel_shuffle(base_encoded, patch)
    correction = low - cell_means(base_encoded)
    if cutoff:
        correction = smooth(correction, cutoff)
    return base + upsample(correction, patch, wrap)
