"""Exporting what the viewer shows: the textured garment as one glTF 2.0 binary (.glb), and a material's flat
tileable maps as a texture set named the way Blender, Unreal or Unity expect.

Why one module: both exports must reproduce the viewer's mapping exactly (shaders/pbr.glsl: panelCm,
tileCoordinates, the normal map turned with the tile, applyPrint), and both must be atomic, so a failed
export never leaves a partial file or a half-replaced set behind. The GLB is written by hand (json + struct):
no dependency beyond numpy and OpenCV.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import struct
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from common.atomic_files import atomic_folder, atomic_path

from renderer.garment import Garment, Panel
from common.image_io import linear_to_srgb, srgb_to_linear, write_image
from renderer.material import Material, PanelLook, PrintDecal, TilingTransform
from renderer.tiling import panel_cm, rotate2, tile_angle, tile_coordinates

MODES = ("auto", "transform", "baked")
PRESETS = ("blender", "unreal", "unity")
FLAT_NORMAL = np.array([0.5, 0.5, 1.0], np.float32)

# glTF enums
_FLOAT, _UINT = 5126, 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963
_REPEAT, _CLAMP_TO_EDGE = 10497, 33071
_LINEAR, _LINEAR_MIPMAP_LINEAR = 9729, 9987
_GLB_MAGIC, _JSON_CHUNK, _BIN_CHUNK = 0x46546C67, 0x4E4F534A, 0x004E4942

_TEMPORARY = re.compile(r"\.(.+)\.(tmp|old)-\d+-[0-9a-f]+")     # common.atomic_files' leftovers
MAX_FOLDER_FILES = 1000


class ExportError(ValueError):
    """An export that cannot be done; the message says why and what to do instead."""


@dataclass
class ExportReport:
    path: Path                   # the .glb file, or the texture-set folder
    mode: str                    # 'transform' / 'baked' for GLB, the preset for a texture set
    panels: int
    bytes: int                   # size of everything written
    warnings: list[str] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)


def khr_texture_transform(panel: Panel, tiling: TilingTransform) -> dict | None:
    """The KHR_texture_transform (offset, rotation, scale) that maps the panel's glTF texcoords (u, 1 - v) to
    the texcoords the viewer samples, or None when no such transform exists.

    Ours: t = S^-1 R(a) (k uv - k uv_min - offset), sampled at (t.x, 1 - t.y) in glTF's top-left image space.
    Conjugating by the v flip D = diag(1, -1) gives the linear part L = k S^-1 R(-a) on (u, 1 - v). KHR's is
    R_k(r) diag(sx, sy) with R_k(r) = [[cos r, sin r], [-sin r, cos r]]: the matrix the sample model
    (TextureTransformTest), Babylon.js, three.js and Blender implement; the spec's GLSL listing has the
    opposite sign (KhronosGroup/glTF#1563). L has that form only when its columns are orthogonal: square
    tiles, or a tile angle that is a multiple of 90 degrees.
    """
    k = float(panel.cm_per_uv)
    a = tile_angle(panel, tiling)
    c, s = math.cos(a), math.sin(a)
    inv_size = np.diag([1.0 / tiling.tile_width_cm, 1.0 / tiling.tile_height_cm])
    rot = np.array([[c, -s], [s, c]])
    flip = np.diag([1.0, -1.0])
    e = np.array([0.0, 1.0])
    lin = k * inv_size @ rot
    b = -inv_size @ rot @ (k * np.asarray(panel.uv_min, np.float64) + np.asarray(tiling.offset_cm, np.float64))
    L = flip @ lin @ flip
    offset = flip @ (lin @ e + b) + e
    col0, col1 = L[:, 0], L[:, 1]
    sx, sy = float(np.linalg.norm(col0)), float(np.linalg.norm(col1))
    if not (sx > 0 and sy > 0) or abs(float(col0 @ col1)) > 1e-7 * sx * sy:
        return None                                  # sheared: a shear of 1e-7 stays far below a texel
    r = -math.atan2(col0[1], col0[0])
    cr, sr = math.cos(r), math.sin(r)
    rebuilt = np.array([[cr, sr], [-sr, cr]]) @ np.diag([sx, sy])
    if np.abs(rebuilt - L).max() > 1e-6 * max(sx, sy):
        return None                                  # a reflection: cannot happen for positive sizes
    r = math.remainder(r, 2.0 * math.pi)
    return {"offset": [float(offset[0]), float(offset[1])], "rotation": float(r), "scale": [sx, sy]}


# --------------------------------------------------------------------------------------------------------
# Sampling like the GPU: bilinear, pixel centres at (i + 0.5) / size, textures uploaded bottom row first


def _bilinear(img: np.ndarray, x: np.ndarray, y: np.ndarray, wrap: bool) -> np.ndarray:
    """img HxWxC; x, y float pixel coordinates with pixel centres on integers, row 0 at the top."""
    h, w = img.shape[:2]
    x0f, y0f = np.floor(x), np.floor(y)
    fx, fy = (x - x0f).astype(np.float32)[:, None], (y - y0f).astype(np.float32)[:, None]
    x0, y0 = x0f.astype(np.int64), y0f.astype(np.int64)
    if wrap:
        x0, y0 = x0 % w, y0 % h
        x1, y1 = (x0 + 1) % w, (y0 + 1) % h
    else:
        x1, y1 = np.clip(x0 + 1, 0, w - 1), np.clip(y0 + 1, 0, h - 1)
        x0, y0 = np.clip(x0, 0, w - 1), np.clip(y0, 0, h - 1)
    top = img[y0, x0] * (1 - fx) + img[y0, x1] * fx
    bottom = img[y1, x0] * (1 - fx) + img[y1, x1] * fx
    return top * (1 - fy) + bottom * fy


def _sample(img: np.ndarray, t: np.ndarray, wrap: bool) -> np.ndarray:
    """texture(map, t) as the renderer sees it: t.y = 0 is the image's bottom row (rows uploaded reversed)."""
    h, w = img.shape[:2]
    return _bilinear(img, t[:, 0] * w - 0.5, (1.0 - t[:, 1]) * h - 0.5, wrap)


def _prefiltered(cache: dict, key, img: np.ndarray, texels_x: float, texels_y: float) -> np.ndarray:
    """The image reduced so one output texel covers about one source texel (what mip-mapping gives)."""
    fx, fy = max(texels_x, 1.0), max(texels_y, 1.0)
    if max(fx, fy) < 1.25:
        return img
    h, w = img.shape[:2]
    size = (max(1, round(w / fx)), max(1, round(h / fy)))
    ck = (key, size)
    if ck not in cache:
        out = cv2.resize(img, size, interpolation=cv2.INTER_AREA)
        cache[ck] = out if out.ndim == 3 else out[:, :, None]
    return cache[ck]


def _encode_normal(n: np.ndarray) -> np.ndarray:
    return n * 0.5 + 0.5


def _decode_normal(enc: np.ndarray) -> np.ndarray:
    return enc * 2.0 - 1.0


def _normalize(v: np.ndarray, fallback=(0.0, 0.0, 1.0)) -> np.ndarray:
    length = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(length > 1e-12, v / np.maximum(length, 1e-12), np.asarray(fallback, v.dtype))


# --------------------------------------------------------------------------------------------------------
# glTF binary


class _Glb:
    def __init__(self):
        self.bin = bytearray()
        self.views: list[dict] = []
        self.accessors: list[dict] = []

    def view(self, data: bytes, target: int | None = None) -> int:
        while len(self.bin) % 4:
            self.bin.append(0)
        v = {"buffer": 0, "byteOffset": len(self.bin), "byteLength": len(data)}
        if target is not None:
            v["target"] = target
        self.bin += data
        self.views.append(v)
        return len(self.views) - 1

    def accessor(self, array: np.ndarray, kind: str, indices: bool = False, minmax: bool = False) -> int:
        array = np.ascontiguousarray(array, np.uint32 if indices else np.float32)
        view = self.view(array.tobytes(), _ELEMENT_ARRAY_BUFFER if indices else _ARRAY_BUFFER)
        acc = {"bufferView": view, "componentType": _UINT if indices else _FLOAT,
               "count": int(len(array) if not indices else array.size), "type": kind}
        if minmax:
            acc["min"] = [float(x) for x in array.min(axis=0)]
            acc["max"] = [float(x) for x in array.max(axis=0)]
        self.accessors.append(acc)
        return len(self.accessors) - 1

    def blob(self, doc: dict) -> bytes:
        while len(self.bin) % 4:
            self.bin.append(0)
        doc["buffers"] = [{"byteLength": len(self.bin)}]
        doc["bufferViews"] = self.views
        doc["accessors"] = self.accessors
        try:
            text = json.dumps(doc, separators=(",", ":"), allow_nan=False).encode("utf-8")
        except ValueError as exc:
            raise ExportError(f"the garment or its looks hold a non-finite number ({exc})") from exc
        text += b" " * (-len(text) % 4)
        total = 12 + 8 + len(text) + 8 + len(self.bin)
        return b"".join([struct.pack("<III", _GLB_MAGIC, 2, total),
                         struct.pack("<II", len(text), _JSON_CHUNK), text,
                         struct.pack("<II", len(self.bin), _BIN_CHUNK), bytes(self.bin)])


def _png(pixels: np.ndarray) -> bytes:
    """8-bit PNG bytes of float [0, 1] (or uint8) RGB / grey pixels."""
    a = np.asarray(pixels)
    if a.dtype != np.uint8:
        a = np.round(np.clip(a, 0.0, 1.0) * 255.0).astype(np.uint8)
    if a.ndim == 3 and a.shape[2] == 3:
        a = a[:, :, ::-1]                                  # OpenCV writes BGR
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(a))
    if not ok:
        raise ExportError(f"could not encode a {a.shape} image as PNG")
    return buf.tobytes()


