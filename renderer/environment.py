"""Environment lights: equirectangular HDR/EXR radiance read with OpenImageIO, and its SH9 irradiance.

CPU side only (numpy); renderer/ibl.py turns an Environment into GPU textures. Kept apart so the synthetic
data builder and tests can reason about an environment (its irradiance, its white balance) without GL.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from common.image_io import ImageReadError, read_image, to_rgb

MAX_GPU_WIDTH = 2048  # larger environments are area-downsampled: the viewport never shows more detail


class EnvironmentFileError(ValueError):
    """An environment file that cannot be used as a light; the message names the file."""


@dataclass
class Environment:
    name: str
    radiance: np.ndarray        # float32 HxWx3, linear, equirectangular, row 0 = zenith
    sh_irradiance: np.ndarray   # float32 9x3: SH9 of E(n)/pi with the basis constants folded in (eval_sh9_irradiance)

    @property
    def mean_radiance(self) -> np.ndarray:
        return self.radiance.reshape(-1, 3).mean(axis=0)


def load_environment(path: str | Path, white_balance: bool = False) -> Environment:
    path = Path(path)
    try:
        pixels = read_image(path)
    except ImageReadError as exc:
        raise EnvironmentFileError(f"environment {exc}") from exc
    return environment_from_array(to_rgb(pixels), path.stem, white_balance=white_balance)


def environment_from_array(radiance: np.ndarray, name: str = "custom", white_balance: bool = False) -> Environment:
    radiance = np.nan_to_num(np.asarray(radiance, dtype=np.float32), nan=0.0, posinf=65504.0, neginf=0.0)
    if radiance.ndim != 3 or radiance.shape[2] < 3 or radiance.shape[0] < 1 or radiance.shape[1] < 1:
        raise EnvironmentFileError(f"environment '{name}': expected an HxWx3 image, got shape {radiance.shape}")
    radiance = np.clip(radiance[:, :, :3], 0.0, 65504.0)
    if radiance.shape[1] > MAX_GPU_WIDTH:
        h = max(1, round(radiance.shape[0] * MAX_GPU_WIDTH / radiance.shape[1]))
        radiance = cv2.resize(radiance, (MAX_GPU_WIDTH, h), interpolation=cv2.INTER_AREA)
    if white_balance:
        radiance = white_balanced(radiance)
    return Environment(name, np.ascontiguousarray(radiance), sh9_irradiance(radiance))


def white_balanced(radiance: np.ndarray) -> np.ndarray:
    """Scale channels so the environment's mean colour is grey at the same luminance (the paper's
    white-light environments: no colour cast on the rendered fabric)."""
    mean = radiance.reshape(-1, 3).mean(axis=0)
    luminance = float(mean @ np.array([0.2126, 0.7152, 0.0722]))
    if luminance <= 0:
        return radiance
    return (radiance * (luminance / np.maximum(mean, 1e-8))).astype(np.float32)


def equirect_directions(height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit directions of texel centres (HxWx3) and their solid angles (HxW), as shaders/lib/equirect.glsl."""
    v = (np.arange(height) + 0.5) / height
    u = (np.arange(width) + 0.5) / width
    theta = v[:, None] * np.pi
    phi = (u[None, :] - 0.5) * 2 * np.pi
    d = np.stack([np.sin(theta) * np.sin(phi), np.cos(theta) * np.ones_like(phi),
                  -np.sin(theta) * np.cos(phi)], axis=-1)
    solid_angle = (2 * np.pi / width) * (np.pi / height) * np.sin(theta) * np.ones_like(phi)
    return d, solid_angle


def sh9_basis(d: np.ndarray) -> np.ndarray:
    """Real SH basis up to l = 2 in the order ibl.glsl evaluates it (..., 9)."""
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    return np.stack([
        0.282095 * np.ones_like(x),
        0.488603 * y, 0.488603 * z, 0.488603 * x,
        1.092548 * x * y, 1.092548 * y * z, 0.315392 * (3 * z * z - 1),
        1.092548 * x * z, 0.546274 * (x * x - y * y)], axis=-1)


_BAND = np.array([0, 1, 1, 1, 2, 2, 2, 2, 2])
_A_HAT_OVER_PI = np.array([1.0, 2.0 / 3.0, 0.25])[_BAND]          # cosine-lobe convolution / pi
_BASIS_CONSTANT = np.array([0.282095, 0.488603, 0.488603, 0.488603, 1.092548, 1.092548, 0.315392,
                            1.092548, 0.546274])


def sh9_irradiance(radiance: np.ndarray) -> np.ndarray:
    """Ramamoorthi & Hanrahan 2001: project radiance on SH9, convolve with the clamped cosine, divide by pi,
    and fold the basis constants so the shader evaluates a bare polynomial."""
    small = radiance
    if radiance.shape[1] > 256:
        small = cv2.resize(radiance, (256, max(1, radiance.shape[0] * 256 // radiance.shape[1])),
                           interpolation=cv2.INTER_AREA)
    d, dw = equirect_directions(*small.shape[:2])
    basis = sh9_basis(d)                                             # H, W, 9
    coeffs = np.einsum("hwk,hwc,hw->kc", basis, small.astype(np.float64), dw)   # L_lm, 9x3
    folded = coeffs * (_A_HAT_OVER_PI * _BASIS_CONSTANT)[:, None]
    return folded.astype(np.float32)


def eval_sh9_irradiance(sh: np.ndarray, n: np.ndarray) -> np.ndarray:
    """E(n)/pi for unit normals (..., 3), the numpy twin of getIBLRadianceLambertian."""
    x, y, z = n[..., 0], n[..., 1], n[..., 2]
    poly = np.stack([np.ones_like(x), y, z, x, x * y, y * z, 3 * z * z - 1, x * z, x * x - y * y], axis=-1)
    return np.maximum(poly @ sh, 0.0)


def uniform_environment(value: float = 1.0, size: tuple[int, int] = (64, 128)) -> Environment:
    return environment_from_array(np.full((*size, 3), value, np.float32), f"uniform_{value:g}")
