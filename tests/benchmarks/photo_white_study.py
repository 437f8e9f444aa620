"""The exposure a photo gives a white diffuse surface (inference.flat_light.PHOTO_WHITE), fitted on synthetic
pairs: for each texture pair, the ratio of its flat target's mean linear luminance to its crop's is the gain
that puts the crop in the flat render's light; PHOTO_WHITE is FLAT_WHITE over the median gain. Prints the
median, the geometric mean and the 10th-90th percentiles over the pairs, and the PHOTO_WHITE they give.

    PYTHONPATH=. .venv/bin/python tests/benchmarks/photo_white_study.py --data TRAIN_SPLIT [--limit N]

TRAIN_SPLIT is a folder built by `fabricdiffusion synth` (the training split: the constant is fitted there
and scored on the test split and the Cycles dev set).
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from common.image_io import srgb_to_linear
from inference.flat_light import FLAT_WHITE
from inference.synth.shards import iter_pairs

LUMINANCE = np.array([0.2126, 0.7152, 0.0722], np.float32)


def flat_over_crop(x: np.ndarray, x0: np.ndarray) -> float:
    """Mean linear luminance of the flat target over the crop's."""
    crop = float((srgb_to_linear(x[..., :3]) @ LUMINANCE).mean())
    flat = float((srgb_to_linear(x0[..., :3]) @ LUMINANCE).mean())
    return flat / max(crop, 1e-6)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", required=True)
    ap.add_argument("--limit", type=int)
    args = ap.parse_args()
    gains = np.array([flat_over_crop(p.x, p.target["x0"]) for p in iter_pairs(args.data, limit=args.limit)
                      if "x0" in p.target])
    if not len(gains):
        raise SystemExit(f"{args.data}: no texture pairs")
    median = float(np.median(gains))
    print(json.dumps({"pairs": int(len(gains)), "gain_median": round(median, 4),
                      "gain_geometric_mean": round(float(np.exp(np.log(gains).mean())), 4),
                      "gain_p10_p90": [round(float(v), 4) for v in np.percentile(gains, [10, 90])],
                      "photo_white": round(FLAT_WHITE / median, 4)}, indent=1))


if __name__ == "__main__":
    main()
