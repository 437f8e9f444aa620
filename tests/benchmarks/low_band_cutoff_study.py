"""A low-band model's correction kept to its smooth part after training (session-7 closing note, issue 5).

For each cutoff, the run's weights are scored by the evaluation harness with `low_band_cutoff` set in a
copy of its model card (the weights themselves are unchanged), next to the run as trained: how much of the
model's score came from rewriting the pattern's own scales rather than colour and shading.

    PYTHONPATH=. .venv/bin/python tests/benchmarks/low_band_cutoff_study.py --run out/runs/texture_lowband \
        --data out/data/texture_test --skip 128 --limit 176 --cutoffs 2,4,8
"""

from __future__ import annotations

import argparse
import json
import shutil
import tempfile
from pathlib import Path


def main() -> None:
    from inference.evaluation.harness import evaluate
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--run", required=True, help="a low-band training run (model_card.json + weights)")
    parser.add_argument("--data", required=True)
    parser.add_argument("--skip", type=int, default=0)
    parser.add_argument("--limit", type=int)
    parser.add_argument("--cutoffs", default="2,4,8")
    parser.add_argument("--guidance", type=float, default=1.0)
    args = parser.parse_args()
    run = Path(args.run)
    card = json.loads((run / "model_card.json").read_text())
    if card["model"].get("space") != "low_band":
        raise SystemExit(f"{run} is not a low-band model")
    print("| cutoff | SSIM ↑ | MS-SSIM ↑ | FLIP ↓ | wrap-seam |\n|---|---|---|---|---|")
    for cutoff in [0] + [int(v) for v in args.cutoffs.split(",") if v]:
        with tempfile.TemporaryDirectory() as tmp:
            shutil.copy(run / card["weights"], Path(tmp) / card["weights"])
            edited = {**card, "model": {**card["model"], "low_band_cutoff": cutoff}}
            (Path(tmp) / "model_card.json").write_text(json.dumps(edited))
            report = evaluate(args.data, ["compact"], [], limit=args.limit, skip=args.skip, with_ps=False,
                              options={"checkpoint": tmp, "steps": 20, "seed": 0, "guidance": args.guidance},
                              show_progress=False)
        mean = report.flatten[0].mean
        name = cutoff or f"as trained ({card['model'].get('low_band_cutoff', 0)})"
        print(f"| {name} | {mean('ssim'):.3f} | {mean('ms_ssim'):.3f} | {mean('flip'):.3f} | {mean('seam'):.3f} |",
              flush=True)


if __name__ == "__main__":
    main()
