"""What the texture metrics can tell apart, and how the compact normaliser's sampler settings score.

1. Ceilings (`--ceilings`): on the test split, the true flat tile at a random cyclic shift (a perfect answer
   whose phase is unknown), the same blurred, and the tile's mean colour, scored against the tile itself:
   shows that unaligned pixel metrics rank the mean colour above the truth.
2. Blur sweep (`--blur-sweep 0,1,2,4`, with `--model RUN` for the compact outputs too): the analytic and
   compact outputs (20 steps, guidance 1), resized to the pair size as the harness does, blurred (wrapping
   around) by each sigma in pixels: shows whether a metric improves when an output loses detail it had.
3. Sampler grid (`--model RUN --grid start:guidance,...`): the compact normaliser sampled with each
   setting, with the periodic and analytic baselines on the same pairs, unaligned and aligned
   (tileability.align_cyclic). Run it on pairs the reported table does not use (`--skip 128`).

    PYTHONPATH=. .venv/bin/python tests/benchmarks/texture_metric_study.py --data out/data/texture_test --ceilings
    PYTHONPATH=. .venv/bin/python tests/benchmarks/texture_metric_study.py --data out/data/texture_test \\
        --model out/runs/texture_extent --pairs 128 --blur-sweep 0,1,2,4 --grid ''
    PYTHONPATH=. .venv/bin/python tests/benchmarks/texture_metric_study.py --data out/data/texture_test \\
        --model out/runs/texture_residual --skip 128 --pairs 48 --grid 1.0:1.5,0.2:1.0
"""

from __future__ import annotations

import argparse

import cv2
import numpy as np

from inference.compact.precision import bf16_is_native
from inference.evaluation import metrics
from inference.evaluation.harness import _flatten, _to_size
from inference.synth.shards import iter_pairs

COLUMNS = "SSIM MS-SSIM FLIP | aligned SSIM MS-SSIM FLIP | seam"


def scores(out: np.ndarray, x0: np.ndarray) -> list[float]:
    aligned = metrics.align_cyclic(out, x0)
    return [metrics.ssim(out, x0), metrics.ms_ssim(out, x0), metrics.flip(x0, out),
            metrics.ssim(aligned, x0), metrics.ms_ssim(aligned, x0), metrics.flip(x0, aligned),
            metrics.seam_ratio(out)]


def report(name: str, rows: list[list[float]]) -> None:
    m = np.mean(rows, axis=0)
    print(f"{name:<34} | {m[0]:.3f} {m[1]:.3f} {m[2]:.3f} | {m[3]:.3f} {m[4]:.3f} {m[5]:.3f} | {m[6]:.3f}",
          flush=True)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--data", required=True)
    parser.add_argument("--pairs", type=int, default=48)
    parser.add_argument("--skip", type=int, default=0, help="leave out the first N pairs")
    parser.add_argument("--ceilings", action="store_true")
    parser.add_argument("--model", help="a compact texture run folder or models folder")
    parser.add_argument("--grid", default="1.0:1.5,0.2:1.0", help="start:guidance settings ('' for none)")
    parser.add_argument("--blur-sweep", default="", help="comma list of blur sigmas in pixels")
    args = parser.parse_args()
    pairs = [(r.x.astype(np.float32), r.target["x0"].astype(np.float32))
             for i, r in enumerate(iter_pairs(args.data, limit=args.skip + args.pairs)) if i >= args.skip]
    print(f"{len(pairs)} pairs from {args.data} (first {args.skip} left out)\n{'':<34} | {COLUMNS}")
    if args.ceilings:
        rng = np.random.default_rng(0)
        shifted, blurred, mean = [], [], []
        for _, x0 in pairs:
            s = np.roll(x0, (int(rng.integers(x0.shape[0])), int(rng.integers(x0.shape[1]))), axis=(0, 1))
            shifted.append(scores(s, x0))
            blurred.append(scores(cv2.GaussianBlur(s, (0, 0), 8), x0))
            mean.append(scores(np.broadcast_to(x0.reshape(-1, 3).mean(axis=0), x0.shape).astype(np.float32), x0))
        report("true tile, random shift", shifted)
        report("true tile, random shift, blur 8px", blurred)
        report("true tile's mean colour", mean)
    if args.blur_sweep:
        sigmas = [float(v) for v in args.blur_sweep.split(",")]
        names = ["analytic"] + (["compact"] if args.model else [])
        ps = metrics.PortillaSimoncelliDistance()
        references = ps.statistics([x0 for _, x0 in pairs])
        print(f"{'':<34}   PS distance, log detail ratio (output's high band over x0's; 0 = as much detail)")
        for name in names:
            options = {"checkpoint": args.model, "steps": 20, "guidance": 1.0} if name == "compact" else {}
            outs = [_to_size(_flatten(name, x, "texture", options), x0.shape[0]) for x, x0 in pairs]
            for sigma in sigmas:
                blurred = [metrics.wrap_blur(out, sigma) for out in outs]
                report(f"{name}, blur {sigma:g}px", [scores(b, x0) for b, (_, x0) in zip(blurred, pairs)])
                d = np.mean([ps.distance(st, ref) for st, ref in zip(ps.statistics(blurred), references)])
                detail = np.mean([metrics.detail_ratio(b, x0) for b, (_, x0) in zip(blurred, pairs)])
                print(f"{'':<34}   {d:.3f}  {detail:+.3f}", flush=True)
    if args.model and args.grid:
        from inference.backends.compact import load_compact
        from inference.compact.sampling import sample
        model, _, card = load_compact("texture", args.model)
        print(f"compact model: {card['steps']} steps")
        for name in ("periodic", "analytic"):
            report(name, [scores(_to_size(_flatten(name, x, "texture", {}), x0.shape[0]), x0) for x, x0 in pairs])
        for setting in args.grid.split(","):
            start, guidance = (float(v) for v in setting.split(":"))
            rows = [scores(sample(model, x, samples=1, guidance=guidance, start=start, autocast=bf16_is_native("cpu"))[0], x0)
                    for x, x0 in pairs]
            report(f"compact start {start}, guidance {guidance}", rows)


if __name__ == "__main__":
    main()
