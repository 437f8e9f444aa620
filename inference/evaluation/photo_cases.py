"""`fabricdiffusion eval` on a photo dev set: whole photos, a box on each, and the flat ground-truth tile.

A photo set is a folder with cases.json (one entry per box: photo, box [x, y, w, h], material, tile_px,
tile_cm_local, uv_rotation_deg, uv_mirrored, flat and gt map paths), e.g. the Blender Cycles dev set. Each
method runs the whole extraction a user runs (photo + box → tile + tile size), and the textures are scored at
physical scale, the way a garment shows them:

* the output tile is repeated over the box at its own extent (details["tile_fraction"] of the crop), the
  ground-truth tile at its own (tile_px / box side, turned by uv_rotation_deg and mirrored as the photo
  shows it), both over a size x size frame;
* the output's tile phase is set to the one that best matches the truth (a tile has no origin), and the
  frame is re-made at that phase (so no seam is rolled into it);
* SSIM, MS-SSIM and FLIP on those frames are the headline; beside them the mean-colour ΔE (CIELAB, raw and
  after one exposure scale), the detail ratio (≥ −0.3: blur must not win), the Portilla–Simoncelli distance,
  the wrap-seam ratio of the native tile and the tile-size error against tile_cm_local × tile_fraction.

`identity` is the crop itself (one tile spanning the box): the floor every method must beat (`periodic` and
`mean-colour` are the harness's other baselines). PBR estimators
get the flat ground truth (as the paper evaluates its PBR stage) and are scored per map: albedo and roughness
MSE, normal angular error, and the correlation of the estimated and true tilt fields (a flat normal map
scores 0 there, where MSE would rank it first) with the RMS-tilt ratio.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Optional

import cv2
import numpy as np

from ..extraction import ExtractionError, ExtractOptions
from . import metrics
from .metrics import mean_colour_delta_e, normal_scores
from .harness import BASELINES, PBR_MAPS, BackendScores, _estimate_pbr, _flatten_with_extent

FRAME = 256                     # px: the scoring frame spanning the box
HEADLINE = ("ssim", "ms_ssim", "flip")
SIDE_METRICS = ("de_raw", "de_exposure", "detail", "ps", "seam", "tile_err", "seconds")
PBR_METRICS = ("albedo_mse", "roughness_mse", "normal_deg", "tilt_corr", "tilt_rms_ratio", "seconds")


@dataclass
class PhotoCase:
    id: str
    folder: Path
    record: dict

    @property
    def material(self) -> str:
        return str(self.record["material"])

    @property
    def box(self) -> tuple[float, float, float, float]:
        x, y, w, h = (float(v) for v in self.record["box"])
        return x, y, w, h

    def path(self, key: str) -> Path:
        p = (self.folder / self.record[key]).resolve()
        if self.folder.resolve() not in p.parents:
            raise ValueError(f"case {self.id}: '{self.record[key]}' lies outside the set's folder")
        return p

    def gt_path(self, name: str) -> Path:
        p = (self.folder / self.record["gt"][name]).resolve()
        if self.folder.resolve() not in p.parents:
            raise ValueError(f"case {self.id}: '{self.record['gt'][name]}' lies outside the set's folder")
        return p


def is_photo_set(folder) -> bool:
    return (Path(folder) / "cases.json").is_file()


def read_cases(folder) -> list[PhotoCase]:
    folder = Path(folder)
    raw = json.loads((folder / "cases.json").read_text())
    if isinstance(raw, dict):
        raw = raw.get("cases", [])
    if not isinstance(raw, list) or not raw:
        raise ValueError(f"{folder}/cases.json holds no cases")
    return [PhotoCase(str(r["id"]), folder, r) for r in raw]


# ---- frames at physical scale -------------------------------------------------------------------------

def tile_frame(tile: np.ndarray, period_px, size: int = FRAME, angle_deg: float = 0.0, mirrored: bool = False,
               offset=(0.0, 0.0)) -> np.ndarray:
    """size x size frame showing the tile repeated with period_px = (px_x, px_y) frame pixels per tile side,
    its +u axis turned angle_deg counter-clockwise on screen (mirrored: its v axis flipped first), and shifted
    by offset = (dx, dy) frame pixels. Bilinear, wrap-around sampling of the tile."""
    t = np.asarray(tile, np.float32)
    th, tw = t.shape[:2]
    px, py = float(period_px[0]), float(period_px[1])
    ys, xs = np.mgrid[0:size, 0:size].astype(np.float32)
    cx = xs + 0.5 - size / 2 - float(offset[0])
    cy = ys + 0.5 - size / 2 - float(offset[1])
    a = math.radians(angle_deg)
    # Screen y points down; a counter-clockwise turn on screen maps tile +u to (cos a, -sin a).
    u = cx * math.cos(a) - cy * math.sin(a)
    v = cx * math.sin(a) + cy * math.cos(a)
    if mirrored:
        v = -v
    su = (u / px * tw) % tw - 0.5
    sv = (v / py * th) % th - 0.5
    out = cv2.remap(t, su.astype(np.float32), sv.astype(np.float32), cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
    return np.clip(out, 0.0, 1.0).astype(np.float32)


def best_phase(frame: np.ndarray, reference: np.ndarray) -> tuple[int, int]:
    """(dx, dy): the shift of frame that best matches reference (peak of the luminance cross-correlation)."""
    luma = np.array([0.2126, 0.7152, 0.0722], np.float32)
    a = frame[:, :, :3] @ luma if frame.ndim == 3 else frame
    b = reference[:, :, :3] @ luma if reference.ndim == 3 else reference
    a, b = a - a.mean(), b - b.mean()
    corr = np.fft.irfft2(np.fft.rfft2(b) * np.conj(np.fft.rfft2(a)), s=a.shape)
    dy, dx = np.unravel_index(int(np.argmax(corr)), corr.shape)
    h, w = a.shape
    return (int(dx) if dx <= w // 2 else int(dx) - w), (int(dy) if dy <= h // 2 else int(dy) - h)


def output_frame(tile: np.ndarray, fraction, reference: np.ndarray, size: int = FRAME) -> np.ndarray:
    """The output tile at its extent over the frame, at the phase that best matches the reference."""
    period = (float(fraction[0]) * size, float(fraction[1]) * size)
    first = tile_frame(tile, period, size)
    return tile_frame(tile, period, size, offset=best_phase(first, reference))


def truth_frame(case: PhotoCase, flat: np.ndarray, size: int = FRAME) -> np.ndarray:
    r = case.record
    _, _, bw, bh = case.box
    tile_px = r["tile_px"]
    tx, ty = (tile_px, tile_px) if np.isscalar(tile_px) else tile_px
    period = (float(tx) / bw * size, float(ty) / bh * size)
    return tile_frame(flat, period, size, float(r.get("uv_rotation_deg", 0.0)), bool(r.get("uv_mirrored", False)))


# ---- the evaluation -----------------------------------------------------------------------------------

@dataclass
class PhotoSetReport:
    data: str
    cases: int
    methods: list[str]
    # scores[method][material] -> BackendScores; material "all" holds every case
    scores: dict = field(default_factory=dict)
    pbr: dict = field(default_factory=dict)       # pbr[estimator][material] -> BackendScores
    garment_known: bool = False

    def materials(self) -> list[str]:
        first = next(iter(self.scores.values()), {})
        return [m for m in first if m != "all"] + ["all"]

    def markdown(self) -> str:
        known = "the garment's width from its mesh" if self.garment_known else "the default 40 cm garment width"
        lines = [f"Photo set `{self.data}`: {self.cases} boxes, each method run on the whole photo; textures at "
                 f"physical scale after the best tile phase; tile size with {known}. Mean (std).", ""]
        head = ["material", "method", "SSIM ↑", "MS-SSIM ↑", "FLIP ↓", "ΔE raw ↓", "ΔE exposure ↓", "detail (≥−0.3)",
                "PS ↓", "seam (→1)", "tile err median %", "s / case"]
        lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for material in self.materials():
            for method in self.methods:
                s = self.scores[method].get(material)
                if s is None:
                    continue
                cells = [material, method] + [_cell(s, k) for k in ("ssim", "ms_ssim", "flip")] + \
                        [_cell(s, k, 1) for k in ("de_raw", "de_exposure")] + \
                        [_cell(s, "detail", 2), _cell(s, "ps", 3), _cell(s, "seam", 2), _median_pct(s),
                         _cell(s, "seconds", 2)]
                lines.append("| " + " | ".join(cells) + " |")
        if self.pbr:
            lines += ["", "PBR maps from the flat ground truth:", ""]
            head = ["material", "estimator", "albedo MSE ↓", "roughness MSE ↓", "normal error ° ↓", "tilt corr ↑",
                    "RMS tilt / truth (→1)", "s"]
            lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
            for material in self.materials():
                for name, per in self.pbr.items():
                    s = per.get(material)
                    if s is None:
                        continue
                    cells = [material, name, _cell(s, "albedo_mse", 4), _cell(s, "roughness_mse", 4),
                             _cell(s, "normal_deg", 1), _cell(s, "tilt_corr", 2), _cell(s, "tilt_rms_ratio", 2),
                             _cell(s, "seconds", 2)]
                    lines.append("| " + " | ".join(cells) + " |")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        def table(d):
            return {m: {mat: {k: {"mean": s.mean(k), "std": s.std(k), "median": _median(s, k),
                                  "median_abs": float(np.median(np.abs(v))), "n": len(v)}
                              for k, v in s.values.items()} for mat, s in per.items()} for m, per in d.items()}
        return {"data": self.data, "cases": self.cases, "garment_known": self.garment_known,
                "flatten": table(self.scores), "pbr": table(self.pbr)}


def _median(s: BackendScores, key: str) -> float:
    v = s.values.get(key)
    return float(np.median(v)) if v else float("nan")


def _cell(s: BackendScores, key: str, digits: int = 3) -> str:
    if key not in s.values:
        return "–"
    return f"{s.mean(key):.{digits}f} ({s.std(key):.{digits}f})"


def _median_pct(s: BackendScores) -> str:
    v = s.values.get("tile_err")
    if not v:
        return "–"
    return f"{100 * np.median(np.abs(v)):.1f}"


def _read_rgb(path: Path) -> np.ndarray:
    from common.image_io import read_image, to_rgb
    return np.clip(to_rgb(read_image(path)), 0, 1).astype(np.float32)


def _read_grey(path: Path) -> np.ndarray:
    from common.image_io import read_image
    a = read_image(path)
    return (a[:, :, 0] if a.ndim == 3 else a).astype(np.float32)


def _run_method(name: str, case: PhotoCase, photo: np.ndarray, options: ExtractOptions, garments):
    """(tile, tile_fraction, tile width in cm or None) of one method on one case."""
    from ..pipeline import extract
    from ..region import Region, rectify
    region = Region.box(*case.box)
    if name in BASELINES:
        crop = rectify(photo, region, max_side=options.max_crop_px)
        tile, fraction = _flatten_with_extent(name, crop, "texture", {})
        return tile, fraction, None
    profile = garments.get(str(case.record.get("garment", ""))) if garments else None
    backend, _, delighting = name.partition(":")          # 'analytic:learned': with that delighting
    result = extract(photo, region, replace(options, backend=backend, delighting=delighting or "analytic",
                                            pbr=False), garment_profile=profile)
    fraction = tuple(result.info.get("tile_fraction") or (1.0, 1.0))
    width = result.tile_scale.width_cm if result.tile_scale is not None else None
    return result.texture, fraction, width


def evaluate_photo_set(data, methods=("identity", "analytic"), pbr_estimators=("flat prior", "analytic"),
                       options: Optional[dict] = None, limit: Optional[int] = None, with_ps: bool = True,
                       sheet: Optional[str] = None, show_progress: bool = True,
                       garments: Optional[dict] = None, materials=None,
                       neutrals: Optional[dict] = None) -> PhotoSetReport:
    """Score methods on every case (see the module docstring). garments: garment name (a case's "garment")
    -> its silhouette profile (inference.garment_profile), so the tile size comes from the garment in hand;
    without it the default width prior is used. materials: only the cases of these materials. neutrals:
    environment name (a case's "env") -> the linear RGB a neutral shows under it: every method, identity
    too, gets the photo white balanced by it (inference.white_balance), as a designer's neutral pick would."""
    from ..pipeline import load_photo
    from ..synth.shards import ProgressLine
    cases = [c for c in read_cases(data) if not materials or c.material in materials]
    cases = cases[:limit] if limit else cases
    if not cases:
        raise ValueError(f"{data}: no cases of the materials {', '.join(materials or [])}")
    options = ExtractOptions(**(options or {}))
    report = PhotoSetReport(str(data), len(cases), list(methods), garment_known=bool(garments))
    report.scores = {m: {} for m in methods}
    ps = metrics.PortillaSimoncelliDistance() if with_ps else None
    progress = ProgressLine("eval", len(cases)) if show_progress else None
    photos: dict[Path, np.ndarray] = {}
    flats: dict[str, np.ndarray] = {}
    rows = []
    for done, case in enumerate(cases, 1):
        p = case.path("photo")
        if p not in photos:
            photos.clear()
            photos[p] = load_photo(p)
            if neutrals is not None:
                from ..white_balance import white_balanced
                photos[p] = white_balanced(photos[p], neutrals[str(case.record.get("env", ""))])
        photo = photos[p]
        if case.material not in flats:
            flats[case.material] = _read_rgb(case.path("flat"))
        reference = truth_frame(case, flats[case.material])
        frames, tiles = [], []
        for name in methods:
            t = time.perf_counter()
            try:
                tile, fraction, width_cm = _run_method(name, case, photo, options, garments)
            except ExtractionError as exc:
                raise ExtractionError(f"case {case.id}, {name}: {exc}") from exc
            seconds = time.perf_counter() - t
            out = output_frame(tile, fraction, reference)
            values = {"ssim": metrics.ssim(out, reference), "ms_ssim": metrics.ms_ssim(out, reference),
                      "flip": metrics.flip(reference, out),
                      "de_raw": mean_colour_delta_e(out, reference),
                      "de_exposure": mean_colour_delta_e(out, reference, match_exposure=True),
                      "detail": metrics.detail_ratio(out, reference), "seam": metrics.seam_ratio(tile),
                      "seconds": seconds}
            if width_cm is not None:
                values["tile_err"] = width_cm / (fraction[0] * float(case.record["tile_cm_local"])) - 1.0
            for material in (case.material, "all"):
                scores = report.scores[name].setdefault(material, BackendScores(name))
                for k, v in values.items():
                    scores.add(k, v)
            frames.append(out)
            tiles.append((tile, fraction))
        if ps is not None:
            stats = ps.statistics([reference] + frames)
            for name, s in zip(methods, stats[1:]):
                d = ps.distance(s, stats[0])
                for material in (case.material, "all"):
                    report.scores[name][material].add("ps", d)
        if sheet:
            rows.append(_sheet_row(photo, case, tiles[-1], flats[case.material], options))
        if progress:
            progress.update(done)
    if progress:
        progress.close()
    if pbr_estimators:
        report.pbr = _score_pbr(cases, flats, pbr_estimators, options)
    if sheet and rows:
        _write_sheet(sheet, rows)
    return report


def _score_pbr(cases: list[PhotoCase], flats: dict, estimators, options: ExtractOptions) -> dict:
    """Each estimator on each material's flat ground truth once (cases of one material share it)."""
    out = {name: {} for name in estimators}
    first = {}
    for case in cases:
        first.setdefault(case.material, case)
    for material, case in first.items():
        flat = flats[material]
        truth = {"albedo": _read_rgb(case.gt_path("albedo")), "normal": _read_rgb(case.gt_path("normal")),
                 "roughness": _read_grey(case.gt_path("roughness"))}
        for name in estimators:
            t = time.perf_counter()
            maps = _estimate_pbr(name, flat, {"checkpoint": options.checkpoint} if options.checkpoint else {})
            seconds = time.perf_counter() - t
            est = {m: _fit(np.asarray(getattr(maps, m), np.float32), truth[m].shape[:2]) for m in PBR_MAPS}
            values = {"albedo_mse": metrics.mse(est["albedo"], truth["albedo"]),
                      "roughness_mse": metrics.mse(est["roughness"], truth["roughness"]),
                      **normal_scores(est["normal"], truth["normal"]), "seconds": seconds}
            for key in (material, "all"):
                s = out[name].setdefault(key, BackendScores(name))
                for k, v in values.items():
                    if math.isfinite(v):          # the RMS-tilt ratio has no value against a flat truth
                        s.add(k, v)
    return out


def _fit(image: np.ndarray, size) -> np.ndarray:
    from ..lattice import resize_periodic
    return image if image.shape[:2] == tuple(size) else resize_periodic(image, tuple(size))


# ---- contact sheet ------------------------------------------------------------------------------------

SHEET_CELL = 160


def _sheet_row(photo, case: PhotoCase, tile_and_fraction, flat, options: ExtractOptions) -> list[np.ndarray]:
    """crop | output tiled 2×2 | ground truth at the same extent | albedo | normal | roughness of the output."""
    from ..pipeline import estimate_pbr
    from ..region import Region, rectify
    tile, fraction = tile_and_fraction
    crop = rectify(photo, Region.box(*case.box), max_side=512)
    reference = truth_frame(case, flat)
    shown = output_frame(tile, fraction, reference)
    two = tile_frame(tile, (FRAME / 2, FRAME / 2), FRAME)
    maps = estimate_pbr(tile, options)
    rough = np.repeat(np.asarray(maps.roughness, np.float32)[:, :, None], 3, axis=2)
    cells = [crop, two, reference, shown, maps.albedo, maps.normal, rough]
    return [cv2.resize(np.asarray(c, np.float32)[:, :, :3], (SHEET_CELL, SHEET_CELL), interpolation=cv2.INTER_AREA)
            for c in cells]


def _write_sheet(path, rows) -> None:
    """One row per case: crop | output tiled 2×2 | truth at extent | output at extent | albedo | normal |
    roughness."""
    from common.image_io import write_image
    gap = 4
    grid = [np.concatenate(sum(([c, np.ones((SHEET_CELL, gap, 3), np.float32)] for c in r), [])[:-1], axis=1)
            for r in rows]
    width = grid[0].shape[1]
    sheet = np.concatenate(sum(([g, np.ones((gap, width, 3), np.float32)] for g in grid), [])[:-1], axis=0)
    write_image(path, np.clip(sheet, 0, 1))
