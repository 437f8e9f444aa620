"""The looks a .glb's own materials give its panels, so `render --garment X.glb` shows the file as a glTF
viewer does: base colour, metallic-roughness and normal textures with their factors, and KHR_materials_sheen.

A panel wears the material of its primitive, matched by the material's name (renderer.garment names the
panels of a glTF after their materials when each has its own). Two cases:

- a GLB this project exported with tiles (KHR_texture_transform, and `extras` that record the tile in
  centimetres): the panel gets that metric tiling back, and its normal map, whose texels the export turned
  by the tile angle for viewers without per-panel tangents, is turned back, so the look is the one exported;
- any other material: its textures are sampled at the mesh's own UVs, as glTF specifies (tiling with the
  panel's cm per UV, turned against its grain line, so that the shader's tile coordinates are the UVs).
  A KHR_texture_transform without this project's extras is not applied: the file is then drawn untiled
  and `read_glb_looks` says so in its notes.
"""

from __future__ import annotations

import json
import math
import struct
from pathlib import Path
from typing import Optional

import cv2
import numpy as np

from common.image_io import linear_to_srgb, srgb_to_linear
from .garment import Garment
from .material import Material, PanelLook, TilingTransform
from .tiling import rotate2, tile_angle

GLB_MAGIC, CHUNK_JSON, CHUNK_BIN = 0x46546C67, 0x4E4F534A, 0x004E4942
MAX_GLB_BYTES = 2 ** 31


class GlbMaterialError(ValueError):
    """A .glb whose materials cannot be read; the message says what is wrong."""


def read_glb_looks(path: str | Path, garment: Garment) -> tuple[Optional[list[PanelLook]], list[str]]:
    """(one PanelLook per panel of `garment`, notes), or (None, notes) when the file has no material with a
    base colour texture or factor to show (the caller then uses its default fabric)."""
    path = Path(path)
    if path.suffix.lower() != ".glb":
        return None, [f"{path.name}: only .glb files carry their materials here; using the default fabric"]
    doc, blob = _read_glb(path)
    materials = doc.get("materials") or []
    if not materials:
        return None, [f"{path.name} has no materials; using the default fabric"]
    by_name = {str(m.get("name", "")): i for i, m in enumerate(materials)}
    images: dict[int, np.ndarray] = {}
    notes: list[str] = []
    made: dict[int, Material] = {}
    looks = []
    for panel in garment.panels:
        index = by_name.get(panel.name)
        if index is None:
            index = 0 if len(materials) == 1 else None
        if index is None:
            notes.append(f"panel {panel.name}: no material of that name in {path.name}; the first one is used")
            index = 0
        spec = materials[index]
        if index not in made:
            made[index] = _material(doc, blob, spec, images, notes)
        material = made[index]
        extras = spec.get("extras") if isinstance(spec.get("extras"), dict) else {}
        tiling = _recorded_tiling(extras, spec)
        if tiling is None:
            if _has_texture_transform(spec):
                notes.append(f"material {spec.get('name', index)}: KHR_texture_transform is not applied "
                             "(no tile recorded in its extras); drawn at the mesh's UVs")
            c = float(panel.cm_per_uv)
            tiling = TilingTransform(c, c, rotation_deg=-float(panel.grain_deg),
                                     offset_cm=(-float(panel.uv_min[0]) * c, -float(panel.uv_min[1]) * c))
        elif material.normal is not None and abs(tile_angle(panel, tiling)) > 1e-9:
            key = (index, round(tile_angle(panel, tiling), 9))
            if key not in made:
                made[key] = _with_normal_unturned(material, tile_angle(panel, tiling))
            material = made[key]
        looks.append(PanelLook(material, tiling))
    return looks, notes


# ---- the file -------------------------------------------------------------------------------------------

def _read_glb(path: Path) -> tuple[dict, bytes]:
    data = path.read_bytes()
    if len(data) < 20 or len(data) > MAX_GLB_BYTES:
        raise GlbMaterialError(f"{path}: not a GLB file (size {len(data)} bytes)")
    magic, version, total = struct.unpack_from("<III", data, 0)
    if magic != GLB_MAGIC or version != 2 or total > len(data):
        raise GlbMaterialError(f"{path}: not a glTF 2.0 binary (.glb) file")
    doc, blob, offset = None, b"", 12
    while offset + 8 <= total:
        length, kind = struct.unpack_from("<II", data, offset)
        chunk = data[offset + 8:offset + 8 + length]
        if kind == CHUNK_JSON and doc is None:
            try:
                doc = json.loads(chunk.decode("utf-8"))
            except (UnicodeDecodeError, ValueError) as exc:
                raise GlbMaterialError(f"{path}: its JSON chunk is damaged ({exc})") from exc
        elif kind == CHUNK_BIN and not blob:
            blob = chunk
        offset += 8 + length + (-length % 4)
    if not isinstance(doc, dict):
        raise GlbMaterialError(f"{path}: no JSON chunk")
    return doc, blob


