"""The photo's exposure undone: a flat texture shows its fabric as the paper's flat render does.

The flat render lights one tile with a point light calibrated so that a white Lambertian surface renders 1.0
(`FLAT_WHITE`). A photo shows the same white at a lower level (`photo_white`): the camera exposes for the
whole scene and keeps headroom for highlights. A backend that flattens the crop's pixels (the analytic one)
keeps the photo's exposure; this puts its texture in the flat render's light: one linear gain
FLAT_WHITE / photo_white, with the levels above SHOULDER_KNEE compressed smoothly towards 1 instead of
clipped, so that a pale fabric keeps the weave its normal map is read from. Learned backends learn the flat
light from their targets and are left alone.
"""

from __future__ import annotations

import numpy as np

SHOULDER_KNEE = 0.8    # linear level above which the gained texture is compressed towards 1
FLAT_WHITE = 1.0       # the flat render's white Lambertian surface, linear
# A white diffuse surface in a photo, linear: the exposure assumed when none is given. Fitted on the synthetic
# training pairs as the median ratio of the crop's mean linear luminance to its flat target's
# (tests/benchmarks/photo_white_study.py); the Cycles dev set's renders put it lower (0.61 by the same ratio).
PHOTO_WHITE = 0.79


def to_flat_light(texture_srgb: np.ndarray, photo_white: float = PHOTO_WHITE) -> np.ndarray:
    """An sRGB texture (HxWx3, floats in [0, 1]) photographed with white at photo_white, as the flat render
    would show it: float32 sRGB in [0, 1]. photo_white = FLAT_WHITE returns it unchanged."""
    if not np.isfinite(photo_white) or photo_white <= 0:
        raise ValueError(f"photo_white must be a positive number, not {photo_white}")
    img = np.asarray(texture_srgb, np.float32)
    if photo_white == FLAT_WHITE:
        return img.copy()
    from common.image_io import linear_to_srgb, srgb_to_linear     # OpenImageIO: not at import time
    lin = srgb_to_linear(img[..., :3]) * np.float32(FLAT_WHITE / photo_white)
    out = linear_to_srgb(highlight_shoulder(lin)).astype(np.float32)
    return np.concatenate([out, img[..., 3:]], axis=-1) if img.shape[-1] > 3 else out


def highlight_shoulder(linear: np.ndarray, knee: float = SHOULDER_KNEE) -> np.ndarray:
    """Identity up to knee, then an exponential shoulder with slope 1 at the knee that approaches 1: the order
    of the levels (the detail) survives where a clip at 1 would flatten it."""
    x = np.maximum(np.asarray(linear, np.float32), 0.0)
    room = np.float32(1.0 - knee)
    over = np.maximum(x - knee, 0.0)
    return np.where(x <= knee, x, knee + room * (1.0 - np.exp(-over / room))).astype(np.float32)
