"""Mipmaps of a repeating texture, band-limited on the torus.

The GPU's own mipmaps (glGenerateMipmap) average 2x2 texels. A box's response is far from zero above the
coarser level's Nyquist frequency, so a fine periodic pattern (a knit's stitches, a rib's wales, 3-10 texels
each) leaves aliases in the levels where it is too fine to show: slow light and dark bands, which the viewport
shows as moiré on a garment seen whole. A tile repeats, so each level can instead be the tile resampled to that
level's size by its Fourier series, with everything above the level's Nyquist frequency taken out (a raised
cosine over the top quarter of the band keeps the ringing of an ideal cut small). The texel centres of every
level land where GL samples them (texel i of a level with w texels at u = (i + 0.5) / w).

Colour is filtered in linear light when the texture is sRGB, as the GPU filters sRGB textures; alpha (the
roughness or metallic the materials carry there) and normal maps are filtered as stored.
"""

from __future__ import annotations

import numpy as np
from scipy import fft

TAPER = 0.25          # of the band: the raised-cosine roll-off below each level's Nyquist frequency


MAX_SIDE = 1024      # larger textures keep the GPU's mipmaps: their transform would stall a frame

_codes = np.arange(256) / 255.0
SRGB_DECODE = np.where(_codes <= 0.04045, _codes / 12.92, ((_codes + 0.055) / 1.055) ** 2.4).astype(np.float32)


def _linear_to_srgb(c: np.ndarray) -> np.ndarray:
    c = np.clip(c, 0.0, 1.0)
    return np.where(c <= 0.0031308, c * 12.92, 1.055 * np.power(c, 1 / 2.4) - 0.055)


# Linear light in steps of 1/65535 → the sRGB code: finer than a code's width anywhere on the curve (the
# darkest code spans 20 steps), so it rounds as the formula does but for values within a step of a boundary.
SRGB_ENCODE = np.round(_linear_to_srgb(np.arange(65536) / 65535.0) * 255).astype(np.uint8)


def _to_u8(level: np.ndarray, srgb: bool) -> np.ndarray:
    """A level in [0, 1] (linear light in the colour channels when srgb) → uint8 texels as stored."""
    out = np.round(np.clip(level, 0.0, 1.0) * 255).astype(np.uint8)
    if srgb:
        codes = (np.clip(level[..., :3], 0.0, 1.0) * 65535 + 0.5).astype(np.uint16)
        out[..., :3] = SRGB_ENCODE[codes]
    return out


def level_sizes(width: int, height: int) -> list[tuple[int, int]]:
    """GL's mip level sizes below the base: each side halved and floored, down to 1x1."""
    sizes = []
    w, h = width, height
    while w > 1 or h > 1:
        w, h = max(1, w // 2), max(1, h // 2)
        sizes.append((w, h))
    return sizes


def _taper(f: np.ndarray, m: int, n: int) -> np.ndarray:
    """The raised-cosine weights of the integer frequencies f kept when n samples become m."""
    if m >= n:
        return np.ones(f.shape)
    nyquist = m / 2.0
    start = (1.0 - TAPER) * nyquist
    return np.where(np.abs(f) <= start, 1.0,
                    0.5 * (1 + np.cos(np.pi * np.clip((np.abs(f) - start) / max(TAPER * nyquist, 1e-9), 0, 1))))


def _shift(f: np.ndarray, m: int, n: int) -> np.ndarray:
    """The phase that moves samples to the coarse texel centres: the fine texel j sits at u = (j + 0.5) / n,
    the coarse texel i at (i + 0.5) / m, a shift of 0.5 / m - 0.5 / n of the tile."""
    return np.exp(2j * np.pi * f * (0.5 / m - 0.5 / n))


def _kept(n: int, m: int) -> int:
    """How many non-negative frequencies of an axis of n samples stay below the Nyquist frequency of m."""
    return n // 2 + 1 if m >= n else (m - 1) // 2 + 1


def _resample(spectrum: np.ndarray, n_y: int, n_x: int, m_y: int, m_x: int) -> np.ndarray:
    """spectrum: rfft2 of an n_y x n_x x C image (the x axis holds frequencies 0 .. n_x // 2) → the image
    resampled to m_y x m_x, with the frequencies at or above the coarse Nyquist frequency taken out."""
    ky, kx = _kept(n_y, m_y), _kept(n_x, m_x)
    if m_y >= n_y:
        rows = np.arange(n_y)
        fy = np.fft.fftfreq(n_y) * n_y
    else:                                               # frequencies 0 .. ky-1 and -(ky-1) .. -1
        rows = np.r_[0:ky, n_y - ky + 1:n_y]
        fy = np.r_[0:ky, -ky + 1:0].astype(np.float64)
    fx = np.arange(kx, dtype=np.float64)
    wy = (_taper(fy, m_y, n_y) * _shift(fy, m_y, n_y)).astype(np.complex64)
    wx = (_taper(fx, m_x, n_x) * _shift(fx, m_x, n_x)).astype(np.complex64)
    sub = spectrum[rows, :kx] * wy[:, None, None] * wx[None, :, None]
    out = np.zeros((m_y, m_x // 2 + 1, spectrum.shape[2]), np.complex64)
    out[fy.astype(int) % m_y, :kx] = sub
    level = fft.irfft2(out, s=(m_y, m_x), axes=(0, 1), workers=-1)
    return level * np.float32(m_y * m_x / (n_y * n_x))


def mip_levels(texels: np.ndarray, srgb: bool) -> list[np.ndarray]:
    """The levels below the base of a repeating texture (H x W x C uint8, as uploaded) → uint8 arrays of GL's
    level sizes, each band-limited to its own Nyquist frequency."""
    texels = np.asarray(texels, np.uint8)
    if texels.ndim == 2:
        texels = texels[:, :, None]
    h, w = texels.shape[:2]
    a = texels.astype(np.float32) / 255.0
    if srgb:
        a[..., :3] = SRGB_DECODE[texels[..., :3]]
    spectrum = fft.rfft2(a, axes=(0, 1), workers=-1)
    levels = []
    for m_x, m_y in level_sizes(w, h):
        levels.append(_to_u8(_resample(spectrum, h, w, m_y, m_x), srgb))
    return levels
