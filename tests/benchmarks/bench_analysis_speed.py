"""Speed of the analytic backend's extraction (3 samples, quilting, PBR) at 256², the analytic PBR estimate and
the GrabCut garment mask, each as a ratio to a baseline measured
in the same run on the same image (a 5x5 Gaussian blur of it), because these machines are noisy: the ratio
moves far less than the seconds do. Best of 5 runs each.

    PYTHONPATH=. .venv/bin/python tests/benchmarks/bench_analysis_speed.py
"""

from __future__ import annotations

import time
from pathlib import Path

import cv2
import numpy as np

from inference.pbr_analytic import estimate_pbr
from inference.segmentation import garment_mask
from common.image_io import read_image

ROOT = Path(__file__).resolve().parents[2]


def best(fn, rounds: int = 5) -> float:
    fn()
    times = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    rng = np.random.default_rng(0)
    for size in (256, 1024):
        tex = rng.random((size, size, 3)).astype(np.float32)
        base = best(lambda: cv2.GaussianBlur(tex, (5, 5), 0))
        t = best(lambda: estimate_pbr(tex))
        print(f"estimate_pbr {size}^2: {t * 1000:.1f} ms = {t / base:.0f}x a 5x5 blur ({base * 1000:.2f} ms)")
    from inference.backends.analytic import AnalyticBackend
    crop = read_image(ROOT / "assets" / "photos" / "sample_tee_check.png")[620:876, 460:716, :3]
    base = best(lambda: cv2.GaussianBlur(crop, (5, 5), 0))

    def extract_and_pbr():
        candidates, _ = AnalyticBackend().flatten(crop, kind="texture", samples=3, seed=0, steps=20, guidance=1.5)
        estimate_pbr(candidates[0])
    t = best(extract_and_pbr, rounds=3)
    print(f"analytic extract (3 samples) + PBR at 256²: {t:.3f} s = {t / base:.0f}x a 5x5 blur ({base * 1000:.2f} ms)")

    from inference.extraction import ExtractOptions
    from inference.pipeline import estimate_pbr as auto_pbr, get_backend
    options = ExtractOptions()                     # the defaults: auto delighting and auto PBR (the shipped models)
    backend = get_backend(options)

    def default_extract_and_pbr():
        candidates, _ = backend.flatten(crop, kind="texture", samples=3, seed=0, steps=20, guidance=1.5)
        auto_pbr(candidates[0], options)
    t = best(default_extract_and_pbr, rounds=3)
    print(f"the same with the defaults ({backend.delighting} delighting, auto PBR): {t:.3f} s = {t / base:.0f}x "
          f"a 5x5 blur")
    photo = read_image(ROOT / "assets" / "photos" / "sample_tee_check.png")[:, :, :3]
    base = best(lambda: cv2.GaussianBlur(photo, (5, 5), 0))
    t = best(lambda: garment_mask(photo), rounds=3)
    print(f"garment_mask {photo.shape[1]}x{photo.shape[0]}: {t:.3f} s = {t / base:.0f}x a 5x5 blur "
          f"({base * 1000:.2f} ms)")


if __name__ == "__main__":
    main()
