"""Where the fabrics of the synthetic pairs come from, per split: real PBR sets, colour-only textile images
with the paper's pseudo-BRDF, and the procedural textile generator. Each draw is a FabricSample: the Material
the renderer tiles on the garment and plane, and its ground-truth maps at the pair size.

Real sets are few, so draws of them are varied without breaking their tiling: a hue/value shift of the albedo
and mirror flips (the normal map's x/y flip with them).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from common.image_io import read_image, to_rgb
from renderer.material import Material
from renderer.texture_set import load_texture_set

from . import pseudo_brdf
from .splits import Split
from .textiles import random_textile

MAP_SIZE = 512                      # real sets on the GPU: a 256 px crop of about one tile never needs more
PROCEDURAL_SIZE = 256               # generated per draw: one tile at the pair size, exactly periodic
SOURCE_WEIGHTS = {"procedural": 0.6, "pbr": 0.25, "albedo_only": 0.15}


@dataclass
class FabricSample:
    material: Material
    material_id: str                 # unique per source material: what the splits keep apart
    source: str                      # 'procedural', 'pbr' or 'albedo_only'
    meta: dict = field(default_factory=dict)   # JSON-serialisable: family, augmentation, PBR parameters


def resize_map(image: np.ndarray, size: int) -> np.ndarray:
    """One tile resampled to size x size (area filter when shrinking); keeps 2-D maps 2-D."""
    a = np.asarray(image, np.float32)
    if a.shape[0] == size and a.shape[1] == size:
        return a
    shrinking = a.shape[0] > size or a.shape[1] > size
    out = cv2.resize(a, (size, size), interpolation=cv2.INTER_AREA if shrinking else cv2.INTER_CUBIC)
    return np.clip(out, 0.0, 1.0)


def target_maps(material: Material, size: int) -> dict[str, np.ndarray]:
    """Ground-truth maps of one tile at the pair size: albedo sRGB, normal encoded (OpenGL), roughness,
    metallic."""
    normal = material.normal if material.normal is not None else np.array([[[0.5, 0.5, 1.0]]], np.float32)
    n = resize_map(normal, size) * 2 - 1
    if material.normal_convention == "directx":
        n[:, :, 1] *= -1
    n /= np.maximum(np.linalg.norm(n, axis=2, keepdims=True), 1e-6)
    rough = np.clip(material.roughness * material.roughness_factor, 0, 1)
    metal = np.clip(material.metallic * material.metallic_factor, 0, 1)
    return {"albedo": resize_map(material.albedo, size), "normal": (n * 0.5 + 0.5).astype(np.float32),
            "roughness": resize_map(rough, size), "metallic": resize_map(metal, size)}


class FabricSources:
    """Draws fabrics for one split. Loaded files are cached: a worker reads each set once."""

    def __init__(self, split: Split, map_size: int = MAP_SIZE, weights: dict | None = None):
        self.split = split
        self.map_size = map_size
        self.weights = dict(weights or SOURCE_WEIGHTS)
        if not split.pbr_materials:
            self.weights.pop("pbr", None)
        if not split.albedo_only:
            self.weights.pop("albedo_only", None)
        self._pbr_cache: dict[Path, Material] = {}
        self._albedo_cache: dict[Path, np.ndarray] = {}

    def draw(self, rng: np.random.Generator) -> FabricSample:
        names = sorted(self.weights)
        p = np.array([self.weights[n] for n in names], float)
        source = names[int(rng.choice(len(names), p=p / p.sum()))]
        return getattr(self, f"_draw_{source}")(rng)

    def draw_relief_normal(self, rng) -> np.ndarray | None:
        """A real fabric's normal map (OpenGL) to put under a plain colour, e.g. under a print; None for a
        third of the draws (smooth jersey)."""
        with_normal = [f for f in self.split.pbr_materials]
        if not with_normal or rng.random() < 1 / 3:
            return None
        folder = with_normal[int(rng.integers(len(with_normal)))]
        material = self._pbr(folder)
        if material.normal is None:
            return None
        n = material.normal.copy()
        if material.normal_convention == "directx":
            n[:, :, 1] = 1 - n[:, :, 1]
        return n

    def _pbr(self, folder: Path) -> Material:
        base = self._pbr_cache.get(folder)
        if base is None:
            base = load_texture_set(folder, max_size=self.map_size)
            self._pbr_cache[folder] = base
        return base

    # ---- sources -----------------------------------------------------------------------------------

    def _draw_procedural(self, rng) -> FabricSample:
        lo, hi = self.split.procedural_seeds
        seed = int(rng.integers(lo, hi))
        t = random_textile(seed, PROCEDURAL_SIZE)
        meta = {"family": t.family, "seed": seed, "params": t.params}
        if t.normal is not None:
            material = Material(f"{t.family}-{seed}", t.albedo, normal=t.normal, roughness=t.roughness)
            meta["brdf"] = "relief"
        else:
            roughness, metallic = pseudo_brdf.textile_roughness(rng), pseudo_brdf.textile_metallic(rng)
            material = Material(f"{t.family}-{seed}", t.albedo, roughness=np.full((1, 1), roughness),
                                metallic=np.full((1, 1), metallic))
            meta.update(brdf="pseudo", roughness=roughness, metallic=metallic)
        return FabricSample(material, f"procedural:{t.family}:{seed}", "procedural", meta)

    def _draw_pbr(self, rng) -> FabricSample:
        folder = self.split.pbr_materials[int(rng.integers(len(self.split.pbr_materials)))]
        base = self._pbr(folder)
        albedo, hue, value = _shift_colour(base.albedo, rng)
        flip_x, flip_y = bool(rng.random() < 0.5), bool(rng.random() < 0.5)
        normal = base.normal
        if normal is not None:
            n = normal.copy()
            if base.normal_convention == "directx":
                n[:, :, 1] = 1 - n[:, :, 1]
            normal = _flip_normal(n, flip_x, flip_y)
        material = Material(folder.name, _flip(albedo, flip_x, flip_y), normal=normal,
                            roughness=_flip(base.roughness, flip_x, flip_y),
                            metallic=_flip(base.metallic, flip_x, flip_y))
        meta = {"folder": folder.name, "hue_shift_deg": hue, "value_scale": value, "flip_x": flip_x,
                "flip_y": flip_y, "brdf": "measured"}
        return FabricSample(material, f"pbr:{folder.name}", "pbr", meta)

    def _draw_albedo_only(self, rng) -> FabricSample:
        path = self.split.albedo_only[int(rng.integers(len(self.split.albedo_only)))]
        base = self._albedo_cache.get(path)
        if base is None:
            base = to_rgb(read_image(path))
            if max(base.shape[:2]) > self.map_size:
                base = resize_map(base, self.map_size)
            self._albedo_cache[path] = base
        albedo, hue, value = _shift_colour(base, rng)
        flip_x, flip_y = bool(rng.random() < 0.5), bool(rng.random() < 0.5)
        roughness, metallic = pseudo_brdf.textile_roughness(rng), pseudo_brdf.textile_metallic(rng)
        material = Material(path.stem, _flip(albedo, flip_x, flip_y), roughness=np.full((1, 1), roughness),
                            metallic=np.full((1, 1), metallic))
        meta = {"file": path.name, "hue_shift_deg": hue, "value_scale": value, "flip_x": flip_x,
                "flip_y": flip_y, "brdf": "pseudo", "roughness": roughness, "metallic": metallic}
        return FabricSample(material, f"albedo_only:{path.stem}", "albedo_only", meta)


def _shift_colour(albedo: np.ndarray, rng) -> tuple[np.ndarray, float, float]:
    """Hue rotation (half the draws keep the original colour) and a mild value scale, in HSV."""
    hue = float(rng.uniform(0, 360)) if rng.random() < 0.5 else 0.0
    value = float(rng.uniform(0.75, 1.15))
    hsv = cv2.cvtColor(np.ascontiguousarray(albedo, np.float32), cv2.COLOR_RGB2HSV)
    hsv[:, :, 0] = (hsv[:, :, 0] + hue) % 360.0
    hsv[:, :, 2] = np.clip(hsv[:, :, 2] * value, 0, 1)
    return np.clip(cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB), 0, 1), hue, value


def _flip(image: np.ndarray, flip_x: bool, flip_y: bool) -> np.ndarray:
    out = image[:, ::-1] if flip_x else image
    out = out[::-1] if flip_y else out
    return np.ascontiguousarray(out)


def _flip_normal(normal: np.ndarray, flip_x: bool, flip_y: bool) -> np.ndarray:
    """Mirror an encoded OpenGL normal map: the mirrored axis's component changes sign."""
    n = _flip(normal, flip_x, flip_y).copy()
    if flip_x:
        n[:, :, 0] = 1 - n[:, :, 0]
    if flip_y:
        n[:, :, 1] = 1 - n[:, :, 1]
    return n
