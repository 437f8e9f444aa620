"""The compact delighting network's forward pass in numpy, for the runtime.

`auto` delighting runs the delighting network (delight_net.py) wherever its weights are installed. Through
torch that would make every analytic extraction import torch, which costs more than the rest of a cold
`extract`; the network is a small UNet on a quarter of the crop's side, so numpy runs it from the same
safetensors weights with the layers of pbr_numpy (reflect padding, as the network's). tests/test_learned_delighting.py
holds the two forward passes to the same output.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .delight_config import LOG_EPS, LUMA, DelightConfig
from .pbr_numpy import (check_state, conv2d, group_norm, load_numpy_network, pixel_shuffle, pixel_unshuffle, run_unet,
                         silu, srgb_to_linear, unet_shapes)

PADDING = "reflect"       # a crop is not periodic (delight_net.conv)


class NumpyDelightNet:
    """DelightNet.forward on one crop, from its state dict (names as torch's)."""

    def __init__(self, config: DelightConfig, state: dict[str, np.ndarray]):
        self.config = config
        self.state = {k: np.asarray(v, np.float32) for k, v in state.items()}
        w, p2 = config.widths, config.patch ** 2
        check_state(self.state, {"stem.weight": (w[0], 4 * p2, 3, 3), "stem.bias": (w[0],),
                                 "head.0.weight": (w[0],), "head.0.bias": (w[0],),
                                 "head.2.weight": (p2, w[0], 3, 3), "head.2.bias": (p2,),
                                 **unet_shapes(w, config.blocks_per_level)}, "delighting network")

    @property
    def multiple(self) -> int:
        return self.config.patch * 2 ** (len(self.config.widths) - 1)

    def __call__(self, crop: np.ndarray) -> np.ndarray:
        """crop (H, W, 3) sRGB in [0, 1], H and W multiples of `multiple` → zero-mean log-shading (H, W)."""
        cfg, s = self.config, self.state
        crop = np.clip(np.asarray(crop, np.float32), 0.0, 1.0)
        log_y = np.log(srgb_to_linear(crop) @ np.asarray(LUMA, np.float32) + LOG_EPS)[:, :, None]
        features = np.concatenate([crop * 2 - 1, log_y - log_y.mean()], axis=2).astype(np.float32)
        x = conv2d(pixel_unshuffle(features, cfg.patch), s["stem.weight"], s["stem.bias"], PADDING)
        x = run_unet(s, x, len(cfg.widths), cfg.blocks_per_level, PADDING)
        x = silu(group_norm(x, s["head.0.weight"], s["head.0.bias"]))
        field = pixel_shuffle(conv2d(x, s["head.2.weight"], s["head.2.bias"], PADDING), cfg.patch)[:, :, 0]
        return (field - field.mean()).astype(np.float32)


def load_delight_numpy(folder: Path) -> tuple[NumpyDelightNet, dict]:
    """(network, card) from a folder's delighting model card and weights (pbr_numpy.load_numpy_network)."""
    return load_numpy_network(folder, "delight", DelightConfig, NumpyDelightNet)
