"""How well an image repeats: the wrap-seam ratio and Moisan's periodic-plus-smooth decomposition.

Used by the procedural-textile tests, the analytic backend (to report a confidence and to find the lattice
without the cross-shaped spectrum leak of the image border), the evaluation harness, and the texture
normaliser's training (targets rolled to the crop's phase).
"""

from __future__ import annotations

import numpy as np


def _grey(image: np.ndarray) -> np.ndarray:
    a = np.asarray(image, np.float64)
    return a.mean(axis=2) if a.ndim == 3 else a


def wrap_seam_ratio(image: np.ndarray) -> float:
    """Mean absolute difference across the wrap-around edges over the mean interior neighbour difference.

    About 1.0 for an image that tiles (its seam looks like any other pair of neighbouring pixels); a random
    photo crop gives 2-3. Computed on all channels.
    """
    a = np.asarray(image, np.float64)
    if a.ndim == 2:
        a = a[:, :, None]
    if a.shape[0] < 3 or a.shape[1] < 3:
        raise ValueError(f"wrap_seam_ratio needs at least 3x3 pixels, got {a.shape[:2]}")
    interior = np.concatenate([np.abs(np.diff(a, axis=0)).ravel(), np.abs(np.diff(a, axis=1)).ravel()])
    seam = np.concatenate([np.abs(a[0] - a[-1]).ravel(), np.abs(a[:, 0] - a[:, -1]).ravel()])
    denominator = interior.mean()
    if denominator < 1e-12:                       # a flat image tiles perfectly
        return 1.0 if seam.mean() < 1e-12 else float("inf")
    return float(seam.mean() / denominator)


def periodic_smooth(image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Moisan (2011): image = periodic + smooth, where smooth carries the border discontinuity.

    The periodic component has no cross in its spectrum, so lattice peaks stand out; the smooth
    component's energy measures how badly the image fails to tile. Works per channel.
    """
    a = np.asarray(image, np.float64)
    squeeze = a.ndim == 2
    if squeeze:
        a = a[:, :, None]
    h, w = a.shape[:2]
    v = np.zeros_like(a)
    v[0] += a[-1] - a[0]
    v[-1] += a[0] - a[-1]
    v[:, 0] += a[:, -1] - a[:, 0]
    v[:, -1] += a[:, 0] - a[:, -1]
    q = np.arange(h)[:, None]
    r = np.arange(w)[None, :]
    denominator = 2 * np.cos(2 * np.pi * q / h) + 2 * np.cos(2 * np.pi * r / w) - 4
    denominator[0, 0] = 1.0
    v_hat = np.fft.fft2(v, axes=(0, 1))
    s_hat = v_hat / denominator[:, :, None]
    s_hat[0, 0] = 0.0
    smooth = np.real(np.fft.ifft2(s_hat, axes=(0, 1)))
    periodic = a - smooth
    if squeeze:
        return periodic[:, :, 0], smooth[:, :, 0]
    return periodic, smooth


def smooth_energy(image: np.ndarray) -> float:
    """Energy of the smooth component relative to the image's variance: 0 for a perfectly periodic image."""
    a = _grey(image)
    _, smooth = periodic_smooth(a)
    variance = a.var()
    return float((smooth ** 2).mean() / variance) if variance > 1e-12 else 0.0


def align_cyclic(image: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """The image rolled (wrap-around) by the shift that best matches the reference: the peak of the
    cross-correlation of their zero-mean luminances, by FFT.

    A tileable texture has no canonical origin: the flat ground truth starts where the material's texture
    starts, while a flattened crop starts wherever the crop did on the garment. Compared pixel by pixel
    without this, a perfect result scores as a random shift of itself, and the flat mean colour scores higher
    than the true tile at a random shift, so the unaligned scores cannot rank textures; both are reported.
    """
    a, b = np.asarray(image, np.float32), np.asarray(reference, np.float32)
    if a.shape[:2] != b.shape[:2]:
        raise ValueError(f"align_cyclic needs images of one size, got {a.shape[:2]} and {b.shape[:2]}")
    luma = np.array([0.2126, 0.7152, 0.0722], np.float32)
    ya = a[:, :, :3] @ luma if a.ndim == 3 else a
    yb = b[:, :, :3] @ luma if b.ndim == 3 else b
    ya, yb = ya - ya.mean(), yb - yb.mean()
    corr = np.fft.irfft2(np.fft.rfft2(yb) * np.conj(np.fft.rfft2(ya)), s=ya.shape)
    dy, dx = np.unravel_index(int(np.argmax(corr)), corr.shape)
    return np.roll(a, (int(dy), int(dx)), axis=(0, 1))
