"""The compact PBR estimator's configuration (inference.compact.pbr_net builds the network from it; the runtime's
numpy forward pass, inference.compact.pbr_numpy, reads it without torch)."""

from __future__ import annotations

from dataclasses import dataclass

from .config_dict import config_from_dict, config_to_dict

# normal_base='analytic': the base's slopes (x/z, y/z) are read with z at least MIN_BASE_Z, and the network's
# per-pixel log-gain on them is held to LOG_GAIN_RANGE (a tilt from 0.02x to 7x the analytic one)
MIN_BASE_Z = 0.05
LOG_GAIN_RANGE = (-4.0, 2.0)


@dataclass
class PBRConfig:
    patch: int = 4                        # 4x unshuffle: a 256² texture becomes a 64² x 48 grid
    widths: tuple = (32, 64, 96)          # channels per level; each level halves the grid
    blocks_per_level: int = 1
    # Albedo as a base plus a learnt correction: the point-lit flat render is already close to albedo (using
    # it unchanged scored better than the first direct-prediction run did). albedo_base: 'texture' (the
    # input itself) or 'analytic' (inference.pbr_analytic's albedo, which divides out some relief shading).
    albedo_residual: bool = False
    albedo_base: str = "texture"
    # The flat render's brightness is albedo times a fixed point-light irradiance plus a specular sheen whose
    # strength follows roughness (the light and the orthographic view are both overhead), so its ratio to
    # the albedo is one number per material, 0.1 to 4 in linear light on the training set, that no local
    # window sees. albedo_gain: a per-channel linear gain, log-linear in five statistics (the estimator's own
    # mean roughness, its square, the texture's log mean linear luminance, their product, the spread of log
    # luminance), and the local correction made zero-mean so that only the gain moves the mean colour.
    # Eighteen numbers cannot memorise a material; a gain from pooled deep features could, and did (albedo
    # MSE 0.0110 on the test split against the analytic 0.0078, 0.0024 on training targets). Needs
    # albedo_residual.
    albedo_gain: bool = False
    # The normal map as a correction of another estimate: 'none' (the network's own normal, which trained to
    # a flat map: the truth is mostly near flat, and MSE ranks flat first) or 'analytic' (inference.pbr_analytic's
    # normal from the texture's band-passed log-luminance; the network scales its tilt per pixel by a log-gain
    # and adds a slope, both zero before training, so an untrained network returns the analytic normal).
    normal_base: str = "none"

    @classmethod
    def from_dict(cls, values: dict) -> "PBRConfig":
        return config_from_dict(cls, values)

    def to_dict(self) -> dict:
        return config_to_dict(self)