def _metallic_roughness(material: Material) -> np.ndarray:
    """glTF packing, as the renderer packs it: G = roughness, B = metallic (R unused: 1)."""
    rough, metal = material.roughness, material.metallic
    if rough.shape != metal.shape:
        h, w = max(rough.shape[0], metal.shape[0]), max(rough.shape[1], metal.shape[1])
        rough = cv2.resize(rough, (w, h), interpolation=cv2.INTER_LINEAR)
        metal = cv2.resize(metal, (w, h), interpolation=cv2.INTER_LINEAR)
    return np.stack([np.ones_like(rough), rough, metal], axis=-1)


def _panel_vertices(garment: Garment, panel: Panel):
    """The panel's own vertices (so a viewer's vertex count is the garment's) and its re-indexed triangles."""
    faces = garment.faces[panel.face_start:panel.face_start + panel.face_count].astype(np.int64)
    used, inverse = np.unique(faces.reshape(-1), return_inverse=True)
    return used, inverse.reshape(-1, 3)


def export_glb(path, garment: Garment, looks: list[PanelLook], mode: str = "auto", bake_size: int = 2048,
               normal_convention: str = "opengl") -> ExportReport:
    """Write the garment as it looks in the viewer to a .glb: one mesh, one primitive and one material per panel.

    mode 'transform' reuses each material's tile images with KHR_texture_transform (exact, small files; no
    prints, and each panel's tile must be square or turned by a multiple of 90 degrees); 'baked' renders every
    panel's look, prints included, into one albedo, one normal and one metallic-roughness atlas of
    bake_size^2 texels; 'auto' takes 'transform' when every panel allows it, else 'baked'.
    looks: one PanelLook per panel (or one for all). normal_convention: glTF 2.0 defines normal maps as
    OpenGL (+Y up); only 'opengl' is written.
    """
    path = Path(path)
    warnings: list[str] = []
    looks = _checked_inputs(path, garment, looks, mode, bake_size, normal_convention, warnings)
    if mode == "auto":
        reasons = _transform_obstacles(garment, looks)
        mode = "baked" if reasons else "transform"
        if reasons:
            warnings.append("baked rather than transform: " + "; ".join(reasons))
    elif mode == "transform":
        reasons = _transform_obstacles(garment, looks)
        if reasons:
            raise ExportError("cannot export with mode='transform': " + "; ".join(reasons)
                              + ". Use mode='baked' (or 'auto'), which bakes every panel into a texture atlas.")
    glb = _Glb()
    doc: dict = {"asset": {"version": "2.0", "generator": "FabricDiffusion app.export"},
                 "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0, "name": garment.name}],
                 "meshes": [{"name": garment.name, "primitives": []}],
                 "materials": [], "textures": [], "images": [], "samplers": []}
    if mode == "transform":
        _write_transform(glb, doc, garment, looks, warnings)
    else:
        _write_baked(glb, doc, garment, looks, int(bake_size), warnings)
    for key in ("textures", "images", "samplers"):
        if not doc[key]:
            del doc[key]
    size = _atomic_write(path, glb.blob(doc))
    return ExportReport(path, mode, len(garment.panels), size, warnings, [path])


