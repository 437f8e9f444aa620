"""How much of the texture metrics is the mean colour (session-6 closing note, issue 5).

On pairs [skip, skip + pairs) of a test split: identity, the analytic tile, the analytic tile with x0's
mean sRGB colour put in (an oracle), and with a mean shift regressed from crop statistics (least squares on
`--train-pairs` training pairs, shuffled). The flat render x0 is brighter than the photographed crop
(exposure and environment light vary per crop), and no method so far corrects for it.

    PYTHONPATH=. .venv/bin/python tests/benchmarks/colour_shift_study.py --train out/data/texture_train \
        --test out/data/texture_test --skip 128 --pairs 48
"""

from __future__ import annotations

import argparse
import itertools

import numpy as np


def features(crop: np.ndarray, tile: np.ndarray) -> np.ndarray:
    lum = crop.mean(axis=2)
    return np.array([*tile.reshape(-1, 3).mean(0), *crop.reshape(-1, 3).mean(0), lum.std(),
                     np.log(lum.mean() + 1e-3), *tile.reshape(-1, 3).std(0), 1.0])


def main() -> None:
    from inference.compact.analytic_base import analytic_base
    from inference.evaluation import metrics
    from inference.synth.shards import iter_pairs
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--train", required=True)
    parser.add_argument("--test", required=True)
    parser.add_argument("--train-pairs", type=int, default=800)
    parser.add_argument("--skip", type=int, default=128)
    parser.add_argument("--pairs", type=int, default=48)
    args = parser.parse_args()

    X, Y = [], []
    for r in iter_pairs(args.train, shuffle_seed=1, limit=args.train_pairs):
        tile = analytic_base(r.x, "texture", 256)
        X.append(features(r.x, tile))
        Y.append(r.target["x0"].reshape(-1, 3).mean(0) - tile.reshape(-1, 3).mean(0))
    X, Y = np.array(X), np.array(Y)
    W = np.linalg.solve(X.T @ X + 1e-3 * np.eye(X.shape[1]), X.T @ Y)
    r2 = 1 - ((X @ W - Y) ** 2).sum() / ((Y - Y.mean(0)) ** 2).sum()
    print(f"mean shift regressed on {len(X)} training pairs: R² {r2:.3f}, mean |shift| {np.abs(Y).mean():.3f}")

    scores: dict[str, list] = {}
    means = []
    for r in itertools.islice(iter_pairs(args.test), args.skip, args.skip + args.pairs):
        x0 = r.target["x0"]
        tile = analytic_base(r.x, "texture", 256)
        truth = x0.reshape(-1, 3).mean(0) - tile.reshape(-1, 3).mean(0)
        means.append([x0.mean(), r.x.mean(), tile.mean()])
        outputs = {"identity": r.x, "analytic": tile,
                   "analytic + x0's mean shift (oracle)": np.clip(tile + truth, 0, 1),
                   "analytic + regressed mean shift": np.clip(tile + features(r.x, tile) @ W, 0, 1)}
        for name, out in outputs.items():
            aligned = metrics.align_cyclic(out, x0)
            scores.setdefault(name, []).append([metrics.ssim(out, x0), metrics.ms_ssim(out, x0), metrics.flip(x0, out),
                                                metrics.ssim(aligned, x0), metrics.ms_ssim(aligned, x0),
                                                metrics.flip(x0, aligned)])
    print(f"\npairs {args.skip}-{args.skip + args.pairs} of {args.test}; mean sRGB of x0, the crop, the analytic "
          f"tile: " + ", ".join(f"{m:.3f}" for m in np.mean(means, 0)) + "\n")
    print("| output | SSIM ↑ | MS-SSIM ↑ | FLIP ↓ | aligned SSIM ↑ | aligned MS-SSIM ↑ | aligned FLIP ↓ |")
    print("|---|---|---|---|---|---|---|")
    for name, v in scores.items():
        print(f"| {name} | " + " | ".join(f"{m:.3f}" for m in np.mean(v, 0)) + " |")


if __name__ == "__main__":
    main()
