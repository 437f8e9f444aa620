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


def level_sizes(width: int, height: int) -> list[tuple[int, int]]:
    """GL's mip level sizes below the base: each side halved and floored, down to 1x1."""
    sizes = []
    w, h = width, height
    while w > 1 or h > 1:
        w, h = max(1, w // 2), max(1, h // 2)
        sizes.append((w, h))
    return sizes


def _axis(n: int, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For an axis of n samples resampled to m: the indices of the kept frequencies in numpy's FFT order,
    their weights (the taper) and the phase that moves the samples to the coarse texel centres."""
    freqs = np.fft.fftfreq(n) * n                       # integer frequencies, cycles per tile
    nyquist = m / 2.0
    keep = np.abs(freqs) < nyquist if m < n else np.ones(n, bool)
    index = np.nonzero(keep)[0]
    f = freqs[index]
    start = (1.0 - TAPER) * nyquist
    weight = np.where(np.abs(f) <= start, 1.0,
                      0.5 * (1 + np.cos(np.pi * np.clip((np.abs(f) - start) / max(TAPER * nyquist, 1e-9), 0, 1))))
    if m >= n:
        weight = np.ones_like(f)
    # The fine texel j sits at u = (j + 0.5) / n, the coarse texel i at (i + 0.5) / m: a shift of
    # 0.5 / m - 0.5 / n of the tile.
    shift = 0.5 / m - 0.5 / n
    phase = np.exp(2j * np.pi * f * shift)
    return index, (weight * phase).astype(np.complex64), f


def _resample(spectrum: np.ndarray, n_y: int, n_x: int, m_y: int, m_x: int) -> np.ndarray:
    iy, wy, fy = _axis(n_y, m_y)
    ix, wx, fx = _axis(n_x, m_x)
    sub = spectrum[np.ix_(iy, ix)] * wy[:, None, None] * wx[None, :, None]
    out = np.zeros((m_y, m_x, spectrum.shape[2]), np.complex64)
    out[np.ix_(fy.astype(int) % m_y, fx.astype(int) % m_x)] = sub
    return fft.ifft2(out, axes=(0, 1), workers=-1).real * np.float32(m_y * m_x / (n_y * n_x))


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
    spectrum = fft.fft2(a, axes=(0, 1), workers=-1)
    levels = []
    for m_x, m_y in level_sizes(w, h):
        level = _resample(spectrum, h, w, m_y, m_x)
        if srgb:
            level[..., :3] = _linear_to_srgb(level[..., :3])
        levels.append(np.round(np.clip(level, 0.0, 1.0) * 255).astype(np.uint8))
    return levels
