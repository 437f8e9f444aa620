"""`fabricdiffusion export`: a saved project's garment as a GLB and its fabrics as texture sets, with no window
(batch and render-farm use); the same writers as the app's File > Export."""

from __future__ import annotations

import argparse

from .cli_args import path, whole


def add_parser(sub) -> None:
    p = sub.add_parser("export", help="export a saved project's garment (GLB) and fabrics (texture sets)",
                       description="Write a project's textured garment as a GLB and/or each fabric capture as a "
                                   "texture set named for Blender, Unreal or Unity.")
    p.add_argument("project", type=path, help="a project folder saved by the app (holds project.json)")
    p.add_argument("--glb", type=path, help="write the garment with its materials and prints to this .glb")
    p.add_argument("--mode", choices=("auto", "transform", "baked"), default="auto",
                   help="GLB tiling: KHR_texture_transform per panel, one baked atlas, or auto (transform where "
                        "it is exact)")
    p.add_argument("--bake-size", type=int, choices=(1024, 2048, 4096), default=2048)
    p.add_argument("--texture-set", type=path, help="write every finished fabric as a texture set, and every print "
                                                    "as a decal (RGBA and its size in cm), in this folder")
    p.add_argument("--capture", help="only this fabric (its name in the app, e.g. 'Fabric 1')")
    # app.export.texture_set.PRESETS (named here: importing the export package would slow every command)
    p.add_argument("--preset", choices=("blender", "unreal", "unity", "unity_hdrp", "gltf"), default="blender")
    p.add_argument("--size", type=int, choices=(0, 512, 1024, 2048, 4096), default=1024,
                   help="texture-set map size in px (0: the maps' own size)")
    p.add_argument("--format", choices=("png", "exr"), default="png")
    p.add_argument("--bits", type=whole(8, 16), default=8, help="PNG bits per channel: 8 or 16")
    p.add_argument("--directx", action="store_true", help="DirectX normal maps whatever the preset")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from renderer.assets import DEFAULT_GARMENT, DEFAULT_MATERIAL
    from renderer.garment import load_garment
    from renderer.texture_set import load_texture_set

    from .export import export_glb, export_print_decal, export_texture_set
    from .project_files import contained_file, read_project
    from .scene_looks import SceneLooks, print_rgba_for_capture, print_width_cm, worn_tile_cm

    if not args.glb and not args.texture_set:
        raise ValueError("nothing to export: give --glb OUT.glb and/or --texture-set FOLDER")
    if args.bits not in (8, 16):
        raise ValueError(f"--bits must be 8 or 16, not {args.bits}")
    folder = Path(args.project)
    doc, store = read_project(folder)
    garment = load_garment(contained_file(folder, doc.garment, "garment") if doc.garment else DEFAULT_GARMENT)
    looks = SceneLooks(load_texture_set(DEFAULT_MATERIAL))
    if args.glb:
        report = export_glb(args.glb, garment, looks.looks(doc, store, [p.name for p in garment.panels]),
                            mode=args.mode, bake_size=args.bake_size)
        print(f"{report.path} ({report.mode}, {report.bytes / 1e6:.1f} MB)")
        for warning in report.warnings:
            print(f"  {warning}")
    if args.texture_set:
        fabrics = [c for c in doc.captures if c.kind == "texture" and (args.capture is None or c.name == args.capture)]
        ready = [c for c in fabrics if looks.material(doc, store, c.id) is not looks.default_material]
        prints = [(c, print_rgba_for_capture(c, store)) for c in doc.captures
                  if c.kind == "print" and (args.capture is None or c.name == args.capture)]
        prints = [(c, rgba) for c, rgba in prints if rgba is not None]
        if not ready and not prints:
            which = f"named '{args.capture}'" if args.capture else "in the project"
            raise ValueError(f"no finished fabric or print capture {which} to export")
        for c, rgba in prints:
            report = export_print_decal(args.texture_set, c.name.replace(" ", "_"), rgba, print_width_cm(doc, c.id))
            print(f"{c.name}: print decal in {report.path}")
        for c in ready:
            report = export_texture_set(args.texture_set, c.name.replace(" ", "_"), looks.material(doc, store, c.id),
                                        preset=args.preset, bits=args.bits, fmt=args.format,
                                        normal_convention="directx" if args.directx else None,
                                        tile_size_cm=worn_tile_cm(doc, c.id), size=args.size or None)
            print(f"{c.name}: {len(report.files)} files in {report.path} ({args.preset})")
    return 0
