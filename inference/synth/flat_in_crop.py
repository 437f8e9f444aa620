"""The flat target seen in a crop's own frame, from the crop's tile-coordinate pass.

A texture pair's crop and its flat target x0 show the same tile in different frames: the crop as the garment
bends it, x0 flat and one tile exactly. The renderer's 'tiles' pass (PairConfig.crop_passes) stores, for every
crop pixel, the tile coordinates the shader sampled modulo one tile, so x0 can be resampled into the crop's
frame: what the crop would look like under the flat render's light. That makes "the crop relit as the flat
target" a pixel-aligned supervised problem, with the fine relief shading that the flat render keeps.

The pass is 8-bit, a code per pixel at the crop's usual scale (about one tile over 256 pixels). Its
coordinates are averaged as phases (exp 2 pi i u) over a small Gaussian, which undoes the rounding and wraps
across the tile's edges without a seam. Where the pass itself jumps across a tile edge its filtered texels
hold no coordinate; those pixels are returned as invalid.
"""

from __future__ import annotations

import cv2
import numpy as np

PHASE_SIGMA_PX = 1.5          # the Gaussian the coordinates' phases are averaged over
MAX_STEP = 0.03               # of a tile: a larger step between neighbours is a filtered tile edge


def _wrapped(d: np.ndarray) -> np.ndarray:
    return (d + 0.5) % 1.0 - 0.5


def tile_coordinates(tiles: np.ndarray, sigma_px: float = PHASE_SIGMA_PX) -> tuple[np.ndarray, np.ndarray]:
    """The 'tiles' pass (HxWx3, red = u and green = v modulo 1, in [0, 1]) → (HxWx2 coordinates modulo 1,
    HxW bool mask of the pixels whose coordinate is sound)."""
    frac = np.asarray(tiles, np.float64)[..., :2]
    valid = np.ones(frac.shape[:2], bool)
    for c in range(2):
        f = frac[..., c]
        gx = np.abs(_wrapped(np.diff(f, axis=1)))
        gy = np.abs(_wrapped(np.diff(f, axis=0)))
        jump = np.zeros_like(valid)
        jump[:, 1:] |= gx > MAX_STEP
        jump[:, :-1] |= gx > MAX_STEP
        jump[1:] |= gy > MAX_STEP
        jump[:-1] |= gy > MAX_STEP
        valid &= ~jump
    weight = valid.astype(np.float64)
    coords = np.empty_like(frac)
    for c in range(2):
        phase = np.exp(2j * np.pi * frac[..., c]) * weight
        re = cv2.GaussianBlur(phase.real, (0, 0), sigma_px, borderType=cv2.BORDER_REFLECT)
        im = cv2.GaussianBlur(phase.imag, (0, 0), sigma_px, borderType=cv2.BORDER_REFLECT)
        coords[..., c] = np.mod(np.angle(re + 1j * im) / (2 * np.pi), 1.0)
    return coords.astype(np.float32), valid


def flat_in_crop(flat: np.ndarray, tiles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A map of one tile (x0, or any of the target's maps: row 0 at the tile's top, +v up) resampled into the
    crop's frame by its tiles pass → (image of the crop's size, bool mask of the sound pixels)."""
    coords, valid = tile_coordinates(tiles)
    h, w = np.asarray(flat).shape[:2]
    map_x = (coords[..., 0] * w - 0.5).astype(np.float32)
    map_y = ((1.0 - coords[..., 1]) * h - 0.5).astype(np.float32)
    image = cv2.remap(np.asarray(flat, np.float32), map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
    return image, valid
