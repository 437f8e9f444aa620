"""What each part of flattening would buy if it were perfect, on synthetic test pairs with their passes.

Each pair's crop is replaced by what a perfect step would give, then scored as `fabricdiffusion eval
--at-tile-extent` scores a texture (SSIM / MS-SSIM / FLIP after the best cyclic shift, detail ratio), through
the crop as it is (identity) and the analytic backend:

- `rectified`: the crop resampled so that its tile coordinates (tiles pass) are affine in the pixel: folds
  and perspective undone, the crop's overall scale, turn and shear kept (a rectification network's ceiling);
- `mean colour`: the crop given the flat target's mean linear colour (exposure and white balance known);
- `relit`: the crop's log-luminance shading relative to the flat target in its frame divided out, its mean
  level kept (the ceiling of delighting towards the flat target; that network, trained, is at commit
  b6aa909 on main);
- `relit, mean colour`: both;
- `flat in crop`: the flat target itself in the crop's frame (inference.synth.flat_in_crop).

    PYTHONPATH=. .venv/bin/python tests/benchmarks/flattening_oracle_study.py --data DIR --limit 64

DIR is a test split built with `fabricdiffusion synth --split test --passes tiles`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np
from scipy.fft import dctn, idctn
from scipy.interpolate import griddata

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from common.image_io import linear_to_srgb, srgb_to_linear  # noqa: E402
from inference.delighting import divide_shading, luminance  # noqa: E402
from inference.evaluation import metrics  # noqa: E402
from inference.evaluation.harness import _flatten_with_extent, at_extent_image  # noqa: E402
from inference.synth.flat_in_crop import MAX_STEP, flat_in_crop  # noqa: E402
from inference.synth.shards import iter_pairs  # noqa: E402

ORACLES = ("crop", "rectified", "mean colour", "relit", "relit, mean colour", "flat in crop")


def _wrapped(d):
    return (d + 0.5) % 1.0 - 0.5


def _integrate(gx: np.ndarray, gy: np.ndarray) -> np.ndarray:
    """The least-squares field whose forward differences are (gx, gy): a DCT Poisson solve (Neumann)."""
    h, w = gx.shape
    div = np.zeros((h, w))
    div[:, 1:] += gx[:, :-1]
    div[:, :-1] -= gx[:, :-1]
    div[1:, :] += gy[:-1, :]
    div[:-1, :] -= gy[:-1, :]
    ky = 2 * np.cos(np.pi * np.arange(h) / h) - 2
    kx = 2 * np.cos(np.pi * np.arange(w) / w) - 2
    denominator = ky[:, None] + kx[None, :]
    denominator[0, 0] = 1.0
    spectrum = dctn(div, type=2, norm="ortho") / denominator
    spectrum[0, 0] = 0.0
    return idctn(spectrum, type=2, norm="ortho")


def unwrapped_tile_coordinates(tiles: np.ndarray) -> np.ndarray:
    """The tiles pass (modulo one tile, 8-bit) → continuous tile coordinates up to a constant, by integrating
    its wrapped, smoothed gradients."""
    out = []
    for c in range(2):
        f = tiles[..., c].astype(np.float64)
        gx, gy = np.zeros_like(f), np.zeros_like(f)
        gx[:, :-1] = _wrapped(np.diff(f, axis=1))
        gy[:-1, :] = _wrapped(np.diff(f, axis=0))
        for g in (gx, gy):
            bad = np.abs(g) > MAX_STEP
            g[bad] = np.median(g[~bad]) if (~bad).any() else 0.0
        gx = cv2.GaussianBlur(cv2.medianBlur(gx.astype(np.float32), 5).astype(np.float64), (0, 0), 2)
        gy = cv2.GaussianBlur(cv2.medianBlur(gy.astype(np.float32), 5).astype(np.float64), (0, 0), 2)
        gx[:, -1], gy[-1, :] = 0.0, 0.0
        out.append(_integrate(gx, gy))
    return np.dstack(out)


def rectified(image: np.ndarray, tiles: np.ndarray) -> np.ndarray:
    """The image resampled so that its tile coordinates become their best affine fit in the pixel."""
    t = unwrapped_tile_coordinates(tiles)
    n_y, n_x = t.shape[:2]
    yy, xx = np.mgrid[0:n_y, 0:n_x] + 0.5
    a = np.c_[xx.ravel(), yy.ravel(), np.ones(xx.size)]
    coefficients = np.linalg.lstsq(a, t.reshape(-1, 2), rcond=None)[0]
    wanted = a @ coefficients
    step = 2
    known = t[::step, ::step].reshape(-1, 2)
    map_x = griddata(known, xx[::step, ::step].ravel(), wanted, method="linear").reshape(n_y, n_x) - 0.5
    map_y = griddata(known, yy[::step, ::step].ravel(), wanted, method="linear").reshape(n_y, n_x) - 0.5
    outside = ~np.isfinite(map_x) | ~np.isfinite(map_y)
    map_x[outside], map_y[outside] = xx[outside] - 0.5, yy[outside] - 0.5
    return np.clip(cv2.remap(image, map_x.astype(np.float32), map_y.astype(np.float32), cv2.INTER_CUBIC,
                             borderMode=cv2.BORDER_REFLECT), 0, 1)


def with_mean_colour(image: np.ndarray, reference: np.ndarray) -> np.ndarray:
    lin = srgb_to_linear(image)
    gain = srgb_to_linear(reference).reshape(-1, 3).mean(0) / np.maximum(lin.reshape(-1, 3).mean(0), 1e-4)
    return np.clip(linear_to_srgb(np.clip(lin * gain, 0, 1)), 0, 1).astype(np.float32)


def relit(crop: np.ndarray, flat: np.ndarray) -> np.ndarray:
    log_ratio = np.log(luminance(srgb_to_linear(crop)) + 1e-3) - np.log(luminance(srgb_to_linear(flat)) + 1e-3)
    return divide_shading(crop, (log_ratio - log_ratio.mean()).astype(np.float32))


def oracle_inputs(record) -> dict[str, np.ndarray]:
    x, tiles = record.x, record.passes["tiles"]
    flat, _ = flat_in_crop(record.target["x0"], tiles)
    flat = np.clip(flat, 0, 1)
    lit = relit(x, flat)
    return {"crop": x, "rectified": rectified(x, tiles), "mean colour": with_mean_colour(x, flat),
            "relit": lit, "relit, mean colour": with_mean_colour(lit, flat), "flat in crop": flat}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", required=True, help="a test split built with `synth --passes tiles`")
    p.add_argument("--limit", type=int, default=64)
    p.add_argument("--backends", default="identity,analytic")
    args = p.parse_args()
    backends = args.backends.split(",")
    scores = {(b, o): [] for b in backends for o in ORACLES}
    for record in iter_pairs(args.data, limit=args.limit):
        if "tiles" not in record.passes:
            raise SystemExit(f"{args.data}: the pairs have no tiles pass (build with `synth --passes tiles`)")
        reference = record.target["x0"]
        for oracle, image in oracle_inputs(record).items():
            for backend in backends:
                tile, fraction = _flatten_with_extent(backend, image.astype(np.float32), "texture", {})
                out = at_extent_image(tile, fraction, reference.shape[0])
                aligned = metrics.align_cyclic(out, reference)
                scores[(backend, oracle)].append((metrics.ssim(aligned, reference),
                                                  metrics.ms_ssim(aligned, reference),
                                                  metrics.flip(reference, aligned),
                                                  metrics.detail_ratio(out, reference)))
    print(f"{args.limit} pairs of {args.data}; SSIM / MS-SSIM / FLIP at extent after the best shift, detail")
    print("| input | " + " | ".join(backends) + " |")
    print("|---|" + "---|" * len(backends))
    for oracle in ORACLES:
        cells = []
        for backend in backends:
            m = np.mean(scores[(backend, oracle)], axis=0)
            cells.append(f"{m[0]:.3f} / {m[1]:.3f} / {m[2]:.3f}, {m[3]:+.2f}")
        print(f"| {oracle} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