def _checked_inputs(path, garment, looks, mode, bake_size, normal_convention, warnings) -> list[PanelLook]:
    if path.suffix.lower() != ".glb":
        raise ExportError(f"{path}: the export writes binary glTF; give the file a .glb suffix")
    if mode not in MODES:
        raise ExportError(f"mode must be one of {', '.join(MODES)}, not {mode!r}")
    if normal_convention != "opengl":
        raise ExportError(f"normal_convention {normal_convention!r}: glTF 2.0 defines normal maps as OpenGL "
                          "(+Y up) and importers convert on their side; for DirectX maps export a texture "
                          "set with preset='unreal'")
    if isinstance(bake_size, bool) or not isinstance(bake_size, (int, np.integer)) or not 16 <= bake_size <= 8192:
        raise ExportError(f"bake_size must be a whole number of texels between 16 and 8192, not {bake_size!r}")
    if not garment.panels or len(garment.faces) == 0:
        raise ExportError(f"garment '{garment.name}' has no triangles to export")
    looks = list(looks)
    if len(looks) == 1 and len(garment.panels) > 1:
        looks = looks * len(garment.panels)
    if len(looks) != len(garment.panels):
        raise ExportError(f"{len(looks)} looks for the {len(garment.panels)} panels of '{garment.name}' "
                          f"({', '.join(p.name for p in garment.panels)}): give one look per panel, or one for all")
    for panel, look in zip(garment.panels, looks):
        if not isinstance(look, PanelLook):
            raise ExportError(f"panel '{panel.name}': expected a PanelLook, got {type(look).__name__}")
        try:
            look.material.check_factors()
            look.tiling.check()
            for decal in look.prints:
                decal.check()
        except ValueError as exc:
            raise ExportError(f"panel '{panel.name}': {exc}") from exc
        if len(look.prints) > PanelLook.MAX_PRINTS:
            warnings.append(f"panel '{panel.name}' has {len(look.prints)} prints; like the viewer, the export "
                            f"keeps the first {PanelLook.MAX_PRINTS}")
    return looks


def _transform_obstacles(garment: Garment, looks: list[PanelLook]) -> list[str]:
    reasons = []
    for panel, look in zip(garment.panels, looks):
        if look.prints:
            reasons.append(f"panel '{panel.name}' has {len(look.prints)} print(s), which KHR_texture_transform "
                           "cannot place (a decal is clipped, not repeated)")
        elif khr_texture_transform(panel, look.tiling) is None:
            t = look.tiling
            reasons.append(f"panel '{panel.name}': a {t.tile_width_cm:g} x {t.tile_height_cm:g} cm tile at "
                           f"{t.rotation_deg + panel.grain_deg:.1f} degrees (rotation {t.rotation_deg:g} + grain "
                           f"{panel.grain_deg:.1f}) is sheared in UV space, which offset/rotation/scale cannot "
                           "express (it can for square tiles or multiples of 90 degrees)")
    return reasons


def _primitive(glb: _Glb, garment: Garment, panel: Panel, material_index: int, texcoords):
    """texcoords(used) -> the TEXCOORD_n arrays of the panel's own vertices."""
    used, faces = _panel_vertices(garment, panel)
    normals = _normalize(garment.normals[used].astype(np.float64), (0.0, 1.0, 0.0))
    tangents = garment.tangents[used].astype(np.float64)
    tangents[:, :3] = _normalize(tangents[:, :3], (1.0, 0.0, 0.0))
    tangents[:, 3] = np.where(tangents[:, 3] < 0, -1.0, 1.0)
    attributes = {"POSITION": glb.accessor(garment.positions[used], "VEC3", minmax=True),
                  "NORMAL": glb.accessor(normals, "VEC3"),
                  "TANGENT": glb.accessor(tangents, "VEC4")}
    for i, tc in enumerate(texcoords(used)):
        attributes[f"TEXCOORD_{i}"] = glb.accessor(tc, "VEC2")
    return {"attributes": attributes, "indices": glb.accessor(faces.reshape(-1), "SCALAR", indices=True),
            "material": material_index, "mode": 4}


