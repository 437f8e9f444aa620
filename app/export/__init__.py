"""Exporting what the viewer shows: the textured garment as one glTF 2.0 binary (.glb), and a material's flat
tileable maps as a texture set named the way Blender, Unreal or Unity expect.

Why one module: both exports must reproduce the viewer's mapping exactly (shaders/pbr.glsl: panelCm,
tileCoordinates, the normal map turned with the tile, applyPrint), and both must be atomic, so a failed
export never leaves a partial file or a half-replaced set behind. The GLB is written by hand (json + struct):
no dependency beyond numpy and OpenCV.

glb.py writes the GLB (tiling as KHR_texture_transform, or an atlas baked by uv_bake.py); texture_set.py
writes the texture sets; sampling.py samples textures as the GPU does, for both.
"""

from .glb import MODES, export_glb, khr_texture_transform
from .report import ExportError, ExportReport
from .texture_set import PRESETS, export_print_decal, export_texture_set

__all__ = ["MODES", "PRESETS", "ExportError", "ExportReport", "export_glb", "export_print_decal",
           "export_texture_set", "khr_texture_transform"]
