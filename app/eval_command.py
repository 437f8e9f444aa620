"""`fabricdiffusion eval`: Markdown tables like the paper's, on a held-out synthetic split or a photo dev set
(a folder with cases.json, e.g. Blender Cycles renders): per material, at physical scale."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from common.atomic_files import write_text_atomic


def add_parser(sub) -> None:
    p = sub.add_parser("eval", help="score flattening backends and PBR estimators on a test split",
                       description="Print the paper-style tables (SSIM, MS-SSIM, FLIP, wrap-seam ratio, detail "
                                   "ratio, Portilla-Simoncelli distance, time; PBR MSE/SSIM) for the given "
                                   "backends.")
    p.add_argument("--data", required=True, help="a folder built by `fabricdiffusion synth --split test`, or a "
                                                 "photo set (a folder with cases.json)")
    p.add_argument("--backends", default="identity,analytic",
                   help="comma list of identity, periodic, mean-colour (baselines), analytic, compact, official; "
                        "analytic:learned (or :auto) runs the analytic backend with that delighting")
    p.add_argument("--pbr", default="flat prior,analytic", help="comma list of flat prior, analytic, compact, auto "
                                                               "('' to skip)")
    p.add_argument("--limit", type=int, help="evaluate only the first N pairs")
    p.add_argument("--skip", type=int, default=0, help="leave out the first N of those (e.g. the pairs a "
                                                       "closing note reports on, when tuning on the rest)")
    p.add_argument("--checkpoint", help="weights folder for compact/official")
    p.add_argument("--steps", type=int, default=20)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--guidance", type=float, default=1.5, help="image guidance of the diffusion backends "
                                                              "(1.5: the released recipe; 1 turns it off)")
    p.add_argument("--no-ps", action="store_true", help="skip the (slow) Portilla-Simoncelli distance")
    p.add_argument("--at-tile-extent", action="store_true",
                   help="show each texture at the extent its tile covers in the crop (as the garment shows it) "
                        "instead of resized to the pair size")
    p.add_argument("--json", help="also write the scores to this JSON file")
    p.add_argument("--neutral-from-environments", metavar="DIR",
                   help="photo sets: white balance each photo by the mean colour of its case's environment (a "
                        ".hdr/.exr named as its \"env\" under DIR), the neutral a designer would pick in it")
    p.add_argument("--garments", help="photo sets: a folder holding each case's garment as <name>.obj (or .glb, "
                                      ".gltf, .ply) at any depth, for the tile size from the garment in hand "
                                      "(e.g. assets/synth_data/garments for the Cycles dev set)")
    p.add_argument("--materials", help="photo sets: comma list of the materials to score (default: all)")
    p.add_argument("--sheet", help="photo sets: also write a contact sheet PNG (crop | output 2x2 | truth at "
                                   "extent | output at extent | albedo | normal | roughness), last method")
    p.add_argument("--delighting", action="store_true",
                   help="score delighting instead, in the crop frame against the pairs' albedo pass (a set built "
                        "with `synth --passes albedo`): none, analytic and, with a model in --checkpoint or "
                        "assets/models, learned")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    if args.delighting:
        return _run_delighting(args)
    from inference.evaluation.harness import BASELINES, evaluate
    backends = [b.strip() for b in args.backends.split(",") if b.strip()]
    known = {*BASELINES, "analytic", "compact", "official"}
    unknown = [b for b in backends if b not in known and not (b.startswith("analytic:") and
                                                                b.partition(":")[2] in ("analytic", "learned", "auto"))]
    if unknown:
        raise ValueError(f"unknown backends: {', '.join(unknown)} (choose from {', '.join(sorted(known))})")
    pbr = [p.strip() for p in args.pbr.split(",") if p.strip()]
    options = {"steps": args.steps, "seed": args.seed, "guidance": args.guidance}
    if args.checkpoint:
        options["checkpoint"] = args.checkpoint
    from inference.evaluation.photo_cases import is_photo_set
    if is_photo_set(args.data):
        from inference.evaluation.photo_cases import evaluate_photo_set
        report = evaluate_photo_set(args.data, backends, pbr, options=options, limit=args.limit,
                                    garments=_garment_profiles(args.garments, args.data) if args.garments else None,
                                    with_ps=not args.no_ps, sheet=args.sheet,
                                    materials=[m for m in (args.materials or "").split(",") if m] or None,
                                    neutrals=_environment_neutrals(args.neutral_from_environments, args.data)
                                    if args.neutral_from_environments else None)
    else:
        report = evaluate(args.data, backends, pbr, limit=args.limit, skip=args.skip, with_ps=not args.no_ps,
                          options=options, at_extent=args.at_tile_extent)
    print(report.markdown())
    if args.json:
        write_text_atomic(args.json, json.dumps(report.to_dict(), indent=1))
    return 0


def _run_delighting(args: argparse.Namespace) -> int:
    from inference.backends.compact import MODELS_DIR, is_installed
    from inference.evaluation.delighting_scores import evaluate_delighting
    folder = args.checkpoint or MODELS_DIR
    methods = ("none", "analytic") + (("learned",) if is_installed("delight", folder) else ())
    report = evaluate_delighting(args.data, methods, models_dir=folder, limit=args.limit)
    print(report.markdown())
    if args.json:
        write_text_atomic(args.json, json.dumps(report.to_dict(), indent=1))
    return 0


def _environment_neutrals(folder: str, data: str) -> dict:
    """Each case's environment (its "env", a file named so under folder at any depth) -> its mean colour."""
    from common.image_io import read_image
    from inference.evaluation.photo_cases import read_cases
    from inference.white_balance import environment_colour
    if not Path(folder).is_dir():
        raise ValueError(f"--neutral-from-environments {folder}: no such folder")
    names = sorted({str(c.record.get("env", "")) for c in read_cases(data)})
    neutrals, missing = {}, []
    for name in names:
        found = sorted(p for p in Path(folder).rglob(f"{name}*")
                       if p.suffix.lower() in (".hdr", ".exr") and p.stem.startswith(name))
        if not found:
            missing.append(name or "(none)")
            continue
        neutrals[name] = environment_colour(read_image(found[0]))
    if missing:
        raise ValueError(f"--neutral-from-environments {folder}: no .hdr or .exr for {', '.join(missing)}")
    return neutrals


def _garment_profiles(folder: str, data: str) -> dict:
    """name -> silhouette profile for every garment the photo set's cases name and the folder holds."""
    from pathlib import Path

    from inference.evaluation.photo_cases import read_cases
    from inference.garment_profile import garment_profile
    from renderer.garment import SUPPORTED_SUFFIXES, load_garment
    root = Path(folder)
    if not root.is_dir():
        raise ValueError(f"--garments {folder}: no such folder")
    names = {str(c.record.get("garment", "")) for c in read_cases(data)} - {""}
    files = {p.stem: p for p in sorted(root.rglob("*")) if p.suffix.lower() in SUPPORTED_SUFFIXES}
    missing = sorted(n for n in names if n not in files)
    if missing:
        raise ValueError(f"--garments {folder}: no file for {', '.join(missing)}")
    profiles = {}
    for name in sorted(names):
        garment = load_garment(files[name])
        profiles[name] = garment_profile(garment.positions, garment.faces)
    return profiles

