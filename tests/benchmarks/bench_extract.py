"""Extraction timings (issue goals: analytic extract + PBR at 256² <= 0.5 s; PBR at 1024² <= 0.5 s;
compact texture sample at 256², 20 guided steps <= 1.5 s on the 2-core CPU).

Each timing is the best of a few runs; a trivial baseline (reading the crop and resizing it, what `identity`
costs) is measured in the same run and printed as a ratio, since these machines are noisy.

    PYTHONPATH=. .venv/bin/python tests/benchmarks/bench_extract.py [--models assets/models]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[2]
PHOTO = ROOT / "assets" / "photos" / "sample_tee_check.png"


def best_of(fn, runs: int = 5) -> float:
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--models", help="compact models folder (default assets/models)")
    args = parser.parse_args()
    from inference.backends.analytic import AnalyticBackend
    from inference.extraction import CancelToken, ExtractOptions, no_progress
    from inference.pbr_analytic import estimate_pbr
    from common.image_io import read_image, to_rgb

    photo = to_rgb(read_image(PHOTO))
    crop256 = cv2.resize(photo[620:882, 460:722], (256, 256), interpolation=cv2.INTER_AREA)
    tile1024 = np.tile(crop256, (4, 4, 1))
    backend = AnalyticBackend()

    def analytic_extract():
        out, _ = backend.flatten(crop256, kind="texture", samples=3, seed=0, steps=20, guidance=1.5,
                                 progress=no_progress, cancel=CancelToken())
        estimate_pbr(out[0])

    rows = [("baseline: resize a 262² crop to 256²",
             best_of(lambda: cv2.resize(photo[620:882, 460:722], (256, 256), interpolation=cv2.INTER_AREA)), None)]
    rows.append(("analytic extract (3 candidates) + PBR, 256²", best_of(analytic_extract), 0.5))
    rows.append(("analytic PBR, 1024²", best_of(lambda: estimate_pbr(tile1024), 3), 0.5))
    from inference.backends.compact import CompactBackend, estimate_pbr_compact, load_compact
    compact = CompactBackend(args.models, device="cpu")
    try:                                # each compact model is measured when it is installed
        load_compact("texture", compact.folder, "cpu")
        rows.append(("compact texture, 1 sample, 20 guided steps, 256²", best_of(lambda: compact.flatten(
            crop256, kind="texture", samples=1, seed=0, steps=20, guidance=1.5, progress=no_progress,
            cancel=CancelToken()), 3), 1.5))
        from inference.compact.denoiser import ConditionalDenoiser
        shared = ConditionalDenoiser.condition_share
        ConditionalDenoiser.condition_share = lambda self, c: None      # the first convolution reads c every step
        try:
            rows.append(("  the same, the condition's share recomputed every step (the earlier way)",
                         best_of(lambda: compact.flatten(crop256, kind="texture", samples=1, seed=0, steps=20,
                                                         guidance=1.5, progress=no_progress,
                                                         cancel=CancelToken()), 3), None))
        finally:
            ConditionalDenoiser.condition_share = shared
        rows.append(("compact texture, 3 samples batched, per sample", best_of(lambda: compact.flatten(
            crop256, kind="texture", samples=3, seed=0, steps=20, guidance=1.5, progress=no_progress,
            cancel=CancelToken()), 2) / 3, 1.5))
    except Exception as exc:
        print(f"(compact texture model not measured: {exc})")
    opts = ExtractOptions(backend="compact", checkpoint=args.models)
    if estimate_pbr_compact(crop256, opts) is not None:
        rows.append(("compact PBR, 256²", best_of(lambda: estimate_pbr_compact(crop256, opts), 5), 0.5))
        rows.append(("compact PBR, 1024²", best_of(lambda: estimate_pbr_compact(tile1024, opts), 3), 0.5))
    else:
        print("(compact PBR estimator not measured: no weights installed)")
    base = rows[0][1]
    print("| step | seconds | goal | × baseline |")
    print("|---|---|---|---|")
    for name, seconds, goal in rows:
        print(f"| {name} | {seconds:.3f} | {'≤ %.1f' % goal if goal else ''} | {seconds / base:.0f} |")


if __name__ == "__main__":
    main()
