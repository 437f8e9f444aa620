"""The compact delighting network's configuration (delight_net.py), apart from the network so that the runtime's
numpy pass (delight_numpy.py) reads it without torch."""

from __future__ import annotations

from dataclasses import dataclass

from .config_dict import config_from_dict, config_to_dict

LUMA = (0.2126, 0.7152, 0.0722)
LOG_EPS = 1e-3              # linear floor before the log, as inference.delighting's


@dataclass
class DelightConfig:
    patch: int = 4                        # 4x unshuffle: a 256² crop becomes a 64² x 64 grid
    widths: tuple = (32, 64, 96, 128)     # channels per level; each level halves the grid
    blocks_per_level: int = 1
    # The shading the network learns to remove is the renderer's smoothed by a Gaussian of this sigma (pixels
    # of a 256² crop): folds, fall-off and the light's gradient, while the fine relief shading of the weave
    # stays in the delit crop, as it does in the flat target (lit from above, relief and all). 0: all of it,
    # relief too (the crop's albedo).
    shading_sigma_px: float = 0.0

    @classmethod
    def from_dict(cls, values: dict) -> "DelightConfig":
        return config_from_dict(cls, values)

    def to_dict(self) -> dict:
        return config_to_dict(self)
