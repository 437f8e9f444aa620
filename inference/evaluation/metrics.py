"""Image metrics the paper's tables can be computed with offline: SSIM and MS-SSIM (pytorch-msssim), FLIP
(NVIDIA flip-evaluator), the wrap-seam ratio, a normalised Portilla–Simoncelli statistics distance
(plenoptic), MSE, and a detail ratio (how much fine texture an output has against its reference: blurring
an output improves SSIM, MS-SSIM and FLIP alike, so a method must not win them by losing detail
unnoticed; docs/experiments.md). LPIPS, DISTS, FID, CLIP-score and TexTile need backbone
weights that cannot be had here and are not reported at all (never with a substitute backbone under their
names).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from ..tileability import align_cyclic, wrap_seam_ratio  # noqa: F401 (align_cyclic: used by the harness)

PS_SIZE = 128          # Portilla–Simoncelli statistics on a 128² luminance image: 3 scales, 4 orientations


def _tensor(images):
    """(N,)H,W(,C) float images → an (N, C, H, W) torch tensor."""
    import torch
    a = np.asarray(images, np.float32)
    if a.ndim == 2:
        a = a[None, :, :, None]
    elif a.ndim == 3:
        a = a[None]
    return torch.from_numpy(np.ascontiguousarray(a.transpose(0, 3, 1, 2)))


def ssim(a: np.ndarray, b: np.ndarray) -> float:
    from pytorch_msssim import ssim as _ssim
    return float(_ssim(_tensor(a), _tensor(b), data_range=1.0))


def ms_ssim(a: np.ndarray, b: np.ndarray) -> float:
    """MS-SSIM with the standard 5 scales; needs at least 161 px per side (the pairs are 256²)."""
    from pytorch_msssim import ms_ssim as _ms_ssim
    return float(_ms_ssim(_tensor(a), _tensor(b), data_range=1.0))


def flip(reference: np.ndarray, test: np.ndarray) -> float:
    """Mean LDR FLIP error (lower is better) of sRGB images in [0, 1]."""
    import flip_evaluator
    ref = np.ascontiguousarray(np.clip(reference, 0, 1).astype(np.float32))
    tst = np.ascontiguousarray(np.clip(test, 0, 1).astype(np.float32))
    if ref.ndim == 2:
        ref, tst = np.repeat(ref[:, :, None], 3, 2), np.repeat(tst[:, :, None], 3, 2)
    _, mean, _ = flip_evaluator.evaluate(ref, tst, "LDR", inputsRGB=True, applyMagma=False)
    return float(mean)


def mse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.mean((np.asarray(a, np.float64) - np.asarray(b, np.float64)) ** 2))


def seam_ratio(image: np.ndarray) -> float:
    return wrap_seam_ratio(image)


DETAIL_SIGMA = 2.0     # px: the detail is what a Gaussian blur of this width removes
DETAIL_FLOOR = 1 / 255  # contrast below 8-bit quantisation counts as none (a near-flat x0 gives no huge ratio)


def wrap_blur(image: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian blur of an (H, W) or (H, W, C) float image that wraps around, so a tile stays a tile."""
    import cv2
    if sigma <= 0:
        return image
    r = int(np.ceil(4 * sigma))             # covers OpenCV's kernel radius for float images
    padded = np.pad(image, ((r, r), (r, r)) + ((0, 0),) * (image.ndim - 2), mode="wrap")
    return np.ascontiguousarray(cv2.GaussianBlur(padded, (0, 0), sigma)[r:-r, r:-r])


def high_band(image: np.ndarray, sigma: float = DETAIL_SIGMA) -> float:
    """Standard deviation of the luminance minus its (wrap-around) Gaussian blur: the fine texture."""
    a = np.asarray(image, np.float32)
    if a.ndim == 3:
        a = a[:, :, 0] if a.shape[2] < 3 else a[:, :, :3] @ np.array([0.2126, 0.7152, 0.0722], np.float32)
    lum = np.ascontiguousarray(a)
    return float((lum - wrap_blur(lum, sigma)).std())


def detail_ratio(test: np.ndarray, reference: np.ndarray) -> float:
    """ln(high band of test / high band of reference), each floored at DETAIL_FLOOR: 0 = as much fine texture,
    -0.69 = half, +0.69 twice. Phase-blind, so it reads the same for an output at any shift of its tile."""
    return float(np.log(max(high_band(test), DETAIL_FLOOR) / max(high_band(reference), DETAIL_FLOOR)))


