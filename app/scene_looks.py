"""Document + results → the renderer's per-panel looks. Materials and print decals are cached by what their
pixels depend on (capture, run, chosen candidate, roughness offset), so a tiling, placement or normal-strength
edit reuses the same uploaded textures and costs only uniforms on the next frame."""

from __future__ import annotations

from typing import Optional

import numpy as np

from renderer.material import Material, PanelLook, PrintDecal, TilingTransform

from .document import Capture, Document, PanelState
from .results import ResultStore


def material_for_capture(capture: Capture, store: ResultStore) -> Optional[Material]:
    """The capture's chosen candidate as a renderer Material (None until it has pixels)."""
    result = store.get(capture.run) if capture.run else None
    if result is None or result.kind != "texture" or not result.candidates:
        return None
    chosen = int(np.clip(capture.chosen, 0, len(result.candidates) - 1))
    pbr = result.pbr_for(chosen)
    if pbr is None:     # PBR still being estimated: show the flat texture meanwhile
        return Material(capture.name, albedo=result.candidates[chosen])
    return material_from_maps(capture.name, pbr, capture.roughness_offset, capture.normal_strength)


def material_from_maps(name: str, pbr, roughness_offset: float = 0.0, normal_strength: float = 1.0) -> Material:
    """A renderer Material from estimated PBR maps, with the sheen prior (inference.sheen_prior) the
    roughness implies."""
    from inference.sheen_prior import sheen_prior
    roughness = np.clip(np.asarray(pbr.roughness, np.float32) + float(roughness_offset), 0.0, 1.0)
    sheen_color, sheen_roughness = sheen_prior(pbr.albedo, roughness)
    return Material(name, albedo=pbr.albedo, normal=pbr.normal, roughness=roughness, metallic=pbr.metallic,
                    height=pbr.height, normal_scale=float(normal_strength), sheen_color=sheen_color,
                    sheen_roughness=sheen_roughness)


def print_rgba_for_capture(capture: Capture, store: ResultStore) -> Optional[np.ndarray]:
    result = store.get(capture.run) if capture.run else None
    if result is None or result.kind != "print" or not result.candidates:
        return None
    return result.print_for(int(np.clip(capture.chosen, 0, len(result.candidates) - 1)))


def worn_tile_cm(doc: Document, capture_id: str) -> Optional[tuple[float, float]]:
    """The size in cm a material's tile is worn at: the first panel wearing it, else the photo's estimate
    for the capture, else None (what a texture set records beside its maps)."""
    for state in doc.panels.values():
        if state.material == capture_id:
            return float(state.tiling.width_cm), float(state.tiling.height_cm)
    c = doc.capture(capture_id)
    if c is not None and c.scale_cm:
        return float(c.scale_cm[0]), float(c.scale_cm[1])
    return None


def print_width_cm(doc: Document, capture_id: str, default: float = 12.0) -> float:
    """The width in cm a print is placed at (its first placement), else the photo's estimate, else default."""
    for state in doc.panels.values():
        for placement in state.prints:
            if placement.capture_id == capture_id:
                return float(placement.width_cm)
    c = doc.capture(capture_id)
    return float(c.scale_cm[0]) if c is not None and c.scale_cm else float(default)


def tiling_transform(tiling) -> TilingTransform:
    return TilingTransform(max(float(tiling.width_cm), 0.05), max(float(tiling.height_cm), 0.05),
                           float(tiling.angle_deg), (float(tiling.offset_cm[0]), float(tiling.offset_cm[1])))


class SceneLooks:
    def __init__(self, default_material: Material):
        self.default_material = default_material
        self._materials: dict[tuple, Optional[Material]] = {}
        self._decals: dict[tuple, Optional[PrintDecal]] = {}

    @staticmethod
    def _material_key(c: Capture, store: ResultStore) -> tuple:
        r = store.get(c.run) if c.run else None
        has_pbr = bool(r and r.pbr_for(c.chosen) is not None)
        return (c.id, c.run, c.chosen, round(float(c.roughness_offset), 4), has_pbr)

    def material(self, doc: Document, store: ResultStore, capture_id: str) -> Material:
        c = doc.capture(capture_id) if capture_id else None
        if c is None or c.kind != "texture":
            return self.default_material
        key = self._material_key(c, store)
        if key not in self._materials:
            self._materials[key] = material_for_capture(c, store)
        m = self._materials[key]
        if m is None:
            return self.default_material
        m.normal_scale = float(c.normal_strength)
        return m

    def decal(self, doc: Document, store: ResultStore, placement) -> Optional[PrintDecal]:
        c = doc.capture(placement.capture_id)
        if c is None or c.kind != "print":
            return None
        key = (c.id, c.run, c.chosen)
        if key not in self._decals:
            rgba = print_rgba_for_capture(c, store)
            self._decals[key] = None if rgba is None else PrintDecal(rgba)
        cached = self._decals[key]
        if cached is None:
            return None
        width = max(float(placement.width_cm), 0.1)
        # One decal per placement (the same print may sit on two panels at different sizes), sharing the
        # cached texture through the cached decal's uid.
        return PrintDecal(cached.rgba, center_cm=tuple(float(v) for v in placement.center_cm),
                          size_cm=(width, PrintDecal.height_for_width(cached.rgba, width)),
                          rotation_deg=float(placement.angle_deg), opacity=float(np.clip(placement.opacity, 0, 1)),
                          uid=cached.uid)

    def looks(self, doc: Document, store: ResultStore, panel_names: list[str]) -> list[PanelLook]:
        """Every panel's look; cached materials and decals no panel shows any more are dropped (a roughness
        slider drag makes a new material per value)."""
        out = []
        for name in panel_names:
            state: PanelState = doc.panels.get(name) or PanelState()
            prints = [d for d in (self.decal(doc, store, p) for p in state.prints[:PanelLook.MAX_PRINTS])
                      if d is not None]
            out.append(PanelLook(self.material(doc, store, state.material), tiling_transform(state.tiling), prints))
        shown_materials = {self._material_key(c, store) for c in doc.captures if c.kind == "texture"
                           and any(doc.panels.get(n) and doc.panels[n].material == c.id for n in panel_names)}
        shown_prints = {(c.id, c.run, c.chosen) for c in doc.captures if c.kind == "print"}
        self._materials = {k: v for k, v in self._materials.items() if k in shown_materials}
        self._decals = {k: v for k, v in self._decals.items() if k in shown_prints}
        return out
