"""Delighting scored in the crop's own frame, against the renderer's albedo pass of each synthetic pair
(`fabricdiffusion synth --passes albedo`): pixel-aligned, so no shift or extent enters the score.

Per pair and method (none: the crop itself; analytic: inference.delighting; learned: the compact network):
- shading RMS: the RMS of what shading is left, log Y(delit) - log Y(albedo) with its mean removed, weighted
  down on near-black albedo as the training loss is (the exposure is one constant nobody can know);
- albedo MSE: sRGB MSE to the albedo pass after the best per-channel linear gain (the same freedom);
- detail: the delit crop's high-pass energy over the albedo's, log2 (0: as detailed; < 0: blurred away).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from common.image_io import linear_to_srgb, srgb_to_linear

from ..delighting import LUMA_EPS, delight, luminance

METHODS = ("none", "analytic", "learned")


def _weights(albedo_lin: np.ndarray) -> np.ndarray:
    y = luminance(albedo_lin)
    return y / (y + 0.01)


def shading_rms(delit_srgb: np.ndarray, albedo_srgb: np.ndarray) -> float:
    a = srgb_to_linear(np.asarray(albedo_srgb, np.float32)[..., :3])
    d = srgb_to_linear(np.asarray(delit_srgb, np.float32)[..., :3])
    w = _weights(a)
    r = np.log(luminance(d) + LUMA_EPS) - np.log(luminance(a) + LUMA_EPS)
    r = r - (r * w).sum() / w.sum()
    return float(np.sqrt((w * r * r).sum() / w.sum()))


def gain_matched_mse(delit_srgb: np.ndarray, albedo_srgb: np.ndarray) -> float:
    a = srgb_to_linear(np.asarray(albedo_srgb, np.float32)[..., :3]).reshape(-1, 3)
    d = srgb_to_linear(np.asarray(delit_srgb, np.float32)[..., :3]).reshape(-1, 3)
    gain = (a * d).sum(axis=0) / np.maximum((d * d).sum(axis=0), 1e-12)
    matched = linear_to_srgb(np.clip(d * gain, 0.0, 1.0))
    return float(np.mean((matched - linear_to_srgb(a)) ** 2))


def detail_log_ratio(delit_srgb: np.ndarray, albedo_srgb: np.ndarray, sigma: float = 1.5) -> float:
    def energy(img):
        g = np.asarray(img, np.float32)[..., :3].mean(axis=2)
        return float(np.mean((g - cv2.GaussianBlur(g, (0, 0), sigma)) ** 2))
    return float(np.log2((energy(delit_srgb) + 1e-8) / (energy(albedo_srgb) + 1e-8)))


@dataclass
class DelightingReport:
    pairs: int
    means: dict[str, dict[str, float]] = field(default_factory=dict)
    per_pair: list[dict] = field(default_factory=list)

    def markdown(self) -> str:
        lines = [f"Delighting in the crop frame ({self.pairs} pairs; lower is better but detail, 0 is the truth's)",
                 "", "| method | shading RMS | albedo MSE (gain-matched) | detail log2 |", "|---|---|---|---|"]
        for name, m in self.means.items():
            lines.append(f"| {name} | {m['shading_rms']:.4f} | {m['albedo_mse']:.5f} | {m['detail']:+.3f} |")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        return {"pairs": self.pairs, "means": self.means, "per_pair": self.per_pair}


def evaluate_delighting(data: str | Path, methods=METHODS, models_dir: str | Path | None = None,
                        limit: int | None = None) -> DelightingReport:
    from ..synth.shards import iter_pairs
    delighters = {"none": lambda x: x, "analytic": delight}
    if "learned" in methods:
        from ..backends.compact import MODELS_DIR
        from ..compact.learned_delighting import LearnedDelighter
        delighters["learned"] = LearnedDelighter(Path(models_dir) if models_dir else MODELS_DIR)
    unknown = [m for m in methods if m not in delighters]
    if unknown:
        raise ValueError(f"unknown delighting methods: {', '.join(unknown)} (choose from {', '.join(METHODS)})")
    rows = []
    for record in iter_pairs(data, limit=limit):
        if "albedo" not in record.passes:
            raise ValueError(f"{data}: pair {record.key} has no albedo pass; build the set with "
                             f"`fabricdiffusion synth --passes albedo`")
        truth = record.passes["albedo"]
        row = {"key": record.key}
        for name in methods:
            delit = delighters[name](record.x)
            row[name] = {"shading_rms": shading_rms(delit, truth), "albedo_mse": gain_matched_mse(delit, truth),
                         "detail": detail_log_ratio(delit, truth)}
        rows.append(row)
    if not rows:
        raise ValueError(f"{data}: no pairs to score")
    means = {name: {k: float(np.mean([r[name][k] for r in rows])) for k in ("shading_rms", "albedo_mse", "detail")}
             for name in methods}
    return DelightingReport(len(rows), means, rows)
