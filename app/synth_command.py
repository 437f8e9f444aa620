"""`fabricdiffusion synth`: build (or continue building) a folder of synthetic training pairs."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(sub) -> None:
    p = sub.add_parser("synth", help="render synthetic (crop, flat texture) or (crop, print) training pairs",
                       description="Render the paper's synthetic pairs into tar shards with an index. "
                                   "Re-running the same command continues where it stopped.")
    p.add_argument("--out", required=True, help="output folder (one folder per kind and split)")
    p.add_argument("--pairs", type=int, required=True, help="number of pairs wanted in the folder")
    p.add_argument("--kind", choices=("texture", "print"), default="texture")
    p.add_argument("--split", choices=("train", "test"), default="train",
                   help="which garments, materials and lights to use (inference/synth/splits.json)")
    p.add_argument("--workers", type=int, default=2, help="parallel worker processes, one GL context each")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--data-root", help="data root with the layout splits.json names (default: the bundled assets/synth_data)")
    p.add_argument("--pairs-per-shard", type=int, default=64)
    p.add_argument("--crops-per-scene", type=int, default=4,
                   help="pairs drawn from one garment/fabric/light set-up (texture pairs)")
    p.add_argument("--passes", nargs="*", default=[], choices=("albedo", "tiles"),
                   help="per-pixel passes stored beside each texture crop, in its frame: 'albedo' (the shader's "
                        "base colour), what `fabricdiffusion train delight` learns from; 'tiles' (the tile "
                        "coordinates it sampled, modulo one tile)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from inference.synth.builder import build
    from inference.synth.pair_renderer import PairConfig

    index = build(args.out, args.pairs, kind=args.kind, split=args.split, workers=args.workers, seed=args.seed,
                  data_root=args.data_root, pairs_per_shard=args.pairs_per_shard,
                  config=PairConfig(crops_per_scene=args.crops_per_scene,
                                    crop_passes=tuple(args.passes)))
    total = sum(s["pairs"] for s in index["shards"].values())
    size = sum(s["bytes"] for s in index["shards"].values())
    print(f"{total} {args.kind} pairs ({args.split}) in {Path(args.out)}: {len(index['shards'])} shards, "
          f"{size / 1e6:.1f} MB; contact sheet: {Path(args.out) / 'contact_sheet.png'}")
    return 0
