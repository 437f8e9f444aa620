"""Reads a PBR texture-set folder whatever its naming scheme: ambientCG (Name_1K-JPG_Color, NormalGL,
NormalDX, Roughness, Metalness, Displacement), 3dtextures.me (Name_basecolor, normal, roughness, height;
or COLOR, NRM, ROUGH, DISP), cc0textures (col, rgh, disp), Blender/Substance exports (BaseColor, Normal,
Roughness, Metallic) and the project's own exports (albedo, normal, roughness, metallic)."""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from common.image_io import ImageReadError, linear_to_srgb, read_image, to_grey, to_rgb
from .material import Material

IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".exr", ".tif", ".tiff", ".hdr", ".tga", ".bmp", ".webp"}

# Map role -> filename tokens, most specific first. Tokens are compared after lower-casing and removing
# spaces, so 'Base Color' matches 'basecolor'.
ROLE_TOKENS = {
    "albedo": ("basecolor", "albedo", "diffuse", "color", "colour", "col", "diff"),
    "normal_gl": ("normalgl", "normal_gl", "nrmgl"),
    "normal_dx": ("normaldx", "normal_dx", "nrmdx"),
    "normal": ("normal", "nrm", "nor", "norm"),
    "roughness": ("roughness", "rough", "rgh"),
    "metallic": ("metallic", "metalness", "metal", "mtl"),
    "height": ("height", "displacement", "disp", "bump"),
    "ao": ("ambientocclusion", "occlusion", "ao", "occ"),
    "opacity": ("opacity", "alpha", "mask"),
}


class TextureSetError(ValueError):
    pass


@dataclass
class TextureSetFiles:
    folder: Path
    files: dict[str, Path]       # role -> file

    @property
    def normal_convention(self) -> str:
        return "directx" if "normal_dx" in self.files and "normal_gl" not in self.files else "opengl"


def _tokens(path: Path) -> list[str]:
    stem = path.stem.lower().replace(" ", "")
    return [t for t in re.split(r"[_\-.]+", stem) if t]


def find_texture_files(folder: str | Path) -> TextureSetFiles:
    folder = Path(folder)
    if not folder.is_dir():
        raise TextureSetError(f"{folder}: not a folder of texture maps")
    candidates = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file())
    files: dict[str, Path] = {}
    for role, tokens in ROLE_TOKENS.items():
        for token in tokens:
            hits = [p for p in candidates if token in _tokens(p) and p not in files.values()]
            if hits:
                # Prefer the shortest name: 'COLOR' over 'COLOR2', and 8-bit previews lose to nothing.
                files[role] = min(hits, key=lambda p: (len(p.name), p.name))
                break
    if "albedo" not in files:
        names = ", ".join(p.name for p in candidates) or "no images"
        raise TextureSetError(f"{folder}: no colour map found (looked for basecolor/albedo/color; found {names})")
    return TextureSetFiles(folder, files)


def load_texture_set(folder: str | Path, max_size: int | None = 2048) -> Material:
    """Load a texture-set folder as a Material (maps downsampled to max_size on their long side). A set this
    project exported (one *_material.json sidecar) is read by its sidecar, whatever its preset and format."""
    sidecar = _own_sidecar(Path(folder))
    if sidecar is not None:
        return _load_exported_set(sidecar, max_size)
    found = find_texture_files(folder)

    def read(role):
        path = found.files.get(role)
        if path is None:
            return None
        try:
            image = read_image(path)
        except ImageReadError as exc:
            raise TextureSetError(f"texture set {found.folder.name}: {exc}") from exc
        return _limit_size(image, max_size)

    albedo = to_rgb(read("albedo"))
    normal_role = next((r for r in ("normal_gl", "normal_dx", "normal") if r in found.files), None)
    normal = read(normal_role) if normal_role else None
    roughness = read("roughness")
    metallic = read("metallic")
    sheen = _recorded_sheen(found.folder / "meta.json")        # `fabricdiffusion extract`'s output
    return Material(
        name=found.folder.name,
        albedo=albedo,
        normal=to_rgb(normal) if normal is not None else None,
        roughness=to_grey(roughness) if roughness is not None else None,
        metallic=to_grey(metallic) if metallic is not None else None,
        normal_convention="directx" if normal_role == "normal_dx" else "opengl",
        **sheen,
    )


