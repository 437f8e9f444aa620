"""A material's flat tileable maps as a texture set named the way Blender, Unreal or Unity expect, with a JSON
sidecar; the folder is rewritten as a whole (one exchange), so a set is never half-replaced."""

from __future__ import annotations

import json
import os
import re
import shutil
from pathlib import Path

import cv2
import numpy as np

from common.atomic_files import atomic_folder
from common.image_io import srgb_to_linear, write_image
from renderer.material import Material

from .occlusion import occlusion_from_height
from .report import ExportError, ExportReport
from .sampling import decode_normal, encode_normal, normalize

PRESETS = ("blender", "unreal", "unity", "unity_hdrp", "gltf")
SIZES = (512, 1024, 2048, 4096)           # power-of-two map sizes a texture set can be written at
_TEMPORARY = re.compile(r"\.(.+)\.(tmp|old)-\d+-[0-9a-f]+")     # common.atomic_files' leftovers
MAX_FOLDER_FILES = 1000



_PRESET_FILES = {
    "blender": ("opengl", {"base_color": "{name}_BaseColor", "normal": "{name}_Normal",
                           "roughness": "{name}_Roughness", "metallic": "{name}_Metallic"}),
    "unreal": ("directx", {"base_color": "T_{name}_BC", "normal": "T_{name}_N", "orm": "T_{name}_ORM"}),
    "unity": ("opengl", {"base_color": "{name}_Albedo", "normal": "{name}_Normal",
                         "metallic_smoothness": "{name}_MetallicSmoothness"}),
    "unity_hdrp": ("opengl", {"base_color": "{name}_BaseMap", "normal": "{name}_Normal", "mask": "{name}_MaskMap"}),
    # glTF 2.0's own maps: occlusion, roughness and metallic packed in R, G, B, as occlusionTexture and
    # metallicRoughnessTexture may share one image.
    "gltf": ("opengl", {"base_color": "{name}_baseColor", "normal": "{name}_normal",
                        "orm": "{name}_occlusionRoughnessMetallic"}),
}
_HEIGHT_NAMES = {"blender": "{name}_Height", "unreal": "T_{name}_H", "unity": "{name}_Height",
                 "unity_hdrp": "{name}_Height", "gltf": "{name}_height"}
# A separate occlusion map where the preset has no packed channel for it (Unreal's ORM and HDRP's mask map do).
_OCCLUSION_NAMES = {"blender": "{name}_AO", "unity": "{name}_Occlusion"}
_CHANNELS = {"height": "grey height, 0.5 = the mean surface; import without sRGB",
             "occlusion": "grey ambient occlusion (1 = open), from the height map; import without sRGB",
             "orm": "R = ambient occlusion (from the height map; 1 without one), G = roughness, B = metallic; "
                    "import without sRGB",
             "mask": "HDRP mask map: R = metallic, G = ambient occlusion (1 without a height map), B = detail "
                     "mask (1), A = smoothness (1 - roughness); import without sRGB",
             "metallic_smoothness": "RGB = metallic, A = smoothness (1 - roughness); import without sRGB",
             "normal": "tangent space, encoded n * 0.5 + 0.5"}
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9 _.\-]{0,99}$")


