"""`fabricdiffusion extract`: one photo region → a flat tileable texture set (or an RGBA print)."""

from __future__ import annotations

import argparse
import sys
import time

from .cli_args import number, path, whole


def add_parser(sub) -> None:
    p = sub.add_parser("extract", help="turn a photo region into a flat, tileable texture set or an RGBA print",
                       description="Flatten a box or a 4-point quad of a photo into a tileable texture and PBR "
                                   "maps (or, with --kind print, a print with a transparent background).")
    p.add_argument("photo", type=path, help="JPEG/PNG/TIFF/EXR photo")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--box", help="x,y,w,h in photo pixels")
    where.add_argument("--quad", help="x1,y1,...,x4,y4: four corners in photo pixels, any order")
    p.add_argument("--backend", choices=("analytic", "compact", "official"), default="analytic")
    p.add_argument("--checkpoint", type=path, help="weights folder (official: the diffusers pipelines; compact: a run)")
    p.add_argument("--kind", choices=("texture", "print"), default="texture")
    p.add_argument("--samples", type=whole(1, 16), default=3)
    p.add_argument("--seed", type=whole(0, 2 ** 63 - 1), default=0)
    p.add_argument("--steps", type=whole(1, 1000), default=20)
    p.add_argument("--guidance", type=number(0, 100), default=1.5, help="image guidance scale")
    p.add_argument("--alpha-rule", choices=("released", "paper"), default="released")
    p.add_argument("--alpha-threshold", type=number(0, 1), default=0.1)
    p.add_argument("--normal-strength", type=number(0, 100), default=1.0)
    p.add_argument("--pbr-estimator", choices=("auto", "analytic", "compact"), default="auto",
                   help="auto: analytic albedo; compact roughness, and the compact normal map where it "
                        "refines the analytic relief, where its weights are installed (each map from the "
                        "estimator that wins it on the dev set)")
    p.add_argument("--delighting", choices=("auto", "analytic", "learned"), default="auto",
                   help="how a texture crop's shading is removed: analytic (inference.delighting), learned (the "
                        "compact delighting network) or auto (learned where its weights are installed)")
    p.add_argument("--photo-white", type=number(0.05, 4),
                   help="the linear level at which the photo shows a white diffuse surface (its exposure): the "
                        "analytic texture is put in the flat render's light, where white is 1.0; 1 keeps the "
                        "photo's exposure (default: read from the photo, from the garment's lit level over the crop's; "
                        "inference.flat_light.PHOTO_WHITE where the garment is not found)")
    p.add_argument("--neutral", metavar="X,Y",
                   help="a photo pixel on something grey or white (a label, seam tape, a wall): the photo is white "
                        "balanced by its colour, the light's, before the texture is made (default: no white balance)")
    p.add_argument("--garment-width-cm", type=number(1, 1000),
                   help="the garment's width at the captured rows, for the tile size (default: an adult top)")
    p.add_argument("--garment", type=path,
                   help="the 3D garment in the photo (.obj, .glb, ...): the tile size then comes from matching its "
                        "silhouette to the photo's, with no width assumed")
    p.add_argument("--glb", type=path,
                   help="also write the garment (--garment, else the bundled tee) wearing the texture at its tile "
                        "size on every panel as this .glb (textures only)")
    p.add_argument("--no-scale", action="store_true", help="skip the tile-size estimate (no segmentation)")
    p.add_argument("--bits", type=int, choices=(8, 16), default=8)
    p.add_argument("--timings", action="store_true", help="print where the time went, stage by stage")
    p.add_argument("-o", "--out", type=path, required=True,
                   help="output folder (replaced as a whole: files of an earlier run there do not stay)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from inference.candidate_notes import candidate_notes
    from inference.extraction import ExtractOptions
    from inference.extraction_files import extraction_meta, write_extraction
    from inference.pipeline import extract, warm_up
    from inference.region import parse_box, parse_quad

    region = parse_box(args.box) if args.box is not None else parse_quad(args.quad)
    photo = args.photo
    neutral = None
    if args.neutral is not None:
        from inference.pipeline import load_photo
        from inference.white_balance import neutral_at
        x, y = _point(args.neutral)
        photo = load_photo(args.photo)
        neutral = tuple(float(v) for v in neutral_at(photo, x, y))
    options = ExtractOptions(backend=args.backend, kind=args.kind, samples=args.samples, seed=args.seed,
                             steps=args.steps, guidance=args.guidance, checkpoint=args.checkpoint,
                             alpha_rule=args.alpha_rule, alpha_threshold=args.alpha_threshold,
                             normal_strength=args.normal_strength, pbr_estimator=args.pbr_estimator,
                             delighting=args.delighting, neutral=neutral,
                             **({} if args.photo_white is None else {"photo_white": args.photo_white}))

    def progress(stage, done, total):
        if sys.stderr.isatty():
            sys.stderr.write(f"\r{stage}: {done}/{total}   ")
            sys.stderr.flush()

    if args.glb and args.kind != "texture":
        raise ValueError("--glb dresses the garment in a fabric: use it with --kind texture")
    warm_up(options)                 # torch and the models load while the photo is read
    profile = None
    if args.garment and not args.no_scale:
        from inference.garment_profile import garment_profile
        from renderer.garment import load_garment
        garment = load_garment(args.garment)
        profile = garment_profile(garment.positions, garment.faces)
    result = extract(photo, region, options, progress=progress, garment_width_cm=args.garment_width_cm,
                     estimate_scale=not args.no_scale, garment_profile=profile)
    t = time.perf_counter()
    meta = extraction_meta(result, options, str(args.photo), region)
    files = write_extraction(args.out, result, meta, bits=args.bits)
    result.timings["write"] = time.perf_counter() - t
    if sys.stderr.isatty():
        sys.stderr.write("\n")
    scale = result.tile_scale
    size = f"; tile {scale.width_cm:.3g} x {scale.height_cm:.3g} cm (±{scale.sigma_cm:.2g})" if scale else ""
    if result.info.get("tile_scale_skipped"):
        size = f"; no tile size: {result.info['tile_scale_skipped']}"
    if args.glb:
        size += f"; {_write_glb(args, result)}"
    if isinstance(result.info.get("garment_fit"), str):
        size += f"; {result.info['garment_fit']}"
    print(f"{len(files)} files in {args.out} ({options.backend}, confidence {result.confidence:.2f}{size})")
    if options.kind == "texture":
        for k, note in enumerate(candidate_notes(result.info)):
            print(f"  {'texture.png' if k == 0 else f'texture_{k}.png'}: {note}")
    if args.timings:
        stages = ", ".join(f"{k} {v:.3f}" for k, v in result.timings.items())
        print(f"timings (s): {stages}; total {sum(result.timings.values()):.3f}")
    return 0


def _write_glb(args, result) -> str:
    """The garment wearing the extracted texture (its PBR maps, at its tile size) on every panel, as a GLB."""
    from renderer.assets import DEFAULT_GARMENT, DEFAULT_TILE_CM
    from renderer.garment import load_garment
    from renderer.material import Material, PanelLook, TilingTransform

    from .export import export_glb
    from .scene_looks import material_from_maps
    garment = load_garment(args.garment or DEFAULT_GARMENT)
    maps = result.pbr
    material = material_from_maps("extracted", maps) if maps is not None else Material("extracted", result.texture)
    scale = result.tile_scale
    width, height = (scale.width_cm, scale.height_cm) if scale is not None else DEFAULT_TILE_CM
    look = PanelLook(material, TilingTransform(float(width), float(height)))
    report = export_glb(args.glb, garment, [look] * len(garment.panels), mode="auto")
    return f"{report.path} ({report.mode})"


def _point(text: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"--neutral {text}: expected x,y in photo pixels") from None
    return x, y