def _recorded_sheen(record) -> dict:
    """Material sheen arguments from a sidecar's {"sheen": {"color": [r, g, b], "roughness": r}} (a path or
    the parsed dict); {} when it records none or something unusable."""
    if not isinstance(record, dict):
        try:
            record = json.loads(Path(record).read_text(encoding="utf-8")) if Path(record).is_file() else {}
        except (OSError, UnicodeDecodeError, ValueError, RecursionError):
            return {}
    sheen = record.get("sheen") if isinstance(record, dict) else None
    if not isinstance(sheen, dict):
        return {}
    color, rough = sheen.get("color"), sheen.get("roughness", 0.5)
    if (isinstance(color, list) and len(color) == 3
            and all(isinstance(c, (int, float)) and 0.0 <= c <= 1.0 for c in color)
            and isinstance(rough, (int, float)) and 0.0 <= rough <= 1.0):
        return {"sheen_color": tuple(float(c) for c in color), "sheen_roughness": float(rough)}
    return {}


def _limit_size(image: np.ndarray, max_size: int | None) -> np.ndarray:
    if max_size is None or max(image.shape[:2]) <= max_size:
        return image
    import cv2

    h, w = image.shape[:2]
    s = max_size / max(h, w)
    out = cv2.resize(image, (max(1, round(w * s)), max(1, round(h * s))), interpolation=cv2.INTER_AREA)
    return out if out.ndim == 3 else out[:, :, None]


# ---- sets this project exported (app.export.texture_set) ----------------------------------------------

def _own_sidecar(folder: Path) -> Path | None:
    """The folder's one <name>_material.json written by this project's exporter, or None."""
    if not folder.is_dir():
        return None
    found = []
    for path in sorted(folder.glob("*_material.json")):
        try:
            info = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, ValueError, RecursionError):
            continue
        if isinstance(info, dict) and str(info.get("generator", "")).startswith("FabricDiffusion"):
            found.append(path)
    return found[0] if len(found) == 1 else None


def _load_exported_set(sidecar: Path, max_size: int | None) -> Material:
    """Undo the exporter's packing: its preset's channels, its colour space and its normal convention."""
    info = json.loads(sidecar.read_text(encoding="utf-8"))
    maps, spaces = info.get("maps") or {}, info.get("color_space") or {}
    folder = sidecar.parent

    def read(role):
        name = maps.get(role)
        if name is None:
            return None
        if not isinstance(name, str) or "/" in name or "\\" in name or name in ("", ".", ".."):
            raise TextureSetError(f"{sidecar.name}: map {role!r} must be a file name in the set's folder")
        try:
            return _limit_size(read_image(folder / name), max_size)
        except ImageReadError as exc:
            raise TextureSetError(f"texture set {folder.name}: {exc}") from exc

    color = read("base_color")
    if color is None:
        raise TextureSetError(f"{sidecar.name}: names no base colour map")
    albedo = to_rgb(color)
    if spaces.get("base_color") == "linear":
        albedo = linear_to_srgb(albedo)
    normal = read("normal")
    rough = metal = None
    if "roughness" in maps or "metallic" in maps:
        rough, metal = read("roughness"), read("metallic")
        rough = to_grey(rough) if rough is not None else None
        metal = to_grey(metal) if metal is not None else None
    elif "orm" in maps:
        orm = read("orm")
        rough, metal = orm[:, :, 1], orm[:, :, 2]
    elif "metallic_smoothness" in maps or "mask" in maps:
        packed = read("metallic_smoothness" if "metallic_smoothness" in maps else "mask")
        metal, rough = packed[:, :, 0], 1.0 - packed[:, :, 3]
    height = read("height")
    return Material(
        name=str(info.get("source") or info.get("name") or folder.name),
        albedo=albedo,
        normal=to_rgb(normal) if normal is not None else None,
        roughness=rough, metallic=metal,
        normal_convention="directx" if info.get("normal_convention") == "directx" else "opengl",
        height=to_grey(height) if height is not None else None,
        **_recorded_sheen(info),
    )
