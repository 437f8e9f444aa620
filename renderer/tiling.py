"""Where a panel's texel comes from: the centimetre mapping the shader applies (shaders/pbr.glsl's
tileCoordinates), in numpy, for everything that must agree with it pixel for pixel (GLB and texture-set
export, the UV baker, the app's print placement, the synthetic pairs' metric maps).

A panel's UV is first turned into centimetres on the cloth, measured from the panel's UV-box corner:
    cm = (uv - uv_min) * cm_per_uv
then into tile coordinates (one tile = [0, 1)^2), with the tile turned by its angle (the user's rotation plus
the panel's grain line) and shifted by its offset:
    t = R(angle) (cm - offset) / tile_size
"""

from __future__ import annotations

import math

import numpy as np

from .garment import Panel
from .material import TilingTransform


def rotate2(p: np.ndarray, c: float, s: float) -> np.ndarray:
    """pbr.glsl's rotate2(p, vec2(c, s)): (c x - s y, s x + c y)."""
    p = np.asarray(p)
    return np.stack([c * p[..., 0] - s * p[..., 1], s * p[..., 0] + c * p[..., 1]], axis=-1)


def tile_angle(panel: Panel, tiling: TilingTransform) -> float:
    """Radians the tile is turned by on this panel: its rotation plus the panel's grain line."""
    return math.radians(float(tiling.rotation_deg) + float(panel.grain_deg))


def panel_cm(uv, panel: Panel) -> np.ndarray:
    """UVs of this panel → centimetres on the cloth from the panel's UV-box corner (float64)."""
    return (np.asarray(uv, np.float64) - np.asarray(panel.uv_min, np.float64)) * float(panel.cm_per_uv)


def tile_coordinates(cm, panel: Panel, tiling: TilingTransform) -> np.ndarray:
    """Centimetres on the panel → tile coordinates (repeat every 1), as the shader samples the material."""
    a = tile_angle(panel, tiling)
    size = np.array([tiling.tile_width_cm, tiling.tile_height_cm], np.float64)
    return rotate2(np.asarray(cm, np.float64) - np.asarray(tiling.offset_cm, np.float64), math.cos(a), math.sin(a)) / size


def print_angle(panel: Panel, decal) -> float:
    """Radians a print is turned by on this panel (pbr.glsl's u_printRotation): its rotation less the panel's
    grain line. applyPrint turns panel cm by minus this angle, the opposite sense to a tile's turn, so
    subtracting the grain points the print's +y (its top: textures are uploaded bottom row first) up the
    garment at rotation 0, as the grain points a tile's +V."""
    return math.radians(float(decal.rotation_deg) - float(panel.grain_deg))


def print_coordinates(cm, panel: Panel, decal) -> np.ndarray:
    """pbr.glsl's applyPrint: the print's texture coordinates (0..1 inside it, +y towards its top row) of
    panel centimetres, p = R(-angle) (cm - centre) / size + 0.5."""
    a = print_angle(panel, decal)
    local = rotate2(np.asarray(cm, np.float64) - np.asarray(decal.center_cm, np.float64), math.cos(a), -math.sin(a))
    return local / np.asarray(decal.size_cm, np.float64) + 0.5