def _add_sampler(doc: dict, wrap: int) -> int:
    doc["samplers"].append({"magFilter": _LINEAR, "minFilter": _LINEAR_MIPMAP_LINEAR, "wrapS": wrap, "wrapT": wrap})
    return len(doc["samplers"]) - 1


def _add_texture(glb: _Glb, doc: dict, name: str, png: bytes, sampler: int) -> int:
    doc["images"].append({"name": name, "mimeType": "image/png", "bufferView": glb.view(png)})
    doc["textures"].append({"sampler": sampler, "source": len(doc["images"]) - 1, "name": name})
    return len(doc["textures"]) - 1


def _panel_extras(panel: Panel, look: PanelLook) -> dict:
    t = look.tiling
    return {"panel": panel.name, "cm_per_uv": float(panel.cm_per_uv), "grain_deg": float(panel.grain_deg),
            "tile_cm": [float(t.tile_width_cm), float(t.tile_height_cm)], "tile_rotation_deg": float(t.rotation_deg),
            "tile_offset_cm": [float(t.offset_cm[0]), float(t.offset_cm[1])], "prints": len(look.prints),
            "source_material": look.material.name}


def _gltf_uv(uv: np.ndarray) -> np.ndarray:
    return np.column_stack([uv[:, 0], 1.0 - uv[:, 1]])


def _write_transform(glb: _Glb, doc: dict, garment: Garment, looks: list[PanelLook], warnings: list[str]):
    """Tile images once per material, KHR_texture_transform per panel. TEXCOORD_1 holds the transformed
    coordinates themselves, the fallback the extension's spec recommends for viewers without it.

    Normal maps: the viewer turns the sampled normal's xy back from the tile's axes into the panel's UV axes
    (pbr.glsl, sampleFabric). A glTF viewer does not: it uses the mesh tangents (along +U, +V) whatever the
    texture transform, so an unturned map would tilt its bumps by the tile angle. The normal texels are
    therefore turned here, once per distinct tile angle (a per-texel rotation keeps the map tileable)."""
    doc["extensionsUsed"] = ["KHR_texture_transform"]
    sampler = _add_sampler(doc, _REPEAT)
    shared: dict = {}
    uv = garment.uvs.astype(np.float64)
    turned = 0
    for i, (panel, look) in enumerate(zip(garment.panels, looks)):
        m = look.material
        a = tile_angle(panel, look.tiling)
        khr = khr_texture_transform(panel, look.tiling)
        if ("albedo", m.uid) not in shared:
            shared[("albedo", m.uid)] = _add_texture(glb, doc, f"{m.name}_baseColor", _png(m.albedo), sampler)
            shared[("mr", m.uid)] = _add_texture(glb, doc, f"{m.name}_metallicRoughness",
                                                 _png(_metallic_roughness(m)), sampler)

        def info(index):
            return {"index": index, "texCoord": 1, "extensions": {"KHR_texture_transform": {**khr, "texCoord": 0}}}

        pbr = {"baseColorFactor": [1.0, 1.0, 1.0, 1.0], "baseColorTexture": info(shared[("albedo", m.uid)]),
               "metallicRoughnessTexture": info(shared[("mr", m.uid)]),
               "roughnessFactor": float(m.roughness_factor), "metallicFactor": float(m.metallic_factor)}
        material = {"name": panel.name, "pbrMetallicRoughness": pbr, "doubleSided": True,
                    "extras": _panel_extras(panel, look)}
        if m.normal is not None:
            angle_key = round(math.remainder(a, 2 * math.pi), 9)
            key = ("normal", m.uid, angle_key)
            if key not in shared:
                needs_turn = abs(angle_key) > 1e-9 or m.normal_convention == "directx"
                pixels = _turned_normal_map(m, a) if needs_turn else m.normal
                turned += needs_turn
                shared[key] = _add_texture(glb, doc, f"{m.name}_normal_{math.degrees(angle_key):.2f}deg",
                                           _png(pixels), sampler)
            material["normalTexture"] = {**info(shared[key]), "scale": float(m.normal_scale)}
        doc["materials"].append(material)

        def texcoords(used, panel=panel, tiling=look.tiling):
            t = tile_coordinates(panel_cm(uv[used], panel), panel, tiling)
            return [_gltf_uv(uv[used]), _gltf_uv(t)]

        doc["meshes"][0]["primitives"].append(_primitive(glb, garment, panel, i, texcoords))
    if turned:
        warnings.append(f"{turned} normal map(s) written with their texels turned by the tile angle (and "
                        "converted to OpenGL), since glTF viewers do not turn tangents with a texture transform")


def _turned_normal_map(material: Material, angle: float) -> np.ndarray:
    """The tile's normal map in OpenGL convention with xy turned from the tile's axes into the panel's, as
    sampleFabric does after sampling (the map's length is kept, so normalTexture.scale still applies)."""
    n = _decode_normal(material.normal.astype(np.float64))
    if material.normal_convention == "directx":
        n[..., 1] = -n[..., 1]
    n[..., :2] = rotate2(n[..., :2], math.cos(angle), -math.sin(angle))
    return np.clip(_encode_normal(n), 0.0, 1.0).astype(np.float32)


