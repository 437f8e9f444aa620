"""What a panel wears: PBR maps (numpy, any size), a metric tiling transform and print decals.

Plain dataclasses so the app's document, the inference pipeline and the renderer pass them around without
GL objects. Colour maps are sRGB-encoded in [0, 1]; roughness, metallic and normals are linear.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

_ids = itertools.count(1)


def _as_float(image: np.ndarray, channels: int | None) -> np.ndarray:
    a = np.asarray(image)
    if a.dtype == np.uint8:
        a = a.astype(np.float32) / 255.0
    elif a.dtype == np.uint16:
        a = a.astype(np.float32) / 65535.0
    else:
        a = a.astype(np.float32, copy=False)
        if not np.isfinite(a).all():
            a = np.nan_to_num(a, nan=0.0)
    if a.ndim == 2:
        a = a[:, :, None]
    if a.ndim != 3 or a.shape[0] < 1 or a.shape[1] < 1:
        raise ValueError(f"expected an image array, got shape {np.shape(image)}")
    if channels is not None:
        if a.shape[2] == 1 and channels > 1:
            a = np.repeat(a, channels, axis=2)
        elif a.shape[2] < channels:          # e.g. RGB given where RGBA is wanted: opaque
            a = np.concatenate([a, np.ones((*a.shape[:2], channels - a.shape[2]), np.float32)], axis=2)
        a = a[:, :, :channels]
    return np.ascontiguousarray(np.clip(a, 0.0, 1.0))


def _finite(obj, *names: str) -> None:
    for name in names:
        value = np.asarray(getattr(obj, name), dtype=np.float64)
        if not np.isfinite(value).all():
            raise ValueError(f"{type(obj).__name__}.{name} must be finite, got {getattr(obj, name)}")


@dataclass
class Material:
    """A PBR texture set. Maps may differ in size; missing ones get their neutral value."""
    name: str
    albedo: np.ndarray                       # HxWx3 sRGB-encoded
    normal: np.ndarray | None = None         # HxWx3 encoded (n * 0.5 + 0.5)
    roughness: np.ndarray | None = None      # HxW linear
    metallic: np.ndarray | None = None       # HxW linear
    height: np.ndarray | None = None         # HxW in [0, 1], 0.5 = the mean surface (exported, not rendered)
    normal_convention: str = "opengl"        # 'opengl' (+Y = +V) or 'directx' (green flipped)
    normal_scale: float = 1.0
    roughness_factor: float = 1.0
    metallic_factor: float = 1.0
    default_roughness: float = 0.708         # the paper's mean fabric roughness, when no map is given
    # KHR_materials_sheen: the rim of light that fibres standing off the surface catch. Colour in linear RGB
    # (black: no sheen, the shader variant without it), roughness in [0, 1].
    sheen_color: tuple[float, float, float] = (0.0, 0.0, 0.0)
    sheen_roughness: float = 0.5
    uid: int = field(default_factory=lambda: next(_ids))  # identifies the maps for GPU caching

    def __post_init__(self):
        self.check_factors()
        if self.normal_convention not in ("opengl", "directx"):
            raise ValueError(f"normal_convention must be 'opengl' or 'directx', not '{self.normal_convention}'")
        self.albedo = _as_float(self.albedo, 3)
        self.normal = _as_float(self.normal, 3) if self.normal is not None else None
        self.roughness = (_as_float(self.roughness, 1)[:, :, 0] if self.roughness is not None
                          else np.full((1, 1), self.default_roughness, np.float32))
        self.metallic = (_as_float(self.metallic, 1)[:, :, 0] if self.metallic is not None
                         else np.zeros((1, 1), np.float32))
        self.height = _as_float(self.height, 1)[:, :, 0] if self.height is not None else None

    def check_factors(self) -> None:
        """ValueError unless the scalar factors are finite (they may be edited after construction)."""
        _finite(self, "normal_scale", "roughness_factor", "metallic_factor", "default_roughness",
                "sheen_color", "sheen_roughness")
        if np.shape(self.sheen_color) != (3,) or not all(0.0 <= float(c) <= 1.0 for c in self.sheen_color):
            raise ValueError(f"Material.sheen_color must be three values in [0, 1], got {self.sheen_color}")
        if not 0.0 <= float(self.sheen_roughness) <= 1.0:
            raise ValueError(f"Material.sheen_roughness must be in [0, 1], got {self.sheen_roughness}")

    @property
    def has_sheen(self) -> bool:
        return max(float(c) for c in self.sheen_color) > 0.0

    @staticmethod
    def solid(name: str, rgb=(0.8, 0.8, 0.8), roughness: float = 0.7, metallic: float = 0.0) -> "Material":
        return Material(name, np.full((1, 1, 3), rgb, np.float32), roughness=np.full((1, 1), roughness),
                        metallic=np.full((1, 1), metallic))


@dataclass
class TilingTransform:
    """How one tile of a material lies on a panel, in the panel's centimetre space (garment tools' terms)."""
    tile_width_cm: float = 10.0
    tile_height_cm: float = 10.0
    rotation_deg: float = 0.0
    offset_cm: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self):
        self.check()

    def check(self) -> None:
        """ValueError unless the sizes are positive and every value finite."""
        for name in ("tile_width_cm", "tile_height_cm"):
            value = float(getattr(self, name))
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be a positive number of centimetres, got {value}")
        _finite(self, "rotation_deg", "offset_cm")


@dataclass
class PrintDecal:
    """An RGBA print placed once on a panel (clipped, never repeated) over the fabric."""
    rgba: np.ndarray                          # HxWx4, sRGB colour, straight alpha
    center_cm: tuple[float, float] = (0.0, 0.0)   # in the panel's cm space (origin: UV bbox minimum)
    size_cm: tuple[float, float] = (10.0, 10.0)
    rotation_deg: float = 0.0
    opacity: float = 1.0
    roughness: float = 0.55                   # the paper's print pseudo-BRDF: U(0.4, 0.7)
    metallic: float = 0.0
    uid: int = field(default_factory=lambda: next(_ids))

    def __post_init__(self):
        self.rgba = _as_float(self.rgba, 4)
        self.check()

    def check(self) -> None:
        """ValueError unless the size is positive and every value finite."""
        if not np.isfinite(self.size_cm).all() or min(self.size_cm) <= 0:
            raise ValueError(f"print size must be positive centimetres, got {self.size_cm}")
        _finite(self, "center_cm", "rotation_deg", "opacity", "roughness", "metallic")

    @staticmethod
    def height_for_width(rgba: np.ndarray, width_cm: float) -> float:
        h, w = np.asarray(rgba).shape[:2]
        return width_cm * h / w


@dataclass
class PanelLook:
    """Everything a panel shows: its material, how it tiles, and up to four prints."""
    material: Material
    tiling: TilingTransform = field(default_factory=TilingTransform)
    prints: list[PrintDecal] = field(default_factory=list)

    MAX_PRINTS = 4
