"""A sheen estimate for a flat fabric texture (KHR_materials_sheen colour and roughness): a prior, not a
measurement. One photo under unknown light cannot separate the sheen lobe from the diffuse one, so the
strength follows what the PBR estimate already knows: fibre-rough surfaces (pile, velvet, wool, brushed
cotton: high estimated roughness) catch a rim of light at grazing angles, smooth ones (satin, coated prints)
do not. The colour is the fabric's own, lightened toward white, as velvet and wool show it.
"""

from __future__ import annotations

import numpy as np

from common.image_io import srgb_to_linear

SHEEN_MAX = 0.5                 # sheen colour's largest component on the roughest fabrics
ROUGHNESS_RANGE = (0.55, 0.9)   # mean estimated roughness over which the strength goes from 0 to SHEEN_MAX
WHITE_MIX = 0.5                 # how far the sheen colour goes from the fabric's hue toward white
SHEEN_ROUGHNESS = 0.5


def sheen_prior(albedo_srgb: np.ndarray, roughness: np.ndarray) -> tuple[tuple[float, float, float], float]:
    """(sheen colour in linear RGB, sheen roughness) for a texture's albedo (sRGB HxWx3) and roughness map."""
    r = float(np.mean(np.asarray(roughness, np.float32)))
    lo, hi = ROUGHNESS_RANGE
    strength = SHEEN_MAX * float(np.clip((r - lo) / (hi - lo), 0.0, 1.0))
    if strength <= 0.0:
        return (0.0, 0.0, 0.0), SHEEN_ROUGHNESS
    mean = srgb_to_linear(np.asarray(albedo_srgb, np.float32)[..., :3]).reshape(-1, 3).mean(axis=0)
    hue = np.sqrt(mean / max(float(mean.max()), 1e-6))          # the hue, brightened
    colour = strength * ((1.0 - WHITE_MIX) * hue + WHITE_MIX)
    return tuple(float(c) for c in np.clip(colour, 0.0, 1.0)), SHEEN_ROUGHNESS
