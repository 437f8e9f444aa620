"""Normal maps of the PBR estimators on a synthetic split's flat targets, per material family: mean angular
error, tilt-field correlation and RMS tilt over the truth's (evaluation.metrics.normal_scores), with albedo and
roughness MSE, so that an estimator that wins on the whole split is seen where it wins.

    PYTHONPATH=. .venv/bin/python tests/benchmarks/pbr_normal_study.py --data out/data/delight_test \\
        --estimators "flat prior,analytic,compact" [--checkpoint RUN] [--limit 512]

A family is the procedural generator's name (stockinette, twill, ...) or, for the scanned materials, the set
they come from. Families whose truth has no relief (RMS tilt under 0.02) report no correlation.
"""

from __future__ import annotations

import argparse
import math
from collections import defaultdict

import numpy as np

from inference.evaluation import metrics
from inference.evaluation.harness import _estimate_pbr, _to_size
from inference.synth.shards import iter_pairs

FLAT_RMS = 0.02


def family(target_meta: dict) -> str:
    material = target_meta.get("material") or {}
    return str(material.get("family") or target_meta.get("material_source") or "unknown")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", required=True)
    ap.add_argument("--estimators", default="flat prior,analytic,compact")
    ap.add_argument("--checkpoint", default=None, help="a run or models folder for the compact estimator")
    ap.add_argument("--limit", type=int, default=512, help="pairs read (targets are one per scene)")
    args = ap.parse_args()
    names = [n.strip() for n in args.estimators.split(",") if n.strip()]
    options = {"checkpoint": args.checkpoint} if args.checkpoint else {}
    rows: dict = defaultdict(lambda: defaultdict(list))     # rows[(family, name)][metric] -> values
    seen = set()
    for record in iter_pairs(args.data, limit=args.limit):
        if record.meta["target"] in seen:
            continue
        seen.add(record.meta["target"])
        truth = record.target
        size = truth["x0"].shape[0]
        fam = family(record.target_meta)
        t = metrics._decode_normal(truth["normal"])[:, :, :2]
        has_relief = float(np.sqrt(((t - t.reshape(-1, 2).mean(0)) ** 2).sum(axis=2).mean())) >= FLAT_RMS
        for name in names:
            maps = _estimate_pbr(name, truth["x0"], options)
            n = metrics.normal_scores(_to_size(np.asarray(maps.normal, np.float32), size), truth["normal"])
            for key in (fam, "all"):
                r = rows[(key, name)]
                r["normal_deg"].append(n["normal_deg"])
                if has_relief:
                    r["tilt_corr"].append(n["tilt_corr"])
                    r["tilt_rms_ratio"].append(n["tilt_rms_ratio"])
                r["albedo_mse"].append(metrics.mse(_to_size(np.asarray(maps.albedo, np.float32), size),
                                                   truth["albedo"]))
                r["roughness_mse"].append(metrics.mse(_to_size(np.asarray(maps.roughness, np.float32), size),
                                                      truth["roughness"]))
    mean = lambda v: f"{np.mean(v):.3g}" if v else "–"
    print(f"{len(seen)} targets from {args.data}\n")
    print("| family | estimator | targets | normal error ° | tilt corr (relief only) | RMS tilt / truth | "
          "albedo MSE | roughness MSE |")
    print("|---|---|---|---|---|---|---|---|")
    families = sorted({k[0] for k in rows if k[0] != "all"}) + ["all"]
    for fam in families:
        for name in names:
            r = rows[(fam, name)]
            ratio = [v for v in r["tilt_rms_ratio"] if math.isfinite(v)]
            print(f"| {fam} | {name} | {len(r['normal_deg'])} | {mean(r['normal_deg'])} | {mean(r['tilt_corr'])} | "
                  f"{mean(ratio)} | {mean(r['albedo_mse'])} | {mean(r['roughness_mse'])} |")


if __name__ == "__main__":
    main()
