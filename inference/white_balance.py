"""White balance from a neutral: the colour that something grey or white shows under the photo's light.

A photo taken under coloured light (a sunset, a tungsten room, a green-tinted street) tints every fabric in it,
and from the fabric alone the tint cannot be told from the dye: grey-world and its kin neutralise a red plaid
along with the light (docs/evaluation.md, "White balance from the photo"). A neutral the designer points at (a
white label, a grey seam tape, a wall) holds the light's colour on its own. Dividing the photo's linear RGB by it,
scaled to keep luminance, is the von Kries correction that camera raw tools apply with their white-balance
picker.
"""

from __future__ import annotations

import numpy as np

from common.image_io import linear_to_srgb, srgb_to_linear

from .extraction import ExtractionError

LUMINANCE = np.array([0.2126, 0.7152, 0.0722], np.float32)     # Rec. 709, linear
NEUTRAL_PATCH_PX = 7          # a picked neutral is the median over this many pixels square around the point
MAX_GAIN = 4.0                # a channel is never scaled by more than this (nor less than its inverse)


def neutral_gains(neutral) -> np.ndarray:
    """Per-channel gains that turn neutral (linear RGB, any scale) grey at its own luminance."""
    rgb = np.asarray(neutral, np.float64).reshape(-1)
    if rgb.shape != (3,) or not np.isfinite(rgb).all() or (rgb <= 0).any():
        raise ExtractionError(f"a neutral is three positive linear RGB values, not {neutral!r}")
    gains = float(rgb @ LUMINANCE) / rgb
    if gains.max() > MAX_GAIN or gains.min() < 1.0 / MAX_GAIN:
        raise ExtractionError(f"the neutral {tuple(round(float(v), 3) for v in rgb)} is too saturated to be grey "
                              "or white under any light: pick a grey or white surface")
    return gains.astype(np.float32)


def neutral_at(photo: np.ndarray, x: float, y: float) -> np.ndarray:
    """The linear RGB of the photo (sRGB float HxWx3) around pixel (x, y): the median over a small patch, so
    that a weave's threads and the sensor's noise do not set the light's colour."""
    h, w = photo.shape[:2]
    if not (0 <= x < w and 0 <= y < h):
        raise ExtractionError(f"the neutral point ({x:g}, {y:g}) is outside the {w}x{h} photo")
    r = NEUTRAL_PATCH_PX // 2
    xi, yi = int(x), int(y)
    patch = photo[max(0, yi - r):yi + r + 1, max(0, xi - r):xi + r + 1, :3]
    rgb = np.median(srgb_to_linear(np.clip(patch, 0.0, 1.0)).reshape(-1, 3), axis=0)
    if (rgb <= 1e-4).any():
        raise ExtractionError(f"the neutral point ({x:g}, {y:g}) is black in a channel: pick a lit grey or white "
                              "surface")
    if (rgb >= 0.999).all():
        raise ExtractionError(f"the neutral point ({x:g}, {y:g}) is blown out: pick a grey or white surface that "
                              "is not clipped")
    return rgb.astype(np.float32)


def white_balanced(photo: np.ndarray, neutral) -> np.ndarray:
    """The photo (sRGB float, HxWx3 or HxWx4: alpha kept) as it shows under a white light of the same
    luminance: its linear RGB times neutral_gains(neutral)."""
    gains = neutral_gains(neutral)
    rgb = srgb_to_linear(np.clip(photo[..., :3], 0.0, 1.0)) * gains
    out = np.clip(linear_to_srgb(np.clip(rgb, 0.0, 1.0)), 0.0, 1.0).astype(np.float32)
    return np.concatenate([out, photo[..., 3:]], axis=-1) if photo.shape[-1] == 4 else out


def environment_colour(equirect: np.ndarray) -> np.ndarray:
    """Mean radiance (linear RGB) of an equirectangular environment over the sphere, rows weighted by solid
    angle: the colour a white matte surface takes under it, up to the cosine lobe. The evaluation uses it as
    the neutral a designer would have picked in a photo rendered under that environment."""
    img = np.asarray(equirect, np.float32)[..., :3]
    h = img.shape[0]
    weight = np.sin((np.arange(h) + 0.5) / h * np.pi)[:, None, None]
    return ((img * weight).sum(axis=(0, 1)) / (weight.sum() * img.shape[1])).astype(np.float32)
