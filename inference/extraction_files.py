"""Writes an Extraction as a texture-set folder: texture.png (+ texture_k.png for the other samples),
albedo/normal/roughness/metallic.png, print.png (RGBA) for prints, meta.json.

All files are first written into a hidden staging folder beside the output, which then replaces the output
folder as a whole, so a failure, a cancel or a kill never leaves a half-written set, never damages the set
already there, and never leaves an earlier run's extra candidates beside a meta.json that does not list them.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from common.atomic_files import atomic_folder

from .extraction import Extraction, ExtractOptions
from .jsonable import jsonable


def _sheen_record(pbr) -> dict:
    """The sheen prior of the maps (inference.sheen_prior), as KHR_materials_sheen factors."""
    from .sheen_prior import sheen_prior
    color, roughness = sheen_prior(pbr.albedo, pbr.roughness)
    return {"color": [round(c, 4) for c in color], "roughness": round(roughness, 4)}


def extraction_meta(result: Extraction, options: ExtractOptions, source: str | None, region) -> dict:
    scale = result.tile_scale
    return {
        "source": source,
        "region": {"kind": region.kind, "corners_px": jsonable(np.round(region.corners(), 2))},
        "options": jsonable({k: getattr(options, k) for k in ("backend", "kind", "samples", "seed", "steps",
                                                              "guidance", "alpha_rule", "alpha_threshold",
                                                              "normal_strength", "pbr_estimator", "photo_white",
                                                              "neutral")}),
        "pbr_estimated_by": None if result.pbr is None else result.pbr.estimator,
        "sheen": None if result.pbr is None else _sheen_record(result.pbr),
        "chosen": result.chosen,
        "candidates": len(result.candidates),
        "confidence": round(float(result.confidence), 4),
        "tile_size_cm": None if scale is None else {"width": round(scale.width_cm, 3),
                                                    "height": round(scale.height_cm, 3),
                                                    "sigma": round(scale.sigma_cm, 3), "method": scale.method,
                                                    "garment_width_cm": round(scale.garment_width_cm, 2)},
        "timings_s": {k: round(v, 4) for k, v in result.timings.items()},
        "info": jsonable(result.info, max_array=64),
        "normal_convention": "opengl",
    }


def write_extraction(out: str | Path, result: Extraction, meta: dict, bits: int = 8) -> list[Path]:
    """The set as the folder `out`, replaced as a whole (common.atomic_files.atomic_folder): no file of an
    earlier run stays beside the new ones. A folder that holds anything but an earlier extraction is refused."""
    from common.image_io import write_image
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"{out}: is a file; give a folder for the texture set")
    if out.is_dir() and any(out.iterdir()) and not (out / "meta.json").is_file():
        raise ValueError(f"{out}: the folder holds other files and no earlier extraction (meta.json); "
                         "choose an empty or new folder")
    names = []
    with atomic_folder(out) as staging:

        def put(name, pixels, b=bits, data=False):
            write_image(staging / name, pixels, bits=b, data=data)
            names.append(name)

        put("texture.png", result.texture)
        others = [c for i, c in enumerate(result.candidates) if i != result.chosen]
        for k, candidate in enumerate(others, start=1):
            put(f"texture_{k}.png", candidate)
        if result.pbr is not None:
            put("albedo.png", result.pbr.albedo)
            put("normal.png", result.pbr.normal, data=True)      # data maps: no sRGB tag
            put("roughness.png", result.pbr.roughness, data=True)
            put("metallic.png", result.pbr.metallic, data=True)
            if result.pbr.height is not None:
                put("height.png", result.pbr.height, 16, data=True)
        if result.print_rgba is not None:
            put("print.png", result.print_rgba)
        (staging / "meta.json").write_text(json.dumps(meta, indent=1, allow_nan=False))
        names.append("meta.json")
    return [out / n for n in names]
