"""The exposure a photo gives a white diffuse surface (inference.flat_light), fitted where it can be.

--data TRAIN_SPLIT (a folder built by `fabricdiffusion synth`): PHOTO_WHITE, the constant used where the
garment is not known. For each texture pair, the ratio of its flat target's mean linear luminance to its crop's
is the gain that puts the crop in the flat render's light; PHOTO_WHITE is FLAT_WHITE over the median gain.

--photos PHOTO_SET (a folder with cases.json, such as the Cycles dev set): LIT_WHITE, the level at which the
garment's lit side (its LIT_PERCENTILE luminance in the photo, inside the garment mask) shows its fabric. For
each box, the gain it needs times the crop's mean over the garment's lit level is FLAT_WHITE / LIT_WHITE;
LIT_WHITE comes from the median, and again with each garment and each environment left out in turn (the
spread says how far the constant carries). The synthetic pairs cannot fit it: each of their crops is exposed
for its own centre, so a crop's level says nothing of the garment's.

    PYTHONPATH=. .venv/bin/python tests/benchmarks/photo_white_study.py --data TRAIN_SPLIT [--limit N]
    PYTHONPATH=. .venv/bin/python tests/benchmarks/photo_white_study.py --photos CYCLES_DEV

Prints the median, the geometric mean and the 10th-90th percentiles of the gains, and the constant they give.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from common.image_io import srgb_to_linear
from inference.flat_light import FLAT_WHITE, LUMINANCE, garment_lit_level


def mean_level(srgb: np.ndarray) -> float:
    return float((srgb_to_linear(np.asarray(srgb, np.float32)[..., :3]) @ LUMINANCE).mean())


def flat_over_crop(x: np.ndarray, x0: np.ndarray) -> float:
    """Mean linear luminance of the flat target over the crop's."""
    return mean_level(x0) / max(mean_level(x), 1e-6)


def summary(gains: np.ndarray) -> dict:
    return {"gain_median": round(float(np.median(gains)), 4),
            "gain_geometric_mean": round(float(np.exp(np.log(gains).mean())), 4),
            "gain_p10_p90": [round(float(v), 4) for v in np.percentile(gains, [10, 90])]}


def synthetic_pairs(data: str, limit) -> dict:
    from inference.synth.shards import iter_pairs
    gains = np.array([flat_over_crop(p.x, p.target["x0"]) for p in iter_pairs(data, limit=limit)
                      if "x0" in p.target])
    if not len(gains):
        raise SystemExit(f"{data}: no texture pairs")
    return {"pairs": int(len(gains)), **summary(gains),
            "photo_white": round(FLAT_WHITE / float(np.median(gains)), 4)}


def photo_set(data: str, limit) -> dict:
    from inference.evaluation.photo_cases import read_cases
    from inference.pipeline import load_photo
    from inference.region import Region, rectify
    from inference.segmentation import garment_mask
    cases = read_cases(data)[:limit] if limit else read_cases(data)
    masks, rows = {}, []
    for case in cases:
        r = case.record
        photo = load_photo(case.folder / r["photo"])
        if r["photo"] not in masks:
            masks[r["photo"]] = garment_mask(photo)
        crop = rectify(photo, Region.box(*case.box))
        flat = load_photo(case.folder / r["flat"])
        gain = mean_level(flat) / max(mean_level(crop), 1e-6)
        # FLAT_WHITE / LIT_WHITE for this box
        level = garment_lit_level(photo, masks[r["photo"]], crop)
        rows.append((r.get("garment", ""), r.get("env", ""), gain, gain * mean_level(crop) / level))
    if not rows:
        raise SystemExit(f"{data}: no cases")
    gains = np.array([row[2] for row in rows])
    ratios = np.array([row[3] for row in rows])

    def lit_white(keep) -> float:
        return round(FLAT_WHITE / float(np.median(ratios[keep])), 4)

    out = {"boxes": len(rows), **summary(gains), "lit_white": lit_white(np.ones(len(rows), bool)),
           "log_gain_spread": {"constant": round(float(np.log(gains).std()), 4),
                               "from_the_garment": round(float(np.log(ratios).std()), 4)}}
    for i, key in ((0, "garment"), (1, "env")):
        names = np.array([row[i] for row in rows])
        out[f"lit_white_without_each_{key}"] = {str(n): lit_white(names != n) for n in np.unique(names)}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    group = ap.add_mutually_exclusive_group(required=True)
    group.add_argument("--data", help="a synthetic split: fits PHOTO_WHITE")
    group.add_argument("--photos", help="a photo set with cases.json: fits LIT_WHITE")
    ap.add_argument("--limit", type=int)
    args = ap.parse_args()
    result = synthetic_pairs(args.data, args.limit) if args.data else photo_set(args.photos, args.limit)
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
