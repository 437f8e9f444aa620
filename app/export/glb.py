"""The textured garment as one glTF 2.0 binary (.glb), written by hand (json + struct): one mesh, one
primitive and one material per panel, with the tiling as KHR_texture_transform or the looks baked into an
atlas (uv_bake.py). Written atomically: a failed export leaves the previous file."""

from __future__ import annotations

import json
import math
import struct
from pathlib import Path

import cv2
import numpy as np

from common.atomic_files import atomic_path
from renderer.garment import Garment, Panel
from renderer.material import Material, PanelLook, TilingTransform
from renderer.tiling import panel_cm, rotate2, tile_angle, tile_coordinates

from .report import ExportError, ExportReport
from .sampling import decode_normal, encode_normal, normalize
from .uv_bake import bake_atlas

MODES = ("auto", "transform", "baked")

# glTF enums
_FLOAT, _UINT = 5126, 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963
_REPEAT, _CLAMP_TO_EDGE = 10497, 33071
_LINEAR, _LINEAR_MIPMAP_LINEAR = 9729, 9987
_GLB_MAGIC, _JSON_CHUNK, _BIN_CHUNK = 0x46546C67, 0x4E4F534A, 0x004E4942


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
    normals = normalize(garment.normals[used].astype(np.float64), (0.0, 1.0, 0.0))
    tangents = garment.tangents[used].astype(np.float64)
    tangents[:, :3] = normalize(tangents[:, :3], (1.0, 0.0, 0.0))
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
        _add_sheen(doc, material, m)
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


def _add_sheen(doc: dict, material: dict, m: Material) -> None:
    """KHR_materials_sheen with the material's factors (no textures: the sheen is one colour per material)."""
    if not m.has_sheen:
        return
    material.setdefault("extensions", {})["KHR_materials_sheen"] = {
        "sheenColorFactor": [float(c) for c in m.sheen_color], "sheenRoughnessFactor": float(m.sheen_roughness)}
    used = doc.setdefault("extensionsUsed", [])
    if "KHR_materials_sheen" not in used:
        used.append("KHR_materials_sheen")


def _turned_normal_map(material: Material, angle: float) -> np.ndarray:
    """The tile's normal map in OpenGL convention with xy turned from the tile's axes into the panel's, as
    sampleFabric does after sampling (the map's length is kept, so normalTexture.scale still applies)."""
    n = decode_normal(material.normal.astype(np.float64))
    if material.normal_convention == "directx":
        n[..., 1] = -n[..., 1]
    n[..., :2] = rotate2(n[..., :2], math.cos(angle), -math.sin(angle))
    return np.clip(encode_normal(n), 0.0, 1.0).astype(np.float32)


def _write_baked(glb: _Glb, doc: dict, garment: Garment, looks: list[PanelLook], n: int, warnings: list[str]):
    layout, albedo, normal_enc, mr = bake_atlas(garment, looks, n, warnings)
    sampler = _add_sampler(doc, _CLAMP_TO_EDGE)
    tex_albedo = _add_texture(glb, doc, "baked_baseColor", _png(albedo), sampler)
    tex_normal = _add_texture(glb, doc, "baked_normal", _png(normal_enc), sampler)
    tex_mr = _add_texture(glb, doc, "baked_metallicRoughness", _png(mr), sampler)
    uv = garment.uvs.astype(np.float64)
    for i, (panel, look) in enumerate(zip(garment.panels, looks)):
        pbr = {"baseColorFactor": [1.0, 1.0, 1.0, 1.0], "baseColorTexture": {"index": tex_albedo},
               "metallicRoughnessTexture": {"index": tex_mr}, "roughnessFactor": 1.0, "metallicFactor": 1.0}
        material = {"name": panel.name, "pbrMetallicRoughness": pbr, "doubleSided": True,
                    "normalTexture": {"index": tex_normal, "scale": 1.0}, "extras": _panel_extras(panel, look)}
        _add_sheen(doc, material, look.material)
        doc["materials"].append(material)
        doc["meshes"][0]["primitives"].append(_primitive(
            glb, garment, panel, i, lambda used, i=i: [_gltf_uv(uv[used] * layout.scale[i] + layout.shift[i])]))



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