# --------------------------------------------------------------------------------------------------------
# Baking


@dataclass
class _Layout:
    scale: np.ndarray      # per panel: atlas_uv = uv * scale + shift (uniform scale)
    shift: np.ndarray      # (P, 2)
    owner: np.ndarray      # NxN int16 panel index per texel, -1 for none; row 0 at the top (glTF v = 0)


def _rasterise(tri_uv: np.ndarray, n: int) -> np.ndarray:
    """Texels touched by the triangles (atlas UV, v up), conservative at the edges."""
    mask = np.zeros((n, n), np.uint8)
    shift = 4
    px = np.empty_like(tri_uv)
    px[..., 0] = tri_uv[..., 0] * n - 0.5
    px[..., 1] = (1.0 - tri_uv[..., 1]) * n - 0.5
    fixed = np.round(px * (1 << shift)).astype(np.int32)
    for tri in fixed:
        cv2.fillConvexPoly(mask, tri.reshape(3, 1, 2), 1, lineType=cv2.LINE_8, shift=shift)
    return mask.astype(bool)


def _owners(garment: Garment, scale, shift, n) -> tuple[np.ndarray, int, int]:
    owner = np.full((n, n), -1, np.int16)
    overlap = covered = 0
    for i, panel in enumerate(garment.panels):
        faces = garment.faces[panel.face_start:panel.face_start + panel.face_count]
        tri = garment.uvs[faces].astype(np.float64) * scale[i] + shift[i]
        mask = _rasterise(tri, n)
        overlap += int((mask & (owner >= 0)).sum())
        owner[mask] = i
        covered += int(mask.sum())
    return owner, overlap, covered


def _layout(garment: Garment, n: int, pad: int, warnings: list[str]) -> _Layout:
    """The garment's own UVs when they fit [0, 1] without panels overlapping; the same layout scaled into
    [0, 1] when only the range is off; else each panel repacked (shelf packing at one texel density in cm)."""
    count = len(garment.panels)
    uv = garment.uvs.astype(np.float64)
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    if (lo >= -1e-6).all() and (hi <= 1 + 1e-6).all():
        scale, shift, note = np.ones(count), np.zeros((count, 2)), None
    else:
        s = 1.0 / max(float((hi - lo).max()), 1e-12)
        scale, shift = np.full(count, s), np.tile(-lo * s, (count, 1))
        note = f"the garment's UVs span {lo.round(3).tolist()} to {hi.round(3).tolist()}; scaled into the atlas"
    owner, overlap, covered = _owners(garment, scale, shift, n)
    if overlap > max(16, 0.005 * covered):
        warnings.append(f"panels overlap in UV space ({100.0 * overlap / max(covered, 1):.0f}% of their texels); "
                        "each panel was given its own region of the atlas, so the file's TEXCOORD_0 differs "
                        "from the garment's UVs")
        scale, shift = _pack(garment, pad / n)
        owner, _, _ = _owners(garment, scale, shift, n)
    elif note:
        warnings.append(note + " (the file's TEXCOORD_0 is the scaled layout)")
    return _Layout(scale, shift, owner)


def _pack(garment: Garment, gap: float) -> tuple[np.ndarray, np.ndarray]:
    """Shelf-pack the panels' UV boxes, each sized in centimetres, at the largest common texel density."""
    sizes = np.array([(p.uv_max - p.uv_min) * p.cm_per_uv for p in garment.panels], np.float64)
    sizes = np.maximum(sizes, 1e-6)
    order = np.argsort(-sizes[:, 1], kind="stable")

    def place(s):
        x = y = shelf = 0.0
        spots = {}
        for i in order:
            w, h = sizes[i] * s + 2 * gap
            if x + w > 1.0 and x > 0:
                x, y, shelf = 0.0, y + shelf, 0.0
            spots[i] = (x + gap, y + gap)
            x, shelf = x + w, max(shelf, h)
            if x > 1.0 + 1e-12:
                return None
        return spots if y + shelf <= 1.0 + 1e-12 else None

    low, high = 0.0, 1.0 / float(sizes.max())
    for _ in range(50):
        mid = 0.5 * (low + high)
        low, high = (mid, high) if place(mid) is not None else (low, mid)
    spots = place(low)
    if spots is None:
        raise ExportError(f"{len(sizes)} panels do not fit one atlas with padding; raise bake_size")
    scale = np.array([p.cm_per_uv * low for p in garment.panels])
    shift = np.array([np.array(spots[i]) - garment.panels[i].uv_min * scale[i] for i in range(len(garment.panels))])
    return scale, shift


