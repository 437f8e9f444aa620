"""What bounds the at-extent score on a photo set (such as the Cycles dev set): each row replaces one thing the
crop gets wrong with the truth and scores it the way `fabricdiffusion eval` scores a method (SSIM / MS-SSIM /
FLIP at extent after the best phase, ΔE after exposure matching).

- identity: the crop itself as one tile over the box (the floor every method is measured against);
- identity, foreshortening undone: the crop stretched by 1 / `foreshortening` along whichever image axis
  scores better (an oracle twice over: the amount comes from the case, the axis from the truth);
- the truth at the photo's sampling: the flat tile reduced to `tile_px` pixels and enlarged again, i.e. all
  that the photo's resolution loses (a method that undid everything else would score this);
- the truth in the crop's colour: the flat tile scaled per channel to the crop's mean linear colour, i.e. what
  the light's colour and level alone cost when the structure is perfect;
- the truth in the crop's geometry: the truth frame resampled by a smooth optical flow (DIS, blurred by
  FLOW_SIGMA_PX) from the crop's frame to it, i.e. what the crop's local displacements (folds, the UV's
  stretch across the box) cost against the truth's straight repeat after the one best shift the score allows;
- the crop against the truth in its geometry: what is left once those displacements are matched (shading,
  colour, relief lit another way).

    PYTHONPATH=. .venv/bin/python tests/benchmarks/dev_bounds_study.py --data CYCLES_DEV
"""

from __future__ import annotations

import argparse
from collections import defaultdict

import cv2
import numpy as np

from common.image_io import linear_to_srgb, srgb_to_linear
from inference.evaluation import metrics
from inference.evaluation import photo_cases as cases_
from inference.pipeline import load_photo
from inference.region import Region, rectify

ROWS = ("identity", "identity, foreshortening undone", "truth at the photo's sampling", "truth in the crop's colour",
        "truth in the crop's geometry", "crop against the truth in its geometry")
FLOW_SIGMA_PX = 6.0          # the flow is blurred this much: displacements, not the pattern's own detail


def _grey_u8(image: np.ndarray) -> np.ndarray:
    g = image[..., :3].mean(axis=2)
    lo, hi = np.percentile(g, (1, 99))
    return np.clip((g - lo) / max(hi - lo, 1e-6) * 255, 0, 255).astype(np.uint8)


def in_geometry_of(frame: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """reference resampled so that it lies as frame does (a smooth DIS flow from frame to reference)."""
    flow = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM).calc(_grey_u8(frame), _grey_u8(reference), None)
    flow = cv2.GaussianBlur(flow, (0, 0), FLOW_SIGMA_PX).astype(np.float32)
    ys, xs = np.mgrid[0:frame.shape[0], 0:frame.shape[1]].astype(np.float32)
    return cv2.remap(reference, xs + flow[..., 0], ys + flow[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)


def scores(out: np.ndarray, reference: np.ndarray) -> tuple[float, float, float, float]:
    return (metrics.ssim(out, reference), metrics.ms_ssim(out, reference), metrics.flip(reference, out),
            metrics.mean_colour_delta_e(out, reference, match_exposure=True))


def case_rows(case: cases_.PhotoCase, photo: np.ndarray, flat: np.ndarray) -> dict:
    reference = cases_.truth_frame(case, flat)
    crop = rectify(photo, Region.box(*case.box), max_side=1024)
    identity = cases_.output_frame(crop, (1.0, 1.0), reference)
    out = {ROWS[0]: scores(identity, reference)}
    f = float(case.record.get("foreshortening", 1.0))
    stretched = [scores(cases_.output_frame(crop, fr, reference), reference) for fr in ((1 / f, 1.0), (1.0, 1 / f))]
    out[ROWS[1]] = max([out[ROWS[0]]] + stretched, key=lambda s: s[0])
    tile_px = case.record["tile_px"]
    n = max(4, int(round(float(tile_px if np.isscalar(tile_px) else tile_px[0]))))
    h, w = flat.shape[:2]
    sampled = cv2.resize(cv2.resize(flat, (n, n), interpolation=cv2.INTER_AREA), (w, h), interpolation=cv2.INTER_LINEAR)
    out[ROWS[2]] = scores(cases_.truth_frame(case, sampled), reference)
    gain = srgb_to_linear(crop).reshape(-1, 3).mean(0) / np.maximum(srgb_to_linear(flat).reshape(-1, 3).mean(0), 1e-6)
    coloured = np.clip(linear_to_srgb(np.clip(srgb_to_linear(flat) * gain, 0, 1)), 0, 1).astype(np.float32)
    out[ROWS[3]] = scores(cases_.truth_frame(case, coloured), reference)
    warped = in_geometry_of(identity, reference)
    out[ROWS[4]] = scores(warped, reference)
    out[ROWS[5]] = scores(identity, warped)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", required=True, help="a photo set: a folder with cases.json")
    ap.add_argument("--limit", type=int, default=None)
    args = ap.parse_args()
    cases = cases_.read_cases(args.data)[:args.limit]
    table: dict = defaultdict(lambda: defaultdict(list))
    photos, flats = {}, {}
    for case in cases:
        p = case.path("photo")
        if p not in photos:
            photos = {p: load_photo(p)}
        if case.material not in flats:
            flats[case.material] = cases_._read_rgb(case.path("flat"))
        for row, s in case_rows(case, photos[p], flats[case.material]).items():
            table[case.material][row].append(s)
            table["all"][row].append(s)
    print(f"{len(cases)} boxes from {args.data}; SSIM / MS-SSIM / FLIP at extent, ΔE after exposure matching\n")
    materials = sorted(m for m in table if m != "all") + ["all"]
    print("| material | " + " | ".join(ROWS) + " |")
    print("|---|" + "---|" * len(ROWS))
    for m in materials:
        cells = []
        for row in ROWS:
            v = np.mean(table[m][row], axis=0)
            cells.append(f"{v[0]:.3f} / {v[1]:.3f} / {v[2]:.3f}, {v[3]:.1f}")
        print(f"| {m} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
