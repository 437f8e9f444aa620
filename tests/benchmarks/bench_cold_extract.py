"""Benchmark: a cold `fabricdiffusion extract` on the bundled sample against `python -c "import torch, cv2"`,
both as fresh processes, alternated in the same run (these machines are noisy); the goal is a ratio <= 1.3.

    PYTHONPATH=. .venv/bin/python tests/benchmarks/bench_cold_extract.py [--runs 5] [--garment]

Prints each run's wall times, the medians and their ratio, and the last run's --timings line (where the time
went, stage by stage). --garment also measures the tile size from the bundled tee's 3D silhouette.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PHOTO = ROOT / "assets" / "photos" / "sample_tee_check.png"


def wall(cmd: list[str]) -> tuple[float, str]:
    t = time.perf_counter()
    out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=True).stdout
    return time.perf_counter() - t, out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--garment", action="store_true")
    args = parser.parse_args()
    box = ",".join(str(int(v)) for v in json.loads(PHOTO.with_suffix(".json").read_text())["crop_box_xywh"])
    baseline_cmd = [sys.executable, "-c", "import torch, cv2"]
    with tempfile.TemporaryDirectory() as tmp:
        extract_cmd = [sys.executable, "-m", "app.cli", "extract", str(PHOTO), "--box", box, "--timings",
                       "-o", str(Path(tmp) / "out")]
        if args.garment:
            extract_cmd += ["--garment", str(ROOT / "assets" / "garments" / "gpg_tee" / "tee_sim.obj")]
        wall(baseline_cmd)                                  # page cache warm for both
        wall(extract_cmd)
        base, ext, last = [], [], ""
        for k in range(args.runs):
            b, _ = wall(baseline_cmd)
            e, out = wall(extract_cmd)
            base.append(b)
            ext.append(e)
            last = out
            print(f"run {k + 1}: import torch, cv2 {b:.2f} s   extract {e:.2f} s   ratio {e / b:.2f}")
    mb, me = statistics.median(base), statistics.median(ext)
    print(f"median: import torch, cv2 {mb:.2f} s, extract {me:.2f} s: ratio {me / mb:.2f} (goal <= 1.3)")
    print(next((line for line in last.splitlines() if line.startswith("timings")), ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
