"""The photo's exposure undone: a flat texture shows its fabric as the paper's flat render does.

The flat render lights one tile with a point light calibrated so that a white Lambertian surface renders 1.0
(`FLAT_WHITE`). A photo shows the same white at a lower level (`photo_white`): the camera exposes for the
whole scene and keeps headroom for highlights. A backend that flattens the crop's pixels (the analytic one)
keeps the photo's exposure; this puts its texture in the flat render's light: one linear gain
FLAT_WHITE / photo_white, with the levels above SHOULDER_KNEE compressed smoothly towards 1 instead of
clipped, so that a pale fabric keeps the weave its normal map is read from. Learned backends learn the flat
light from their targets and are left alone.

Where the garment's mask in the photo is known, photo_white comes from the photo itself (`crop_photo_white`):
the garment's lit level (the 75th percentile of the linear luminance of its pixels that could be the crop's
fabric, `garment_lit_level`) is taken to show its fabric at LIT_WHITE, and the crop's mean over that level says how much of the light the crop receives. A crop
in a fold's shadow then gets the larger gain it needs, and one on the lit chest a smaller one; the constant
PHOTO_WHITE gives every crop the same.
"""

from __future__ import annotations

import numpy as np

SHOULDER_KNEE = 0.8    # linear level above which the gained texture is compressed towards 1
FLAT_WHITE = 1.0       # the flat render's white Lambertian surface, linear
# A white diffuse surface in a photo, linear: the exposure assumed when none is given. Fitted on the synthetic
# training pairs as the median ratio of the crop's mean linear luminance to its flat target's
# (tests/benchmarks/photo_white_study.py); the Cycles dev set's renders put it lower (0.61 by the same ratio).
PHOTO_WHITE = 0.79
# The level at which a photo's garment shows its fabric on its lit side (the 75th percentile of the luminance
# of the garment's pixels of the crop's fabric, over the fabric's mean albedo). Fitted on the Cycles dev set,
# whose renders are exposed for their light as a camera is for its scene
# (tests/benchmarks/photo_white_study.py --photos); the synthetic pairs cannot fit it: each of their crops is
# exposed for its own centre.
LIT_WHITE = 0.72
LIT_PERCENTILE = 75.0
# The range a photo's estimate is kept in: a garment mask that misses the garment must not blow the tile out.
PHOTO_WHITE_RANGE = (0.25, 1.0)
# The share of the crop's box the garment mask must cover for the mask to say anything of the crop's garment:
# an automatic mask of a portrait can hold the face and the shirt and miss the dark jacket the box is on.
MIN_BOX_ON_MASK = 0.5
LUMINANCE = np.array([0.2126, 0.7152, 0.0722], np.float32)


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


def to_photo_light(texture_srgb: np.ndarray, photo_white: float) -> np.ndarray:
    """to_flat_light undone: the texture at the photo's levels again (float32 sRGB). The relief a PBR
    estimator reads from log-luminance is the same at any gain, but the shoulder compresses it in the
    highlights; this gives it back."""
    if not np.isfinite(photo_white) or photo_white <= 0:
        raise ValueError(f"photo_white must be a positive number, not {photo_white}")
    img = np.asarray(texture_srgb, np.float32)
    if photo_white == FLAT_WHITE:
        return img.copy()
    from common.image_io import linear_to_srgb, srgb_to_linear
    lin = shoulder_inverse(srgb_to_linear(img[..., :3])) * np.float32(photo_white / FLAT_WHITE)
    out = linear_to_srgb(np.clip(lin, 0.0, 1.0)).astype(np.float32)
    return np.concatenate([out, img[..., 3:]], axis=-1) if img.shape[-1] > 3 else out


def shoulder_inverse(linear: np.ndarray, knee: float = SHOULDER_KNEE) -> np.ndarray:
    """The level highlight_shoulder maps to `linear` (levels at 1 or above come back finite: the top of the
    float32 range the shoulder reaches)."""
    y = np.asarray(linear, np.float32)
    room = np.float32(1.0 - knee)
    left = np.maximum(1.0 - (y - knee) / room, np.float32(1e-6))
    return np.where(y <= knee, y, knee - room * np.log(left)).astype(np.float32)


def highlight_shoulder(linear: np.ndarray, knee: float = SHOULDER_KNEE) -> np.ndarray:
    """Identity up to knee, then an exponential shoulder with slope 1 at the knee that approaches 1: the order
    of the levels (the detail) survives where a clip at 1 would flatten it."""
    x = np.maximum(np.asarray(linear, np.float32), 0.0)
    room = np.float32(1.0 - knee)
    over = np.maximum(x - knee, 0.0)
    return np.where(x <= knee, x, knee + room * (1.0 - np.exp(-over / room))).astype(np.float32)