class PortillaSimoncelliDistance:
    """Texture-statistics distance: for each group of Portilla–Simoncelli statistics (pixel moments,
    auto-correlations, magnitude and cross-scale correlations, ...), the L2 distance relative to the
    reference's norm, averaged over groups so no group dominates by its units. 0 = same statistics."""

    def __init__(self, size: int = PS_SIZE):
        import plenoptic
        self.size = size
        self.model = plenoptic.models.PortillaSimoncelli((size, size), n_scales=3, n_orientations=4,
                                                          spatial_corr_width=7)

    def statistics(self, images: list[np.ndarray]) -> list[dict]:
        import cv2
        import torch
        grey = []
        for im in images:
            a = np.asarray(im, np.float32)
            if a.ndim == 3:
                a = a[:, :, :3] @ np.array([0.2126, 0.7152, 0.0722], np.float32)
            grey.append(cv2.resize(a, (self.size, self.size), interpolation=cv2.INTER_AREA))
        with torch.no_grad():
            x = torch.from_numpy(np.stack(grey)[:, None].astype(np.float32))
            rep = self.model(x)
            groups = self.model.convert_to_dict(rep)
        out = []
        for i in range(len(images)):
            out.append({k: torch.nan_to_num(v[i]).flatten().numpy().astype(np.float64) for k, v in groups.items()})
        return out

    @staticmethod
    def distance(stats: dict, reference: dict) -> float:
        values = []
        for key, ref in reference.items():
            norm = np.linalg.norm(ref)
            if norm < 1e-9:
                continue
            values.append(np.linalg.norm(stats[key] - ref) / norm)
        return float(np.mean(values)) if values else 0.0


# ---- colour -------------------------------------------------------------------------------------------

def _srgb_to_linear(c):
    c = np.asarray(c, np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _lab(rgb_srgb: np.ndarray) -> np.ndarray:
    px = np.clip(np.asarray(rgb_srgb, np.float32).reshape(1, -1, 3), 0, 1)
    return cv2.cvtColor(px, cv2.COLOR_RGB2Lab).reshape(-1, 3).astype(np.float64)


def mean_colour_delta_e(test: np.ndarray, reference: np.ndarray, match_exposure: bool = False) -> float:
    """CIE76 ΔE between the mean colours (means taken in linear light); match_exposure first scales the test's
    linear colour so its mean luminance equals the reference's (one exposure, no white balance)."""
    lum = np.array([0.2126, 0.7152, 0.0722])
    t = _srgb_to_linear(test[:, :, :3]).reshape(-1, 3).mean(axis=0)
    r = _srgb_to_linear(reference[:, :, :3]).reshape(-1, 3).mean(axis=0)
    if match_exposure and t @ lum > 1e-6:
        t = t * (r @ lum) / (t @ lum)
    enc = lambda c: np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(np.clip(c, 0, None), 1 / 2.4) - 0.055)
    a, b = _lab(np.clip(enc(t), 0, 1)[None, None]), _lab(np.clip(enc(r), 0, 1)[None, None])
    return float(np.linalg.norm(a - b))


# ---- normals ------------------------------------------------------------------------------------------

def _decode_normal(n: np.ndarray) -> np.ndarray:
    v = np.asarray(n, np.float64)[:, :, :3] * 2.0 - 1.0
    return v / np.maximum(np.linalg.norm(v, axis=2, keepdims=True), 1e-9)


def normal_scores(estimate: np.ndarray, truth: np.ndarray) -> dict:
    """Mean angular error (degrees), tilt-field correlation and RMS-tilt ratio of two encoded normal maps.

    The tilt field is (nx, ny) per pixel, mean removed; its correlation is sum(e·t) / sqrt(sum|e|² sum|t|²),
    1 for the same relief, 0 for a flat map or unrelated relief."""
    e, t = _decode_normal(estimate), _decode_normal(truth)
    angle = np.degrees(np.arccos(np.clip((e * t).sum(axis=2), -1.0, 1.0)))
    te = e[:, :, :2] - e[:, :, :2].reshape(-1, 2).mean(axis=0)
    tt = t[:, :, :2] - t[:, :, :2].reshape(-1, 2).mean(axis=0)
    ne, nt = float((te ** 2).sum()), float((tt ** 2).sum())
    corr = float((te * tt).sum() / math.sqrt(ne * nt)) if ne > 1e-12 and nt > 1e-12 else 0.0
    rms_ratio = math.sqrt(ne / nt) if nt > 1e-12 else float("nan")
    return {"normal_deg": float(angle.mean()), "tilt_corr": corr, "tilt_rms_ratio": rms_ratio}