def _write_baked(glb: _Glb, doc: dict, garment: Garment, looks: list[PanelLook], n: int, warnings: list[str]):
    pad = max(2, n // 128)
    layout = _layout(garment, n, pad, warnings)
    albedo = np.zeros((n, n, 3), np.float32)        # sRGB-encoded
    normal = np.zeros((n, n, 3), np.float32)        # unit tangent-space vectors
    rm = np.zeros((n, n, 2), np.float32)            # roughness, metallic
    cache: dict = {}
    for i, (panel, look) in enumerate(zip(garment.panels, looks)):
        ys, xs = np.nonzero(layout.owner == i)
        if len(ys) == 0:
            warnings.append(f"panel '{panel.name}' covers no texel at bake_size {n}; raise bake_size")
            continue
        atlas_uv = np.column_stack([(xs + 0.5) / n, 1.0 - (ys + 0.5) / n])
        uv = (atlas_uv - layout.shift[i]) / layout.scale[i]
        texel_cm = panel.cm_per_uv / (layout.scale[i] * n)
        c, nrm, r, m = _bake_look(uv, panel, look, texel_cm, cache)
        albedo[ys, xs], normal[ys, xs], rm[ys, xs, 0], rm[ys, xs, 1] = linear_to_srgb(c), nrm, r, m
    covered = layout.owner >= 0
    normal_enc = _encode_normal(normal)
    _pad_islands([albedo, normal_enc, rm], covered, pad)
    mr = np.concatenate([np.ones((n, n, 1), np.float32), rm], axis=2)
    sampler = _add_sampler(doc, _CLAMP_TO_EDGE)
    tex_albedo = _add_texture(glb, doc, "baked_baseColor", _png(albedo), sampler)
    tex_normal = _add_texture(glb, doc, "baked_normal", _png(normal_enc), sampler)
    tex_mr = _add_texture(glb, doc, "baked_metallicRoughness", _png(mr), sampler)
    uv = garment.uvs.astype(np.float64)
    for i, (panel, look) in enumerate(zip(garment.panels, looks)):
        pbr = {"baseColorFactor": [1.0, 1.0, 1.0, 1.0], "baseColorTexture": {"index": tex_albedo},
               "metallicRoughnessTexture": {"index": tex_mr}, "roughnessFactor": 1.0, "metallicFactor": 1.0}
        doc["materials"].append({"name": panel.name, "pbrMetallicRoughness": pbr, "doubleSided": True,
                                 "normalTexture": {"index": tex_normal, "scale": 1.0},
                                 "extras": _panel_extras(panel, look)})
        doc["meshes"][0]["primitives"].append(_primitive(
            glb, garment, panel, i, lambda used, i=i: [_gltf_uv(uv[used] * layout.scale[i] + layout.shift[i])]))


def _bake_look(uv: np.ndarray, panel: Panel, look: PanelLook, texel_cm: float, cache: dict):
    """pbr.glsl's sampleFabric and applyPrint at the given panel UVs: linear albedo, unit tangent-space normal
    (normal_scale applied), roughness and metallic (factors applied)."""
    m, t = look.material, look.tiling
    cm = panel_cm(uv, panel)
    tc = tile_coordinates(cm, panel, t)
    a = tile_angle(panel, t)

    def tile_map(role, img):
        h, w = img.shape[:2]
        return _prefiltered(cache, (role, m.uid), img,
                            texel_cm * w / t.tile_width_cm, texel_cm * h / t.tile_height_cm)

    key = ("albedo_linear", m.uid)
    if key not in cache:
        cache[key] = srgb_to_linear(m.albedo)
    color = _sample(tile_map("albedo", cache[key]), tc, wrap=True)
    if m.normal is not None:
        n = _decode_normal(_sample(tile_map("normal", m.normal), tc, wrap=True))
        if m.normal_convention == "directx":
            n[:, 1] = -n[:, 1]
        n[:, :2] *= m.normal_scale
        n[:, :2] = rotate2(n[:, :2], math.cos(a), -math.sin(a))
        n = _normalize(n)
    else:
        n = np.tile(np.array([0.0, 0.0, 1.0], np.float32), (len(uv), 1))
    rough = np.clip(_sample(tile_map("roughness", m.roughness[:, :, None]), tc, True)[:, 0] * m.roughness_factor, 0, 1)
    metal = np.clip(_sample(tile_map("metallic", m.metallic[:, :, None]), tc, True)[:, 0] * m.metallic_factor, 0, 1)
    for d in look.prints[:PanelLook.MAX_PRINTS]:
        _apply_print(d, panel, cm, texel_cm, cache, color, n, rough, metal)
    return color, n, rough, metal


def _apply_print(d: PrintDecal, panel: Panel, cm, texel_cm, cache, color, n, rough, metal):
    b = math.radians(float(d.rotation_deg) + float(panel.grain_deg))
    local = rotate2(cm - np.asarray(d.center_cm, np.float64), math.cos(b), -math.sin(b))
    p = local / np.asarray(d.size_cm, np.float64) + 0.5
    inside = np.all((p >= 0.0) & (p <= 1.0), axis=1)
    if not inside.any():
        return
    key = ("print_linear", d.uid)
    if key not in cache:
        cache[key] = np.concatenate([srgb_to_linear(d.rgba[:, :, :3]), d.rgba[:, :, 3:]], axis=2)
    img = cache[key]
    h, w = img.shape[:2]
    img = _prefiltered(cache, ("print", d.uid), img, texel_cm * w / d.size_cm[0], texel_cm * h / d.size_cm[1])
    rgba = _sample(img, p[inside], wrap=False)
    alpha = (rgba[:, 3] * float(np.clip(d.opacity, 0.0, 1.0)))[:, None]
    color[inside] = color[inside] * (1 - alpha) + rgba[:, :3] * alpha
    rough[inside] = rough[inside] * (1 - alpha[:, 0]) + d.roughness * alpha[:, 0]
    metal[inside] = metal[inside] * (1 - alpha[:, 0]) + d.metallic * alpha[:, 0]
    flat = np.array([0.0, 0.0, 1.0])
    n[inside] = _normalize(n[inside] * (1 - alpha) + flat * alpha)


def _pad_islands(images: list[np.ndarray], covered: np.ndarray, pixels: int) -> None:
    """Extend each island by `pixels` texels with its nearest edge texel and fill the rest with the mean, so
    bilinear and mip-mapped lookups near an island's edge do not pull in background."""
    from scipy import ndimage

    if not covered.any() or covered.all():
        return
    distance, (iy, ix) = ndimage.distance_transform_edt(~covered, return_indices=True)
    ring = (distance > 0) & (distance <= pixels)
    far = distance > pixels
    for img in images:
        mean = img[covered].mean(axis=0)
        img[ring] = img[iy[ring], ix[ring]]
        img[far] = mean


# --------------------------------------------------------------------------------------------------------
# Texture sets


_PRESET_FILES = {
    "blender": ("opengl", {"base_color": "{name}_BaseColor", "normal": "{name}_Normal",
                           "roughness": "{name}_Roughness", "metallic": "{name}_Metallic"}),
    "unreal": ("directx", {"base_color": "T_{name}_BC", "normal": "T_{name}_N", "orm": "T_{name}_ORM"}),
    "unity": ("opengl", {"base_color": "{name}_Albedo", "normal": "{name}_Normal",
                         "metallic_smoothness": "{name}_MetallicSmoothness"}),
}
_CHANNELS = {"orm": "R = ambient occlusion (1), G = roughness, B = metallic; import without sRGB",
             "metallic_smoothness": "RGB = metallic, A = smoothness (1 - roughness); import without sRGB",
             "normal": "tangent space, encoded n * 0.5 + 0.5"}
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9 _.\-]{0,99}$")