def garment_lit_level(photo_srgb: np.ndarray, mask: np.ndarray, crop_srgb: np.ndarray | None = None,
                      max_samples: int = 200_000) -> float | None:
    """The garment's lit level: the LIT_PERCENTILE of the linear luminance of the photo's pixels inside mask
    (HxW bool, the photo's size), read from at most about max_samples of them. With crop_srgb, only the
    pixels of the crop's fabric count (`same_fabric`): a portrait's face, shirt or flag is not the jacket's
    lit side. None when too few pixels are left or the garment is black."""
    from common.image_io import srgb_to_linear
    mask = np.asarray(mask, bool)
    if mask.shape != photo_srgb.shape[:2]:
        raise ValueError(f"the garment mask is {mask.shape[1]}x{mask.shape[0]}, the photo "
                         f"{photo_srgb.shape[1]}x{photo_srgb.shape[0]}")
    count = int(mask.sum())
    if count == 0:
        return None
    step = max(1, int(np.sqrt(count / max_samples)))
    pixels = srgb_to_linear(np.asarray(photo_srgb, np.float32)[::step, ::step][mask[::step, ::step]][:, :3])
    if crop_srgb is not None:
        pixels = pixels[same_fabric(pixels, srgb_to_linear(np.asarray(crop_srgb, np.float32)[..., :3]))]
    if len(pixels) < MIN_LIT_PIXELS:
        return None
    level = float(np.percentile(pixels @ LUMINANCE, LIT_PERCENTILE))
    return level if level > 1e-4 else None


def box_share_on_mask(mask: np.ndarray, corners: np.ndarray, samples: int = 64) -> float:
    """The share of the quad `corners` (4x2 photo pixels) that mask (HxW bool) covers, read on a grid of at
    most samples x samples points over the quad's bounds (0 for a quad outside the photo)."""
    import cv2
    mask = np.asarray(mask)
    h, w = mask.shape[:2]
    c = np.asarray(corners, np.float64)
    x0, y0 = max(0, int(np.floor(c[:, 0].min()))), max(0, int(np.floor(c[:, 1].min())))
    x1, y1 = min(w, int(np.ceil(c[:, 0].max()))), min(h, int(np.ceil(c[:, 1].max())))
    if x1 <= x0 or y1 <= y0:
        return 0.0
    step = max(1, int(np.ceil(max(x1 - x0, y1 - y0) / samples)))
    grid = np.asarray(mask[y0:y1:step, x0:x1:step], bool)
    inside = np.zeros(grid.shape, np.uint8)
    pts = np.round(((c - [x0, y0]) / step - 0.5) * 16).astype(np.int32)     # grid point (i, j) sits at i*step
    cv2.fillConvexPoly(inside, pts, 1, shift=4)
    inside = inside.astype(bool)
    return float(grid[inside].mean()) if inside.any() else 0.0


MIN_LIT_PIXELS = 256
SAME_FABRIC_LEVELS = 4.0       # a garment's shading spans about this factor either way of a crop's mean
CHROMA_BINS = 24               # over r/(r+g+b) and g/(r+g+b) in [0, 0.6]: the crop's colours
CHROMA_SHARE = 0.001           # a chroma bin holding this share of the crop's pixels is one of its colours


def same_fabric(pixels_linear: np.ndarray, crop_linear: np.ndarray) -> np.ndarray:
    """Which of the pixels (Nx3 linear RGB) could be the crop's fabric under another share of the light: a
    colour (chromaticity) the crop holds, at a level within SAME_FABRIC_LEVELS of the crop's mean."""
    crop = crop_linear.reshape(-1, 3)
    crop_level = float((crop @ LUMINANCE).mean())

    def bins(rgb):
        chroma = rgb[:, :2] / (rgb.sum(axis=1, keepdims=True) + np.float32(1e-4))
        return np.clip((chroma / 0.6 * CHROMA_BINS).astype(np.int32), 0, CHROMA_BINS - 1)

    b = bins(crop)
    share = np.zeros((CHROMA_BINS, CHROMA_BINS), np.float32)
    np.add.at(share, (b[:, 0], b[:, 1]), 1.0 / len(b))
    p = bins(pixels_linear)
    level = pixels_linear @ LUMINANCE
    return ((share[p[:, 0], p[:, 1]] > CHROMA_SHARE) & (level > crop_level / SAME_FABRIC_LEVELS)
            & (level < crop_level * SAME_FABRIC_LEVELS))


def crop_photo_white(crop_srgb: np.ndarray, lit_level: float | None) -> float:
    """The photo_white of one crop: LIT_WHITE scaled by the crop's mean linear luminance over the garment's
    lit level, kept in PHOTO_WHITE_RANGE; PHOTO_WHITE where the level is unknown."""
    if lit_level is None or not np.isfinite(lit_level) or lit_level <= 0:
        return PHOTO_WHITE
    from common.image_io import srgb_to_linear
    crop_level = float((srgb_to_linear(np.asarray(crop_srgb, np.float32)[..., :3]) @ LUMINANCE).mean())
    lo, hi = PHOTO_WHITE_RANGE
    return float(np.clip(LIT_WHITE * crop_level / lit_level, lo, hi))