def _image(doc: dict, blob: bytes, texture_info, images: dict, notes: list) -> Optional[np.ndarray]:
    """The texture's image as float32 HxWxC in [0, 1] (C = 3 or 1), or None."""
    if not isinstance(texture_info, dict):
        return None
    try:
        source = int(doc["textures"][int(texture_info["index"])]["source"])
        if source in images:
            return images[source]
        image = doc["images"][source]
        view = doc["bufferViews"][int(image["bufferView"])]
        start = int(view.get("byteOffset", 0))
        raw = blob[start:start + int(view["byteLength"])]
    except (KeyError, IndexError, TypeError, ValueError):
        notes.append("a texture that is not embedded in the GLB's binary chunk is left out")
        return None
    pixels = cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_UNCHANGED)
    if pixels is None:
        notes.append(f"image {source} could not be decoded (PNG and JPEG are read)")
        return None
    scale = 65535.0 if pixels.dtype == np.uint16 else 255.0
    pixels = pixels.astype(np.float32) / scale
    if pixels.ndim == 3:
        pixels = cv2.cvtColor(pixels[..., :3], cv2.COLOR_BGR2RGB)
    images[source] = pixels
    return pixels


def _material(doc: dict, blob: bytes, spec: dict, images: dict, notes: list) -> Material:
    pbr = spec.get("pbrMetallicRoughness") if isinstance(spec.get("pbrMetallicRoughness"), dict) else {}
    factor = np.asarray((pbr.get("baseColorFactor") or [1.0, 1.0, 1.0, 1.0])[:3], np.float32)
    albedo = _image(doc, blob, pbr.get("baseColorTexture"), images, notes)
    if albedo is None:
        albedo = np.ones((1, 1, 3), np.float32)
    elif albedo.ndim == 2:
        albedo = np.repeat(albedo[..., None], 3, axis=2)
    mr = _image(doc, blob, pbr.get("metallicRoughnessTexture"), images, notes)
    rough = np.ones((1, 1), np.float32) if mr is None or mr.ndim == 2 else mr[..., 1]
    metal = np.ones((1, 1), np.float32) if mr is None or mr.ndim == 2 else mr[..., 2]
    normal_info = spec.get("normalTexture")
    normal = _image(doc, blob, normal_info, images, notes)
    if not np.allclose(factor, 1.0):                 # the factor multiplies the linear colour
        albedo = linear_to_srgb(srgb_to_linear(albedo) * factor).astype(np.float32)
    m = Material(str(spec.get("name") or "glb material"), albedo, normal=normal, roughness=rough, metallic=metal)
    m.roughness_factor = float(pbr.get("roughnessFactor", 1.0))
    m.metallic_factor = float(pbr.get("metallicFactor", 1.0))
    if isinstance(normal_info, dict):
        m.normal_scale = float(normal_info.get("scale", 1.0))
    sheen = (spec.get("extensions") or {}).get("KHR_materials_sheen")
    if isinstance(sheen, dict):
        m.sheen_color = tuple(float(v) for v in (sheen.get("sheenColorFactor") or [0.0, 0.0, 0.0])[:3])
        m.sheen_roughness = float(sheen.get("sheenRoughnessFactor", 0.0))
    return m


def _has_texture_transform(spec: dict) -> bool:
    return "KHR_texture_transform" in json.dumps(spec)


def _recorded_tiling(extras: dict, spec: dict) -> Optional[TilingTransform]:
    """The metric tile this project's export recorded for a panel (only where the textures tile with
    KHR_texture_transform: a baked material is an atlas at the mesh's UVs)."""
    tile = extras.get("tile_cm")
    if not _has_texture_transform(spec) or not (isinstance(tile, list) and len(tile) == 2):
        return None
    try:
        offset = extras.get("tile_offset_cm") or [0.0, 0.0]
        return TilingTransform(float(tile[0]), float(tile[1]), rotation_deg=float(extras.get("tile_rotation_deg", 0.0)),
                               offset_cm=(float(offset[0]), float(offset[1])))
    except (TypeError, ValueError):
        return None


def _with_normal_unturned(material: Material, angle: float) -> Material:
    """The material with its normal texels turned back by the tile angle (the export turned them by -angle
    for viewers that use the mesh tangents), so the shader's own turn gives the exported look again."""
    n = material.normal.astype(np.float64) * 2.0 - 1.0
    n[..., :2] = rotate2(n[..., :2], math.cos(angle), math.sin(angle))
    m = Material(material.name, material.albedo, normal=np.clip(n * 0.5 + 0.5, 0, 1).astype(np.float32),
                 roughness=material.roughness, metallic=material.metallic)
    for name in ("roughness_factor", "metallic_factor", "normal_scale", "sheen_color",
                 "sheen_roughness"):
        setattr(m, name, getattr(material, name))
    return m