def export_texture_set(folder, name: str, material: Material, preset: str = "blender", bits: int = 8,
                       fmt: str = "png", normal_convention: str | None = None,
                       tile_size_cm: tuple[float, float] | None = None) -> ExportReport:
    """Write one material's flat tileable maps, named for a tool, plus <name>_material.json.

    blender: <name>_BaseColor, _Normal (OpenGL, +Y up), _Roughness, _Metallic (grey).
    unreal:  T_<name>_BC, T_<name>_N (DirectX: green flipped), T_<name>_ORM (R = AO = 1, G = roughness,
             B = metallic).
    unity:   <name>_Albedo, <name>_Normal (OpenGL), <name>_MetallicSmoothness (RGB = metallic,
             A = smoothness = 1 - roughness).
    normal_convention ('opengl' / 'directx') overrides the preset's. fmt 'png' writes bits 8 or 16; 'exr'
    writes half floats with the colour map LINEAR (decoded from sRGB); the other maps are linear data in
    every format, normals encoded n * 0.5 + 0.5. The material's roughness/metallic factors and normal_scale
    are applied to the maps, so the files look as the viewer shows the material; missing maps get their
    defaults (flat normal, material.default_roughness, metallic 0). tile_size_cm goes into the JSON as the
    size one tile should have on the cloth. The set is written to a hidden folder first and moved in only
    when complete, so an existing set is never half-replaced.
    """
    folder = Path(folder)
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise ExportError(f"texture set name {name!r}: use letters, digits, spaces, '_', '-' or '.', starting "
                          "with a letter or digit (no folders), at most 100 characters")
    if preset not in PRESETS:
        raise ExportError(f"preset must be one of {', '.join(PRESETS)}, not {preset!r}")
    try:
        material.check_factors()
    except ValueError as exc:
        raise ExportError(f"texture set {name!r}: {exc}") from exc
    if fmt not in ("png", "exr"):
        raise ExportError(f"fmt must be 'png' or 'exr', not {fmt!r}")
    if bits not in (8, 16) or isinstance(bits, bool):
        raise ExportError(f"bits must be 8 or 16, not {bits!r}")
    if normal_convention not in (None, "opengl", "directx"):
        raise ExportError(f"normal_convention must be 'opengl', 'directx' or None (the preset's), "
                          f"not {normal_convention!r}")
    if not isinstance(material, Material):
        raise ExportError(f"expected a Material, got {type(material).__name__}")
    if tile_size_cm is not None:
        tile_size_cm = tuple(float(v) for v in tile_size_cm)
        if len(tile_size_cm) != 2 or not all(np.isfinite(v) and v > 0 for v in tile_size_cm):
            raise ExportError(f"tile_size_cm must be two positive centimetre values, not {tile_size_cm!r}")
    default_convention, names = _PRESET_FILES[preset]
    convention = normal_convention or default_convention
    maps = _texture_set_maps(material, preset, convention, linear_color=(fmt == "exr"))
    files = {role: f"{pattern.format(name=name)}.{fmt}" for role, pattern in names.items()}
    info = {"name": name, "source": material.name, "preset": preset, "format": fmt,
            "bits": 16 if fmt == "exr" else bits, "sample_format": "half float" if fmt == "exr" else f"uint{bits}",
            "normal_convention": convention, "maps": files,
            "color_space": {role: ("linear" if role != "base_color" or fmt == "exr" else "sRGB") for role in files},
            "channels": {files[r]: _CHANNELS[r] for r in files if r in _CHANNELS},
            "tile_size_cm": list(tile_size_cm) if tile_size_cm else None,
            "applied": {"roughness_factor": float(material.roughness_factor),
                        "metallic_factor": float(material.metallic_factor),
                        "normal_scale": float(material.normal_scale)},
            "generator": "FabricDiffusion app.export"}
    json_name = f"{name}_material.json"
    written = _atomic_set(folder, name, [(files[r], maps[r]) for r in files], bits,
                          (json_name, json.dumps(info, indent=2, allow_nan=False) + "\n"))
    total = sum(p.stat().st_size for p in written)
    return ExportReport(folder, preset, 0, total, [], written)


