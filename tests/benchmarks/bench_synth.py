"""Synthetic-pair throughput and disk use (issue goal: >= 30 pairs/s at 256² with 2 workers).

Builds texture (and print) pairs into a temporary folder with 1 and then 2 workers in the same run, and
prints pairs/s (whole command, start-up included, and steady state from the timings of the shards after
each worker's first), the 2-worker over 1-worker ratio, and the disk used per 10k pairs; with --passes, also
2 workers without them in the same run, and the rate with them over the rate without. A worker's start-up
(imports, GL context, the first use of each environment and garment) is a few seconds, so the whole-command
rate approaches the steady one as the build grows (--pairs 2048, or a real 8000-pair build).

    PYTHONPATH=. .venv/bin/python tests/benchmarks/bench_synth.py [--pairs 512] [--kind texture] [--passes albedo tiles]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from inference.synth.builder import build
from inference.synth.pair_renderer import CROP_PASSES, PairConfig


def run(kind: str, pairs: int, workers: int, per_shard: int, passes: tuple[str, ...] = ()) -> dict:
    config = PairConfig(crop_passes=passes) if kind == "texture" else None
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        index = build(Path(tmp) / "data", pairs, kind=kind, split="train", workers=workers, seed=123,
                      pairs_per_shard=per_shard, config=config, show_progress=False, contact_sheet=False)
        wall = time.perf_counter() - t0
        shards = [index["shards"][k] for k in sorted(index["shards"])]
        made = sum(s["pairs"] for s in shards)
        size = sum(s["bytes"] for s in shards)
        # Steady state: the shards after each worker's first (workers take shards in order, and a worker's
        # first shard also loads the environments and garments it meets), over the workers' shard time.
        later = shards[workers:] or shards
        steady_seconds = sum(s["seconds"] for s in later) / workers
        return {"kind": kind, "workers": workers, "pairs": made, "wall_s": wall, "rate_wall": made / wall,
                "rate_steady": sum(s["pairs"] for s in later) / steady_seconds,
                "mb_per_10k": size / made * 10_000 / 1e6}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--pairs", type=int, default=512)
    parser.add_argument("--kind", choices=("texture", "print", "both"), default="both")
    parser.add_argument("--pairs-per-shard", type=int, default=64)
    parser.add_argument("--passes", nargs="*", default=[], choices=CROP_PASSES,
                        help="the renderer's passes stored beside each texture crop (synth --passes)")
    args = parser.parse_args()
    kinds = ("texture", "print") if args.kind == "both" else (args.kind,)
    print("| kind | workers | pairs | wall s | pairs/s (wall) | pairs/s (steady) | MB per 10k pairs |")
    print("|---|---|---|---|---|---|---|")
    for kind in kinds:
        rows = [run(kind, args.pairs, w, args.pairs_per_shard, tuple(args.passes)) for w in (1, 2)]
        for r in rows:
            print(f"| {r['kind']} | {r['workers']} | {r['pairs']} | {r['wall_s']:.1f} | {r['rate_wall']:.1f} | "
                  f"{r['rate_steady']:.1f} | {r['mb_per_10k']:.0f} |")
        print(f"| {kind} | 2 vs 1 | | | {rows[1]['rate_wall'] / rows[0]['rate_wall']:.2f}x | "
              f"{rows[1]['rate_steady'] / rows[0]['rate_steady']:.2f}x | |")
        if args.passes and kind == "texture":         # what the passes cost, against no passes in the same run
            bare = run(kind, args.pairs, 2, args.pairs_per_shard)
            print(f"| {kind}, no passes | 2 | {bare['pairs']} | {bare['wall_s']:.1f} | {bare['rate_wall']:.1f} | "
                  f"{bare['rate_steady']:.1f} | {bare['mb_per_10k']:.0f} |")
            print(f"| {kind}, passes vs none | 2 | | | {rows[1]['rate_wall'] / bare['rate_wall']:.2f}x | "
                  f"{rows[1]['rate_steady'] / bare['rate_steady']:.2f}x | |")


if __name__ == "__main__":
    main()