def export_texture_set(folder, name: str, material: Material, preset: str = "blender", bits: int = 8,
                       fmt: str = "png", normal_convention: str | None = None,
                       tile_size_cm: tuple[float, float] | None = None, size: int | None = None) -> ExportReport:
    """Write one material's flat tileable maps, named for a tool, plus <name>_material.json.

    blender: <name>_BaseColor, _Normal (OpenGL, +Y up), _Roughness, _Metallic (grey).
    unreal:  T_<name>_BC, T_<name>_N (DirectX: green flipped), T_<name>_ORM (R = AO = 1, G = roughness,
             B = metallic).
    unity:   <name>_Albedo, <name>_Normal (OpenGL), <name>_MetallicSmoothness (RGB = metallic,
             A = smoothness = 1 - roughness).
    unity_hdrp: <name>_BaseMap, <name>_Normal (OpenGL), <name>_MaskMap (R = metallic, G = ambient occlusion,
             B = detail mask 1, A = smoothness).
    With a height map, ambient occlusion comes from it (app.export.occlusion): in Unreal's ORM red and the
    HDRP mask map's green, else as <name>_AO (Blender) or <name>_Occlusion (Unity); 1 without one.
    normal_convention ('opengl' / 'directx') overrides the preset's. fmt 'png' writes bits 8 or 16; 'exr'
    writes half floats with the colour map LINEAR (decoded from sRGB); the other maps are linear data in
    every format, normals encoded n * 0.5 + 0.5. The material's roughness/metallic factors and normal_scale
    are applied to the maps, so the files look as the viewer shows the material; missing maps get their
    defaults (flat normal, material.default_roughness, metallic 0); a material with a height map also gets
    <name>_Height (T_<name>_H for Unreal), linear grey. tile_size_cm goes into the JSON as the
    size one tile should have on the cloth. size (512, 1024, 2048 or 4096) resamples every map to size x size
    with wrap-around filtering, so it still tiles exactly and engines get a power-of-two texture with mipmaps;
    the JSON records the source pixels behind it (None keeps the maps' own size). The set is written to a hidden folder first and moved in only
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
    if size is not None and (isinstance(size, bool) or size not in SIZES):
        raise ExportError(f"size must be one of {', '.join(map(str, SIZES))} (or none for the maps' own), not {size!r}")
    default_convention, names = _PRESET_FILES[preset]
    convention = normal_convention or default_convention
    maps = _texture_set_maps(material, preset, convention, linear_color=(fmt == "exr"))
    if material.height is not None:                  # the relief the normal map was made from, for displacement
        maps["height"] = np.clip(material.height, 0.0, 1.0).astype(np.float32)
        names = {**names, "height": _HEIGHT_NAMES[preset]}
        if preset in _OCCLUSION_NAMES:
            maps["occlusion"] = _occlusion(material, maps["base_color"].shape[:2])
            names = {**names, "occlusion": _OCCLUSION_NAMES[preset]}
    source_px = [int(material.albedo.shape[1]), int(material.albedo.shape[0])]
    if size is not None:
        maps = {role: _resampled(role, image, size) for role, image in maps.items()}
    files = {role: f"{pattern.format(name=name)}.{fmt}" for role, pattern in names.items()}
    info = {"name": name, "source": material.name, "preset": preset, "format": fmt,
            "bits": 16 if fmt == "exr" else bits, "sample_format": "half float" if fmt == "exr" else f"uint{bits}",
            "normal_convention": convention, "maps": files,
            "color_space": {role: ("linear" if role != "base_color" or fmt == "exr" else "sRGB") for role in files},
            "channels": {files[r]: _CHANNELS[r] for r in files if r in _CHANNELS},
            "tile_size_cm": list(tile_size_cm) if tile_size_cm else None,
            "sheen": ({"color": [float(c) for c in material.sheen_color], "roughness": float(material.sheen_roughness),
                       "color_space": "linear", "what": "KHR_materials_sheen / Principled BSDF sheen"}
                      if material.has_sheen else None),
            "size_px": [int(maps["base_color"].shape[1]), int(maps["base_color"].shape[0])], "source_px": source_px,
            "applied": {"roughness_factor": float(material.roughness_factor),
                        "metallic_factor": float(material.metallic_factor),
                        "normal_scale": float(material.normal_scale)},
            "generator": "FabricDiffusion app.export"}
    json_name = f"{name}_material.json"
    written = _atomic_set(folder, name, [(files[r], maps[r], r != "base_color") for r in files], bits,
                          (json_name, json.dumps(info, indent=2, allow_nan=False) + "\n"))
    total = sum(p.stat().st_size for p in written)
    return ExportReport(folder, preset, 0, total, [], written)


def export_print_decal(folder, name: str, rgba: np.ndarray, width_cm: float) -> ExportReport:
    """A print as its own decal set: <name>_Decal.png (sRGB colour, straight alpha) and <name>_decal.json with
    its size in cm on the garment, so a print can be placed in another tool at the size the app gives it.
    Written into the folder as a whole, like a texture set."""
    folder = Path(folder)
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise ExportError(f"decal name {name!r}: use letters, digits, spaces, '_', '-' or '.', starting with a "
                          "letter or digit (no folders), at most 100 characters")
    pixels = np.asarray(rgba, np.float32)
    if pixels.ndim != 3 or pixels.shape[2] != 4 or min(pixels.shape[:2]) < 1 or not np.isfinite(pixels).all():
        raise ExportError(f"decal {name!r}: expected finite HxWx4 RGBA pixels, got shape {pixels.shape}")
    width_cm = float(width_cm)
    if not np.isfinite(width_cm) or width_cm <= 0:
        raise ExportError(f"decal {name!r}: width must be a positive number of cm, not {width_cm!r}")
    h, w = pixels.shape[:2]
    image = f"{name}_Decal.png"
    info = {"name": name, "kind": "print decal", "maps": {"decal": image}, "color_space": {"decal": "sRGB"},
            "alpha": "straight", "size_cm": [round(width_cm, 3), round(width_cm * h / w, 3)], "size_px": [w, h],
            "generator": "FabricDiffusion app.export"}
    written = _atomic_set(folder, name, [(image, np.clip(pixels, 0, 1), False)], 8,
                          (f"{name}_decal.json", json.dumps(info, indent=2, allow_nan=False) + "\n"))
    return ExportReport(folder, "decal", 0, sum(p.stat().st_size for p in written), [], written)


def _resampled(role: str, image: np.ndarray, size: int) -> np.ndarray:
    """A map at size x size, resampled with wrap-around filtering (inference.lattice.resize_periodic) so the
    tile stays a tile; normals renormalised after it."""
    from inference.lattice import resize_periodic
    out = np.clip(resize_periodic(np.asarray(image, np.float32), (size, size)), 0.0, 1.0)
    if role == "normal":
        out = np.clip(encode_normal(normalize(decode_normal(out.astype(np.float64)))), 0, 1).astype(np.float32)
    return out.astype(np.float32)


def _texture_set_maps(material: Material, preset: str, convention: str, linear_color: bool) -> dict:
    h, w = material.albedo.shape[:2]

    def full(img):   # 1x1 defaults take the colour map's size
        return np.broadcast_to(img, (h, w) + img.shape[2:]).copy() if img.shape[:2] == (1, 1) else img

    color = srgb_to_linear(material.albedo) if linear_color else material.albedo
    if material.normal is None:
        n = np.broadcast_to(np.array([0.0, 0.0, 1.0]), (h, w, 3)).copy()
    else:
        n = decode_normal(material.normal.astype(np.float64))
        if material.normal_convention == "directx":
            n[..., 1] = -n[..., 1]
        n[..., :2] *= material.normal_scale
        n = normalize(n)
    if convention == "directx":
        n[..., 1] = -n[..., 1]
    rough = full(np.clip(material.roughness * material.roughness_factor, 0, 1).astype(np.float32))
    metal = full(np.clip(material.metallic * material.metallic_factor, 0, 1).astype(np.float32))
    if rough.shape != metal.shape:
        rh, rw = max(rough.shape[0], metal.shape[0]), max(rough.shape[1], metal.shape[1])
        rough = cv2.resize(rough, (rw, rh), interpolation=cv2.INTER_LINEAR)
        metal = cv2.resize(metal, (rw, rh), interpolation=cv2.INTER_LINEAR)
    maps = {"base_color": color, "normal": np.clip(encode_normal(n), 0, 1).astype(np.float32)}
    if preset == "blender":
        maps.update(roughness=rough, metallic=metal)
    elif preset in ("unreal", "gltf"):
        maps["orm"] = np.stack([_occlusion(material, rough.shape), rough, metal], axis=-1)
    elif preset == "unity_hdrp":
        maps["mask"] = np.stack([metal, _occlusion(material, rough.shape), np.ones_like(rough), 1.0 - rough], axis=-1)
    else:
        maps["metallic_smoothness"] = np.stack([metal, metal, metal, 1.0 - rough], axis=-1)
    return maps


def _occlusion(material: Material, shape: tuple[int, int]) -> np.ndarray:
    """Ambient occlusion at `shape` from the material's height map; 1 everywhere without one."""
    if material.height is None:
        return np.ones(shape, np.float32)
    ao = occlusion_from_height(material.height)
    if ao.shape != tuple(shape):
        ao = cv2.resize(ao, (shape[1], shape[0]), interpolation=cv2.INTER_LINEAR)
    return ao.astype(np.float32)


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
            for file_name, pixels, is_data in images:
                write_image(staging / file_name, pixels, bits, data=is_data)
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