def _texture_set_maps(material: Material, preset: str, convention: str, linear_color: bool) -> dict:
    h, w = material.albedo.shape[:2]

    def full(img):   # 1x1 defaults take the colour map's size
        return np.broadcast_to(img, (h, w) + img.shape[2:]).copy() if img.shape[:2] == (1, 1) else img

    color = srgb_to_linear(material.albedo) if linear_color else material.albedo
    if material.normal is None:
        n = np.broadcast_to(np.array([0.0, 0.0, 1.0]), (h, w, 3)).copy()
    else:
        n = _decode_normal(material.normal.astype(np.float64))
        if material.normal_convention == "directx":
            n[..., 1] = -n[..., 1]
        n[..., :2] *= material.normal_scale
        n = _normalize(n)
    if convention == "directx":
        n[..., 1] = -n[..., 1]
    rough = full(np.clip(material.roughness * material.roughness_factor, 0, 1).astype(np.float32))
    metal = full(np.clip(material.metallic * material.metallic_factor, 0, 1).astype(np.float32))
    if rough.shape != metal.shape:
        rh, rw = max(rough.shape[0], metal.shape[0]), max(rough.shape[1], metal.shape[1])
        rough = cv2.resize(rough, (rw, rh), interpolation=cv2.INTER_LINEAR)
        metal = cv2.resize(metal, (rw, rh), interpolation=cv2.INTER_LINEAR)
    maps = {"base_color": color, "normal": np.clip(_encode_normal(n), 0, 1).astype(np.float32)}
    if preset == "blender":
        maps.update(roughness=rough, metallic=metal)
    elif preset == "unreal":
        maps["orm"] = np.stack([np.ones_like(rough), rough, metal], axis=-1)
    else:
        maps["metallic_smoothness"] = np.stack([metal, metal, metal, 1.0 - rough], axis=-1)
    return maps


def _atomic_set(folder: Path, name: str, images: list, bits: int, text_file: tuple[str, str]) -> list[Path]:
    """The folder with this set's files new and everything else as it was, swapped in as a whole.

    A staging folder beside `folder` gets the new files plus links to the folder's other files (other sets,
    anything else of the user's), minus the files an earlier set of this name listed in its JSON; then one
    exchange (common.atomic_files.atomic_folder) puts it in place. A failure or a kill at any moment leaves
    the folder as it was or as it is meant to be, never old and new maps mixed."""
    created = [p for p in [folder, *folder.parents] if not p.exists()]
    if folder.exists() and (not folder.is_dir() or folder.is_symlink()):
        raise ExportError(f"{folder}: not a folder")
    old_files = _set_files(folder, text_file[0])
    kept = []
    if folder.is_dir():
        kept = [e for e in folder.iterdir() if e.name not in old_files and not _TEMPORARY.match(e.name)]
        if any(e.is_dir() and not e.is_symlink() for e in kept) or len(kept) > MAX_FOLDER_FILES:
            raise ExportError(f"{folder}: holds folders or more than {MAX_FOLDER_FILES} files; choose a folder "
                              "for texture sets (it is rewritten as a whole, with the other files kept)")
    ok = False
    try:
        with atomic_folder(folder) as staging:
            for entry in kept:
                if entry.is_symlink():
                    os.symlink(os.readlink(entry), staging / entry.name)
                else:
                    _link_or_copy(entry, staging / entry.name)
            staged = []
            for file_name, pixels in images:
                write_image(staging / file_name, pixels, bits)
                staged.append(file_name)
            (staging / text_file[0]).write_text(text_file[1], encoding="utf-8")
            staged.append(text_file[0])
            if not all((staging / f).is_file() for f in staged):
                raise OSError("a staged file went missing")
        ok = True
        return [folder / f for f in staged]
    except (OSError, ValueError) as exc:
        raise ExportError(f"{folder}: writing texture set '{name}' failed, nothing was changed "
                          f"({exc.strerror if isinstance(exc, OSError) and exc.strerror else exc})") from exc
    finally:
        if not ok:
            _remove_created(created)


def _set_files(folder: Path, json_name: str) -> set[str]:
    """The files an earlier set of this name wrote: its JSON and the maps it lists."""
    try:
        info = json.loads((folder / json_name).read_text(encoding="utf-8"))
        maps = info.get("maps", {}) if isinstance(info, dict) else {}
        names = {v for v in maps.values() if isinstance(v, str) and "/" not in v and v not in ("", ".", "..")}
    except (OSError, UnicodeDecodeError, ValueError, RecursionError):
        names = set()
    return names | {json_name}


def _link_or_copy(source, dest) -> None:
    try:
        os.link(source, dest, follow_symlinks=False)
    except OSError:
        shutil.copy2(source, dest, follow_symlinks=False)


def _remove_created(created: list[Path]) -> None:
    for p in created:                 # deepest first
        try:
            p.rmdir()
        except OSError:
            pass


# --------------------------------------------------------------------------------------------------------


def _atomic_write(path: Path, blob: bytes) -> int:
    """Write to a temporary file beside `path`, then rename it over; on failure nothing is left behind, and
    the temporaries of a killed earlier export are removed (common.atomic_files)."""
    parent = path.parent
    if not parent.is_dir():
        raise ExportError(f"{path}: the folder {parent} does not exist")
    if path.is_dir():
        raise ExportError(f"{path}: is a folder; give a file name ending in .glb")
    try:
        with atomic_path(path, durable=True) as tmp:
            with open(tmp, "wb") as f:
                f.write(blob)
    except PermissionError as exc:
        raise ExportError(f"{path}: cannot write in {parent} ({exc.strerror or exc})") from exc
    except OSError as exc:
        raise ExportError(f"{path}: write failed, the file was not changed ({exc.strerror or exc})") from exc
    return len(blob)
