"""`fabricdiffusion render`: relit images of a garment wearing a texture set, headless through EGL."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from .cli_args import number, path, whole


def _pair(text: str) -> tuple[float, float]:
    parts = [p for p in text.replace("x", ",").split(",") if p]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected W,H or one number, got '{text}'")
    if len(values) == 1:
        values = values * 2
    if len(values) != 2 or not all(np.isfinite(values)) or min(values) <= 0 or max(values) > 1e5:
        raise argparse.ArgumentTypeError(f"expected two positive numbers W,H, got '{text}'")
    return values[0], values[1]


def _size(text: str) -> tuple[int, int]:
    w, h = _pair(text)
    if w > 8192 or h > 8192:
        raise argparse.ArgumentTypeError("render size is limited to 8192x8192")
    if w != int(w) or h != int(h) or w < 16 or h < 16:
        raise argparse.ArgumentTypeError(f"expected a size of whole pixels, at least 16x16, got '{text}'")
    return int(w), int(h)


def add_parser(sub) -> None:
    p = sub.add_parser("render", help="render a garment wearing a texture set under environment lights",
                       description="Render a garment wearing a texture set under one or more environments. "
                                   "With no options: the bundled T-shirt in Fabric048 under every bundled "
                                   "environment, written to out/renders/.")
    p.add_argument("--garment", type=path, help="OBJ/GLB/glTF/PLY garment (default: the bundled T-shirt)")
    p.add_argument("--units", help="garment units: m, dm, cm, mm, in (default: detected)")
    p.add_argument("--maps", type=path, help="texture-set folder: albedo/basecolor, normal, roughness, metallic (default: "
                                            "a .glb garment's own materials, else Fabric048)")
    p.add_argument("--env", action="append",
                   help="environment .hdr/.exr or bundled name; repeat for several; 'all' for every bundled one "
                        "(default: all)")
    p.add_argument("--tile-cm", type=_pair, help="tile width,height in cm on the garment (default: the size the maps "
                                                 "folder records in extract's meta.json or a texture set's JSON, else 8,8)")
    p.add_argument("--angle", type=number(-3600, 3600), default=0.0, help="tile rotation in degrees, on top of the grain line")
    p.add_argument("--turntable", type=whole(1, 720), default=1, help="number of views around the garment (default 1)")
    p.add_argument("--size", type=_size, default=(1024, 1024), help="image size WxH (default 1024x1024)")
    p.add_argument("--env-rotation", type=number(-3600, 3600), default=0.0, help="environment rotation in degrees")
    p.add_argument("--exposure", type=number(-20, 20), default=0.0, help="exposure in stops")
    p.add_argument("--tonemap", choices=["neutral", "aces", "none"], default="neutral")
    p.add_argument("--background", choices=["environment", "blurred", "color"], default="blurred")
    p.add_argument("--normal-dx", action="store_true", help="the normal map uses the DirectX convention")
    p.add_argument("--out", type=path, default="out/renders", help="a folder, or a .png/.exr file for a single image")
    p.set_defaults(run=run)


def run(args) -> int:
    from renderer.assets import DEFAULT_GARMENT, DEFAULT_MATERIAL, DEFAULT_TILE_CM, bundled_environments, resolve_environment
    from renderer.camera import orbit_camera
    from renderer.context import create_headless_context, describe
    from renderer.environment import load_environment
    from renderer.garment import load_garment
    from common.image_io import write_image
    from renderer.material import PanelLook, TilingTransform
    from renderer.render_settings import RenderSettings
    from renderer.scene_renderer import GarmentRenderer
    from renderer.texture_set import load_texture_set

    if args.turntable < 1 or args.turntable > 720:
        raise ValueError("--turntable takes 1 to 720 views")
    env_args = args.env or ["all"]
    env_paths = []
    for e in env_args:
        env_paths += bundled_environments() if e == "all" else [resolve_environment(e)]
    garment = load_garment(args.garment or DEFAULT_GARMENT, units=args.units)
    own_looks = None
    if args.garment and not args.maps and Path(args.garment).suffix.lower() == ".glb":
        from renderer.glb_materials import read_glb_looks
        own_looks, notes = read_glb_looks(args.garment, garment)
        for note in notes:
            print(f"note: {note}")
    material = load_texture_set(args.maps or DEFAULT_MATERIAL) if own_looks is None else own_looks[0].material
    if args.normal_dx:
        material.normal_convention = "directx"
    tile = args.tile_cm or (_recorded_tile_cm(args.maps) if args.maps else None) or DEFAULT_TILE_CM
    look = PanelLook(material, TilingTransform(tile[0], tile[1], args.angle))

    out = Path(args.out)
    images = len(env_paths) * args.turntable
    single_file = out.suffix.lower() in (".png", ".exr", ".jpg", ".tif", ".tiff")
    if single_file and images > 1:
        raise ValueError(f"--out {out} names one file but {images} images will be rendered; give a folder")

    ctx = create_headless_context()
    renderer = GarmentRenderer(ctx, *args.size)
    renderer.set_garment(garment)
    if own_looks is None:
        renderer.set_look_all(look)
    else:
        for i, panel_look in enumerate(own_looks):
            renderer.set_look(i, panel_look)
    linear = out.suffix.lower() == ".exr"
    settings = RenderSettings(exposure=args.exposure, tone_mapper="none" if linear else args.tonemap,
                              encode_srgb=not linear, env_rotation_deg=args.env_rotation,
                              background=args.background)
    wearing = (f"its own materials ({len({lk.material.name for lk in own_looks})})" if own_looks is not None
               else f"{material.name}, tiles {tile[0]:g}x{tile[1]:g} cm")
    print(f"rendering {garment.name} ({len(garment.faces):,} triangles, {len(garment.panels)} panels) in "
          f"{wearing}, on {describe(ctx)}")
    written = []
    t0 = time.perf_counter()
    for env_path in env_paths:
        renderer.set_environment(load_environment(env_path))
        for k in range(args.turntable):
            camera = orbit_camera(*garment.bounds, azimuth_deg=360.0 * k / args.turntable)
            image = renderer.render_image(camera, settings)
            if single_file:
                path = out
            else:
                suffix = f"_{k:03d}" if args.turntable > 1 else ""
                path = out / f"{garment.name}_{material.name}_{env_path.stem}{suffix}.png"
            write_image(path, image if linear else np.clip(image, 0, 1))
            written.append(path)
    dt = time.perf_counter() - t0
    where = out if single_file else out.resolve()
    print(f"wrote {len(written)} image{'s' * (len(written) != 1)} in {dt:.1f} s to {where}")
    return 0


def _recorded_tile_cm(folder):
    """The tile size in cm that a maps folder records: `extract`'s meta.json (tile_size_cm width/height) or
    an exported texture set's *_material.json (tile_size_cm [w, h]); None when it records none."""
    import json
    from pathlib import Path
    folder = Path(folder)
    if not folder.is_dir():
        return None
    for sidecar in [folder / "meta.json", *sorted(folder.glob("*_material.json"))]:
        try:
            size = (json.loads(sidecar.read_text(encoding="utf-8")).get("tile_size_cm") if sidecar.is_file()
                    else None)
        except (OSError, ValueError, AttributeError):
            continue
        if isinstance(size, dict):
            size = [size.get("width"), size.get("height")]
        if (isinstance(size, list) and len(size) == 2
                and all(isinstance(v, (int, float)) and 0.1 <= v <= 500 for v in size)):
            return float(size[0]), float(size[1])
    return None

