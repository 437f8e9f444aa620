"""Sampling like the GPU, in numpy: bilinear, pixel centres at (i + 0.5) / size, textures uploaded bottom row
first; and the encoded-normal conversions. The baker and the texture sets reproduce the viewer with these."""

from __future__ import annotations

import cv2
import numpy as np

FLAT_NORMAL = np.array([0.5, 0.5, 1.0], np.float32)



def bilinear(img: np.ndarray, x: np.ndarray, y: np.ndarray, wrap: bool) -> np.ndarray:
    """img HxWxC; x, y float pixel coordinates with pixel centres on integers, row 0 at the top."""
    h, w = img.shape[:2]
    x0f, y0f = np.floor(x), np.floor(y)
    fx, fy = (x - x0f).astype(np.float32)[:, None], (y - y0f).astype(np.float32)[:, None]
    x0, y0 = x0f.astype(np.int64), y0f.astype(np.int64)
    if wrap:
        x0, y0 = x0 % w, y0 % h
        x1, y1 = (x0 + 1) % w, (y0 + 1) % h
    else:
        x1, y1 = np.clip(x0 + 1, 0, w - 1), np.clip(y0 + 1, 0, h - 1)
        x0, y0 = np.clip(x0, 0, w - 1), np.clip(y0, 0, h - 1)
    top = img[y0, x0] * (1 - fx) + img[y0, x1] * fx
    bottom = img[y1, x0] * (1 - fx) + img[y1, x1] * fx
    return top * (1 - fy) + bottom * fy


def sample(img: np.ndarray, t: np.ndarray, wrap: bool) -> np.ndarray:
    """texture(map, t) as the renderer sees it: t.y = 0 is the image's bottom row (rows uploaded reversed)."""
    h, w = img.shape[:2]
    return bilinear(img, t[:, 0] * w - 0.5, (1.0 - t[:, 1]) * h - 0.5, wrap)


def prefiltered(cache: dict, key, img: np.ndarray, texels_x: float, texels_y: float) -> np.ndarray:
    """The image reduced so one output texel covers about one source texel (what mip-mapping gives)."""
    fx, fy = max(texels_x, 1.0), max(texels_y, 1.0)
    if max(fx, fy) < 1.25:
        return img
    h, w = img.shape[:2]
    size = (max(1, round(w / fx)), max(1, round(h / fy)))
    ck = (key, size)
    if ck not in cache:
        out = cv2.resize(img, size, interpolation=cv2.INTER_AREA)
        cache[ck] = out if out.ndim == 3 else out[:, :, None]
    return cache[ck]


def encode_normal(n: np.ndarray) -> np.ndarray:
    return n * 0.5 + 0.5


def decode_normal(enc: np.ndarray) -> np.ndarray:
    return enc * 2.0 - 1.0


def normalize(v: np.ndarray, fallback=(0.0, 0.0, 1.0)) -> np.ndarray:
    length = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(length > 1e-12, v / np.maximum(length, 1e-12), np.asarray(fallback, v.dtype))
