"""Delighting with the compact delighting network (delight_net.py): the runtime side, no training code and no
torch (the installed network runs as delight_numpy.NumpyDelightNet; a torch DelightNet is taken too, for the
training's sample sheets).

The crop is brought to the network's working size (its longer side at most WORK_PX, as the network was
trained on crops of about one tile at 256²), padded by reflection to a multiple of the network's stride, and
the predicted log-shading is resized back to the crop and divided out keeping the crop's mean colour
(inference.delighting.divide_shading), exactly as the analytic estimate is.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from ..delighting import divide_shading

WORK_PX = 256


def log_shading_with(model, image_srgb: np.ndarray) -> np.ndarray:
    """The network's zero-mean log-shading of an sRGB crop (HxWx3 float in [0, 1]) at the crop's size."""
    img = np.clip(np.asarray(image_srgb, np.float32)[..., :3], 0.0, 1.0)
    h, w = img.shape[:2]
    scale = min(1.0, WORK_PX / max(h, w))
    sw, sh = max(16, int(round(w * scale))), max(16, int(round(h * scale)))
    small = cv2.resize(img, (sw, sh), interpolation=cv2.INTER_AREA) if (sw, sh) != (w, h) else img
    m = model.multiple
    ph, pw = -sh % m, -sw % m
    mode = "reflect" if ph < sh and pw < sw else "edge"
    padded = np.pad(small, ((ph // 2, ph - ph // 2), (pw // 2, pw - pw // 2), (0, 0)), mode=mode)
    if hasattr(model, "state"):                       # delight_numpy.NumpyDelightNet
        field = model(padded)
    else:                                             # delight_net.DelightNet
        import torch
        with torch.no_grad():
            field = model(torch.from_numpy(np.ascontiguousarray(padded.transpose(2, 0, 1)))[None])[0, 0].numpy()
    field = field[ph // 2:ph // 2 + sh, pw // 2:pw // 2 + sw]
    if (sw, sh) != (w, h):
        field = cv2.resize(field, (w, h), interpolation=cv2.INTER_LINEAR)
    return (field - field.mean()).astype(np.float32)


def delight_with(model, image_srgb: np.ndarray) -> np.ndarray:
    """An sRGB crop with the network's shading divided out (sRGB float32 HxWx3)."""
    img = np.clip(np.asarray(image_srgb, np.float32)[..., :3], 0.0, 1.0)
    if min(img.shape[:2]) < 4:
        return img.copy()
    return divide_shading(img, log_shading_with(model, img))


class LearnedDelighter:
    """A callable crop → delit crop for the analytic backend, from a models folder (checksum verified)."""

    name = "learned"

    def __init__(self, models_dir: str | Path):
        from .delight_numpy import load_delight_numpy
        self.model, self.card = load_delight_numpy(Path(models_dir))
        self.config = self.model.config

    def __call__(self, image_srgb: np.ndarray) -> np.ndarray:
        return delight_with(self.model, image_srgb)
