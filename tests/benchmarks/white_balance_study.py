"""Does white balance from the whole photo bring a crop's colour closer to its flat ground truth? For each box of
a photo set with flats (the Cycles dev set), the mean-colour ΔE after exposure matching between the crop,
corrected by an illuminant estimate, and its flat: no correction; grey-world, grey-edge and max-RGB on the
garment mask of the photo; and, given the HDRIs (--hdri), the oracle: the environment's own mean colour.

    PYTHONPATH=. .venv/bin/python tests/benchmarks/white_balance_study.py --data CYCLES_DEV [--hdri HDRI_DIR]

CYCLES_DEV is the folder of the Blender Cycles dev set and HDRI_DIR a folder holding its environments (neither
ships with the repository).
"""

from __future__ import annotations

import argparse
import collections
import json
from pathlib import Path

import cv2
import numpy as np

from common.image_io import linear_to_srgb, read_image, srgb_to_linear
from inference.evaluation.metrics import mean_colour_delta_e
from inference.segmentation import garment_mask

LUMINANCE = np.array([0.2126, 0.7152, 0.0722], np.float32)


def environment_colour(path: Path) -> np.ndarray:
    """Mean radiance of an equirectangular map over the sphere (inference.white_balance.environment_colour)."""
    from inference.white_balance import environment_colour as mean_over_sphere
    return mean_over_sphere(read_image(path))


def estimates(linear_photo: np.ndarray, mask: np.ndarray) -> dict:
    """Illuminant colour estimates (linear RGB, any scale) from the garment's pixels."""
    grey_edge = [sum(float(np.abs(cv2.Sobel(linear_photo[..., k], cv2.CV_32F, dx, 1 - dx))[mask].mean())
                     for dx in (0, 1)) for k in range(3)]
    grey_world = linear_photo[mask].mean(axis=0)
    return {"grey-world": grey_world, "grey-world, half strength": np.sqrt(grey_world / grey_world.mean()),
            "grey-edge": np.asarray(grey_edge), "max-RGB (99th percentile)": np.percentile(linear_photo[mask], 99, axis=0)}


def corrected(crop_srgb: np.ndarray, illuminant) -> np.ndarray:
    gain = np.asarray(illuminant, np.float32)
    gain = gain / max(float(gain @ LUMINANCE), 1e-9)             # a colour change, not an exposure change
    return linear_to_srgb(srgb_to_linear(crop_srgb) / np.maximum(gain, 1e-6))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", required=True, help="a photo set with cases.json and flats (cycles_dev)")
    ap.add_argument("--hdri", help="folder (searched recursively) holding each case's environment, for the oracle")
    args = ap.parse_args()
    root = Path(args.data)
    cases = json.loads((root / "cases.json").read_text())
    environments = {}
    if args.hdri:
        for c in cases:
            if c["env"] not in environments:
                found = sorted(Path(args.hdri).rglob(f"{c['env']}*"))
                if found:
                    environments[c["env"]] = environment_colour(found[0])
    masks, scores = {}, collections.defaultdict(lambda: collections.defaultdict(list))
    for c in cases:
        photo = np.asarray(read_image(root / c["photo"]), np.float32)[..., :3]
        if c["photo"] not in masks:
            masks[c["photo"]] = garment_mask(photo)
        crop = np.asarray(read_image(root / c["crop"]), np.float32)[..., :3]
        flat = np.asarray(read_image(root / c["flat"]), np.float32)[..., :3]
        methods = {"none": (1.0, 1.0, 1.0), **estimates(srgb_to_linear(photo), masks[c["photo"]])}
        if c["env"] in environments:
            methods["oracle: the environment's mean colour"] = environments[c["env"]]
        for name, illuminant in methods.items():
            scores[name][c["material"]].append(mean_colour_delta_e(corrected(crop, illuminant), flat,
                                                                   match_exposure=True))
    materials = sorted({c["material"] for c in cases})
    print("| white balance | " + " | ".join(materials) + " | all |")
    print("|---" * (len(materials) + 2) + "|")
    for name, per in scores.items():
        every = [v for m in materials for v in per[m]]
        print(f"| {name} | " + " | ".join(f"{np.mean(per[m]):.2f}" for m in materials) + f" | {np.mean(every):.2f} |")


if __name__ == "__main__":
    main()
