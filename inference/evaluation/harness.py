"""`fabricdiffusion eval`: the paper's tables, offline, on a held-out split built by `fabricdiffusion synth`.

Texture (or print) flattening: each backend flattens the crop x; its first candidate, resized to the pair
size, is compared with the flat ground truth x0 (prints: the print composited on black, the form the
diffusion models output). `identity` is the crop itself: the floor every method must beat; `periodic` (its
periodic component) and `mean-colour` are baselines too.
Textures are scored twice: as they come, and rolled (wrap-around) to the phase that best matches x0
(tileability.align_cyclic). A tile has no origin, so unaligned pixel metrics score a perfect result as a
random shift of itself and rank the flat mean colour above it; the aligned ones do not. Prints from pairs
that record their target-to-crop map are also scored against the print warped to where the crop shows it
("in-frame", print_registration.py): neither the analytic backend nor the compact model rectifies a print.
With at_extent (`eval --at-tile-extent`), each texture is instead shown at the extent its backend says its
tile covers in the crop (details["tile_fraction"]; the baselines span the crop): resized to that fraction of
the pair size and repeated over the frame, as the app tiles it on the garment. x0 is one tile and the crop
about one tile wide, so this compares like with like; resizing every output to the pair size instead
magnifies a tile of a few lattice cells (the analytic tile: a median 0.49 of the crop on the first 128 test
pairs) about twice, which blurs it, and blur is what unaligned pixel metrics reward. The wrap-seam ratio is
always the tile's own. The detail ratio (metrics.detail_ratio: ln of the output's fine-texture contrast
over x0's, 0 = as much) goes beside them, because blurring the analytic or compact output improves all three
pixel metrics (docs/experiments.md). At the tile's extent the frame is cut
from the repeats and need not wrap, so its wrap-around blur sees that one seam too (a slight upward bias).
PBR: each estimator gets the flat ground truth x0 (as the paper evaluates its PBR stage) and its maps are
compared with the true albedo, normal and roughness (normals also by angular error and tilt-field
correlation, metrics.normal_scores, which a flat map cannot win). `flat prior` (albedo = x0, flat normal,
roughness 0.708) is the floor there; `auto` is what extraction ships (each map from its winning estimator).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from ..extraction import CancelToken, ExtractOptions, no_progress
from ..print_registration import AFFINE_KEY, print_in_crop_frame
from ..synth.shards import ProgressLine, iter_pairs, read_index
from . import metrics

TEXTURE_METRICS = ("ssim", "ms_ssim", "flip", "seam", "detail", "ps", "seconds")
ALIGNED_METRICS = ("ssim_aligned", "ms_ssim_aligned", "flip_aligned")    # textures: after the best cyclic shift
IN_FRAME_METRICS = ("ssim_in_frame", "ms_ssim_in_frame", "flip_in_frame")   # prints: against the print in frame
PBR_MAPS = ("albedo", "normal", "roughness")


@dataclass
class BackendScores:
    name: str
    values: dict[str, list[float]] = field(default_factory=dict)

    def add(self, key: str, value: float) -> None:
        self.values.setdefault(key, []).append(float(value))

    def mean(self, key: str) -> float:
        v = self.values.get(key)
        return float(np.mean(v)) if v else float("nan")

    def std(self, key: str) -> float:
        v = self.values.get(key)
        return float(np.std(v)) if v else float("nan")


@dataclass
class EvaluationReport:
    data: str
    kind: str
    pairs: int
    flatten: list[BackendScores]
    pbr: list[BackendScores]
    at_extent: bool = False          # textures shown at their tile's extent in the crop, not resized to the pair

    def markdown(self) -> str:
        shown = (" Each texture is shown at the extent its tile covers in the crop (--at-tile-extent)."
                 if self.at_extent else "")
        lines = [f"Evaluated on {self.pairs} {self.kind} pairs from `{self.data}` (mean, std in brackets).{shown}",
                 ""]
        seam = self.kind == "texture"
        framed = not seam and any("ssim_in_frame" in s.values for s in self.flatten)
        head = ["method", "SSIM ↑", "MS-SSIM ↑", "FLIP ↓"] + \
               (["aligned SSIM ↑", "aligned MS-SSIM ↑", "aligned FLIP ↓", "wrap-seam ratio (→1)", "detail (→0)"]
                if seam else []) + \
               (["in-frame SSIM ↑", "in-frame MS-SSIM ↑", "in-frame FLIP ↓"] if framed else []) + \
               ["PS distance ↓", "s / sample"]
        lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for s in self.flatten:
            keys = ["ssim", "ms_ssim", "flip"] + ([*ALIGNED_METRICS, "seam", "detail"] if seam else []) + \
                   (list(IN_FRAME_METRICS) if framed else []) + ["ps", "seconds"]
            cells = [s.name] + [_cell(s, k) for k in keys]
            lines.append("| " + " | ".join(cells) + " |")
        if self.pbr:
            lines += ["", "PBR maps from the flat ground truth (MSE ↓ / SSIM ↑):", ""]
            head = ["estimator"] + [f"{m} MSE" for m in PBR_MAPS] + [f"{m} SSIM" for m in PBR_MAPS] + \
                   ["normal error °", "tilt corr ↑", "s / sample"]
            lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
            for s in self.pbr:
                cells = [s.name] + [_cell(s, f"{m}_mse", 4) for m in PBR_MAPS] + \
                        [_cell(s, f"{m}_ssim") for m in PBR_MAPS] + \
                        [_cell(s, "normal_deg", 1), _cell(s, "tilt_corr", 2), _cell(s, "seconds")]
                lines.append("| " + " | ".join(cells) + " |")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        def table(rows):
            return {s.name: {k: {"mean": s.mean(k), "std": s.std(k), "n": len(v)} for k, v in s.values.items()}
                    for s in rows}
        return {"data": self.data, "kind": self.kind, "pairs": self.pairs, "at_tile_extent": self.at_extent,
                "flatten": table(self.flatten),
                "pbr": table(self.pbr)}


def _cell(s: BackendScores, key: str, digits: int = 3) -> str:
    if key not in s.values:
        return "–"
    return f"{s.mean(key):.{digits}f} ({s.std(key):.{digits}f})"


def _to_size(image: np.ndarray, size: int, periodic: bool = True) -> np.ndarray:
    """Outputs to the pair size. Tiles are resized with wrap-around filtering so resizing adds no seam."""
    h, w = image.shape[:2]
    if (h, w) == (size, size):
        return image.astype(np.float32)
    if periodic:
        from ..lattice import resize_periodic
        return np.clip(resize_periodic(image, (size, size)), 0, 1)
    interp = cv2.INTER_AREA if max(h, w) > size else cv2.INTER_CUBIC
    return np.clip(cv2.resize(image.astype(np.float32), (size, size), interpolation=interp), 0, 1)


BASELINES = ("identity", "periodic", "mean-colour")


def at_extent_image(tile: np.ndarray, fraction, size: int) -> np.ndarray:
    """size x size: a texture tile covering fraction (fx, fy) of the crop, shown over a frame that spans the
    crop: resized (periodically) to fraction of size and repeated from the frame's origin."""
    fx, fy = (float(f) for f in fraction)
    th, tw = max(4, int(round(size * fy))), max(4, int(round(size * fx)))
    from ..lattice import resize_periodic
    t = np.clip(resize_periodic(tile.astype(np.float32), (th, tw)), 0, 1)
    reps = (-(-size // th), -(-size // tw), 1)
    return np.ascontiguousarray(np.tile(t, reps)[:size, :size], dtype=np.float32)


def _flatten(name: str, x: np.ndarray, kind: str, options: dict) -> np.ndarray:
    return _flatten_with_extent(name, x, kind, options)[0]


def _flatten_with_extent(name: str, x: np.ndarray, kind: str, options: dict) -> tuple[np.ndarray, tuple]:
    """A backend's first candidate, or a baseline: the crop itself, its periodic component (the base the
    compact normaliser's residual starts from) or its mean colour everywhere (what phase-blind pixel
    metrics favour)."""
    whole = (1.0, 1.0)
    if name == "identity":
        return x, whole
    if name == "periodic":
        from ..tileability import periodic_smooth
        return np.clip(periodic_smooth(x)[0], 0.0, 1.0).astype(np.float32), whole
    if name == "mean-colour":
        return np.broadcast_to(x.reshape(-1, x.shape[-1]).mean(axis=0), x.shape).astype(np.float32), whole
    from ..pipeline import get_backend
    backend_name, _, delighting = name.partition(":")          # 'analytic:learned': with that delighting
    opts = ExtractOptions(backend=backend_name, kind=kind, samples=1, delighting=delighting or "analytic",
                          **options)
    backend = get_backend(opts)
    candidates, details = backend.flatten(x, kind=kind, samples=1, seed=opts.seed, steps=opts.steps,
                                          guidance=opts.guidance, progress=no_progress, cancel=CancelToken())
    return candidates[0], tuple(details.get("tile_fraction") or whole)


def _estimate_pbr(name: str, flat: np.ndarray, options: dict):
    from ..extraction import PBRMaps
    if name == "flat prior":
        h, w = flat.shape[:2]
        return PBRMaps(flat, np.tile(np.array([0.5, 0.5, 1.0], np.float32), (h, w, 1)),
                       np.full((h, w), 0.708, np.float32), np.zeros((h, w), np.float32))
    if name == "analytic":
        from ..pbr_analytic import estimate_pbr
        return estimate_pbr(flat)
    if name == "auto":
        from ..pipeline import estimate_pbr
        return estimate_pbr(flat, ExtractOptions(**options))
    if name == "compact":
        from ..backends.compact import estimate_pbr_compact
        maps = estimate_pbr_compact(flat, ExtractOptions(backend="compact", **options))
        if maps is None:
            raise ValueError("the compact PBR estimator has no weights installed")
        return maps
    raise ValueError(f"unknown PBR estimator '{name}'")


def evaluate(data: str | Path, backends=("identity", "analytic"), pbr_estimators=("flat prior", "analytic"),
             limit: int | None = None, with_ps: bool = True, options: dict | None = None,
             show_progress: bool = True, skip: int = 0, at_extent: bool = False) -> EvaluationReport:
    """Pairs [skip, limit) of the split (all of them by default); at_extent: textures at their tile's extent
    (see the module docstring)."""
    index = read_index(data)
    if index is None:
        raise ValueError(f"{data}: no index.json (build a test split with `fabricdiffusion synth --split test`)")
    if index.get("split") != "test":
        print(f"warning: {data} is a '{index.get('split')}' split; scores on it do not measure generalisation")
    kind = index["kind"]
    total = sum(s["pairs"] for s in index["shards"].values())
    total = min(total, limit) if limit else total
    skip = max(0, int(skip))
    if skip >= total:
        raise ValueError(f"--skip {skip} leaves no pairs of the {total} selected")
    options = dict(options or {})
    flatten = [BackendScores(b) for b in backends]
    pbr = [BackendScores(p) for p in pbr_estimators] if kind == "texture" else []
    ps = metrics.PortillaSimoncelliDistance() if with_ps else None
    progress = ProgressLine("eval", total - skip) if show_progress else None
    done = 0
    seen_targets: set[str] = set()
    for i, record in enumerate(iter_pairs(data, limit=total)):
        if i < skip:
            continue
        reference = record.target["x0"] if kind == "texture" else record.target["print_on_black"]
        size = reference.shape[0]
        outputs = []
        for scores in flatten:
            t = time.perf_counter()
            result, fraction = _flatten_with_extent(scores.name, record.x, kind, options)
            out = _to_size(result, size, periodic=kind == "texture")
            scores.add("seconds", time.perf_counter() - t)
            if kind == "texture":
                scores.add("seam", metrics.seam_ratio(out))
                if at_extent:
                    out = at_extent_image(result, fraction, size)
            scores.add("ssim", metrics.ssim(out, reference))
            scores.add("ms_ssim", metrics.ms_ssim(out, reference))
            scores.add("flip", metrics.flip(reference, out))
            if kind == "texture":
                aligned = metrics.align_cyclic(out, reference)
                scores.add("detail", metrics.detail_ratio(out, reference))
                scores.add("ssim_aligned", metrics.ssim(aligned, reference))
                scores.add("ms_ssim_aligned", metrics.ms_ssim(aligned, reference))
                scores.add("flip_aligned", metrics.flip(reference, aligned))
            elif AFFINE_KEY in record.meta:           # prints: also against the print where the crop has it
                framed = print_in_crop_frame(reference, record.meta, (size, size))
                scores.add("ssim_in_frame", metrics.ssim(out, framed))
                scores.add("ms_ssim_in_frame", metrics.ms_ssim(out, framed))
                scores.add("flip_in_frame", metrics.flip(framed, out))
            outputs.append(out)
        if ps is not None:
            stats = ps.statistics([reference] + outputs)
            for scores, s in zip(flatten, stats[1:]):
                scores.add("ps", ps.distance(s, stats[0]))
        # PBR once per target (pairs of a scene share it).
        if pbr and record.meta["target"] not in seen_targets:
            seen_targets.add(record.meta["target"])
            truth = {"albedo": record.target["albedo"], "normal": record.target["normal"],
                     "roughness": record.target["roughness"]}
            for scores in pbr:
                t = time.perf_counter()
                maps = _estimate_pbr(scores.name, reference, options)
                scores.add("seconds", time.perf_counter() - t)
                for m in PBR_MAPS:
                    est = _to_size(np.asarray(getattr(maps, m), np.float32), size)
                    scores.add(f"{m}_mse", metrics.mse(est, truth[m]))
                    scores.add(f"{m}_ssim", metrics.ssim(est, truth[m]))
                    if m == "normal":
                        n = metrics.normal_scores(est, truth[m])
                        scores.add("normal_deg", n["normal_deg"])
                        scores.add("tilt_corr", n["tilt_corr"])
        done += 1
        if progress:
            progress.update(done)
    if progress:
        progress.close()
    return EvaluationReport(str(data), kind, done, flatten, pbr, at_extent=bool(at_extent and kind == "texture"))
