"""The fuzz suite: every case of cases.py in a forked subprocess with a timeout, each outcome sorted into

    clean     the input was refused with one clear line (a ValueError/OSError family message, or the CLI's
              exit status 2 with no traceback)
    accepted  the input was valid and the result checks out (finite pixels, unit normals, consistent files)
    crash     any other exception, a traceback, a death by signal, a multi-line message, or code that ran
              from a file (a sentinel appeared)
    hang      the timeout passed
    garbage   exit 0 / a return, but the result is wrong (NaN pixels, a black normal map, a file outside the
              folder read or copied, stale files beside a new set)

    make fuzz                                   # all of them (about 1,000), table per category
    PYTHONPATH=. .venv/bin/python tests/fuzz/fuzz.py --scale 0.05 --seed 3     # a short subset

Exit status 1 when anything crashed, hung or gave garbage.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import multiprocessing as mp
import os
import sys
import tempfile
import time
import traceback
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from cases import CATEGORIES, all_cases  # noqa: E402

OUTCOMES = ("clean", "accepted", "crash", "hang", "garbage")


class Garbage(Exception):
    """A result that was returned as if good, and is not."""


def _expected_errors():
    from renderer.context import RendererError
    return (ValueError, OSError, RendererError)


def _one_line(exc: BaseException) -> str:
    text = str(exc)
    if "\n" in text.strip():
        raise AssertionError(f"a multi-line message: {text[:200]!r}")
    return text


# ---- what a case calls -------------------------------------------------------------------------------------

def t_extract_photo(photo: str):
    from inference.extraction import ExtractOptions
    from inference.pipeline import extract, load_photo
    from inference.region import Region
    image = load_photo(photo)
    h, w = image.shape[:2]
    region = Region.box(0, 0, max(1, w), max(1, h))
    result = extract(image, region, ExtractOptions(samples=1, pbr_estimator="analytic"))
    _check_pixels(result.texture, "texture")
    if result.pbr is not None:
        n = result.pbr.normal * 2 - 1
        if not np.isfinite(n).all() or np.abs(np.linalg.norm(n, axis=2) - 1).max() > 0.05:
            raise Garbage("the normal map is not unit length")
    if result.tile_scale is not None and not (0.1 <= min(result.tile_scale.width_cm, result.tile_scale.height_cm)
                                              and max(result.tile_scale.width_cm, result.tile_scale.height_cm) <= 500):
        raise Garbage(f"tile size {result.tile_scale}")


def t_extract_cli(photo: str, args: list, out):
    from app.cli import main
    folder = Path(tempfile.mkdtemp(dir=os.environ["FUZZ_DIR"]))
    out_arg = "" if out is None else str(folder / "out")
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            rc = main(["extract", photo, *args, "--no-scale", "--samples", "1", "-o", out_arg]
                      if "--samples" not in args else ["extract", photo, *args, "--no-scale", "-o", out_arg])
        except SystemExit as exc:
            rc = exc.code
    text = err.getvalue()
    if "Traceback" in text:
        raise AssertionError(text[-500:])
    if rc == 2:
        lines = [line for line in text.splitlines() if "error:" in line]
        if len(lines) != 1:
            raise AssertionError(f"exit 2 without one error line: {text[-300:]!r}")
        return "clean"
    if rc != 0:
        raise AssertionError(f"exit status {rc}: {text[-300:]}")
    meta = json.loads((folder / "out" / "meta.json").read_text())
    textures = sorted(p.name for p in (folder / "out").glob("texture*.png"))
    if len(textures) != meta["candidates"]:
        raise Garbage(f"{len(textures)} texture files beside a meta.json that lists {meta['candidates']}")
    from common.image_io import read_image
    _check_pixels(read_image(folder / "out" / "texture.png"), "texture.png")
    return "accepted"


def t_load_garment(path: str):
    from renderer.garment import load_garment
    g = load_garment(path)
    if not np.isfinite(g.positions).all() or len(g.faces) == 0 or g.faces.max() >= len(g.positions):
        raise Garbage("a garment with non-finite vertices or bad faces")


def t_load_texture_set(folder: str):
    from renderer.texture_set import load_texture_set
    m = load_texture_set(folder)
    for name in ("albedo", "normal", "roughness", "metallic"):
        a = getattr(m, name)
        if a is not None and not np.isfinite(a).all():
            raise Garbage(f"non-finite {name}")


def t_load_environment(path: str):
    from renderer.environment import load_environment
    env = load_environment(path)
    if not np.isfinite(env.radiance).all() or env.radiance.min() < 0:
        raise Garbage("an environment with non-finite or negative radiance")


def t_open_project(folder: str, work: str):
    from app.project_files import open_project, save_project
    doc, store = open_project(folder)
    resaved = save_project(Path(work) / "resaved", doc, store, photo_base=Path(folder))
    for p in resaved.rglob("*"):
        if p.is_symlink():
            raise Garbage(f"a re-saved project holds a symbolic link: {p.name}")
        if p.is_file() and p.read_bytes()[:64] in (b"secret", Path("/etc/passwd").read_bytes()[:64]):
            raise Garbage(f"a re-saved project holds a file from outside its folder: {p.name}")


def t_load_compact(folder: str, work: str):
    from inference.backends.compact import load_compact
    load_compact("pbr", folder)


def t_load_checkpoint(path: str, work: str):
    from inference.compact.checkpoint import load_checkpoint
    load_checkpoint(path)


def t_export_set(args: dict, work: str):
    from app.export import export_texture_set
    from renderer.material import Material
    m = Material("m", np.random.rand(16, 16, 3), roughness=np.full((16, 16), 0.5),
                 roughness_factor=args["roughness_factor"], normal_scale=args["normal_scale"])
    folder = Path(work) / "set"
    report = export_texture_set(folder, args["name"], m, preset=args["preset"], bits=args["bits"], fmt=args["fmt"],
                                tile_size_cm=args["tile"])
    for p in report.files:
        if p.suffix == ".json":
            json.loads(p.read_text(), parse_constant=lambda c: (_ for _ in ()).throw(Garbage(f"{c} in JSON")))
        elif p.suffix in (".png", ".exr"):
            from common.image_io import read_image
            _check_pixels(read_image(p), p.name, clip=p.suffix == ".png")


def t_export_glb(args: dict, work: str):
    from app.export import export_glb
    from renderer.material import Material, PanelLook, TilingTransform
    from renderer.primitives import make_plane
    tiling = TilingTransform(args["width"], args["width"], args["angle"], (args["offset"], args["offset"]))
    look = PanelLook(Material("m", np.random.rand(8, 8, 3)), tiling)
    path = Path(work) / f"x{args['suffix']}"
    export_glb(path, make_plane(0.5), [look], mode=args["mode"], bake_size=args["bake"])
    blob = path.read_bytes()
    length = int.from_bytes(blob[12:16], "little")
    json.loads(blob[20:20 + length], parse_constant=lambda c: (_ for _ in ()).throw(Garbage(f"{c} in glTF JSON")))


def _check_pixels(a, what: str, clip: bool = True):
    a = np.asarray(a)
    if a.size == 0 or not np.isfinite(a).all() or (clip and (a.min() < 0 or a.max() > 1)):
        raise Garbage(f"{what}: empty, non-finite or out-of-range pixels")


TARGETS = {k[2:]: v for k, v in globals().items() if k.startswith("t_")}


# ---- running -----------------------------------------------------------------------------------------------

def _child(case, folder: str, conn) -> None:
    os.environ["FUZZ_DIR"] = folder
    try:
        target, args = case.make(Path(folder))
        got = TARGETS[target](*args)
        outcome, detail = (got or "accepted"), ""
    except Garbage as exc:
        outcome, detail = "garbage", str(exc)
    except _expected_errors() as exc:
        try:
            outcome, detail = "clean", _one_line(exc)
        except AssertionError as bad:
            outcome, detail = "crash", str(bad)
    except BaseException as exc:          # anything else is a crash, whatever it is
        outcome, detail = "crash", f"{type(exc).__name__}: {exc}"[:300] + "\n" + traceback.format_exc()[-800:]
    if (Path(folder) / "PWNED").exists():
        outcome, detail = "crash", "code from a file ran (the sentinel exists)"
    conn.send((outcome, detail))
    conn.close()


def run_case(case, timeout_s: float) -> tuple[str, str, float]:
    ctx = mp.get_context("fork")
    with tempfile.TemporaryDirectory(prefix="fuzz-") as folder:
        parent, child = ctx.Pipe(duplex=False)
        t0 = time.perf_counter()
        p = ctx.Process(target=_child, args=(case, folder, child))
        p.start()
        child.close()
        got = None
        if parent.poll(timeout_s):
            try:
                got = parent.recv()
            except EOFError:
                got = None
        p.join(5 if got is not None else 0.1)
        if p.is_alive():
            p.kill()
            p.join()
            if got is None:
                return "hang", f"no answer in {timeout_s:.0f} s", time.perf_counter() - t0
        if got is None:
            return "crash", f"the process died (exit code {p.exitcode})", time.perf_counter() - t0
        return got[0], got[1], time.perf_counter() - t0


def prepare_parent() -> None:
    """Import what the cases use before forking, and nothing that starts threads in this process."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import cv2  # noqa: F401
    import app.cli  # noqa: F401
    import app.export  # noqa: F401
    import app.project_files  # noqa: F401
    import inference.pipeline  # noqa: F401
    import renderer.garment  # noqa: F401


def run(cases, timeout_s: float = 60.0, print_fn=print, verbose: bool = False) -> dict:
    table = defaultdict(Counter)
    failures = []
    for i, case in enumerate(cases):
        outcome, detail, seconds = run_case(case, timeout_s)
        table[case.category][outcome] += 1
        if outcome in ("crash", "hang", "garbage"):
            failures.append((case.category, case.name, outcome, detail))
            print_fn(f"[{i + 1}/{len(cases)}] {outcome.upper()} {case.category} / {case.name}: {detail[:400]}")
        elif verbose:
            print_fn(f"[{i + 1}/{len(cases)}] {outcome} {case.category} / {case.name[:80]} ({seconds:.1f} s): "
                     f"{detail[:160]}")
    return {"table": {c: dict(table[c]) for c in CATEGORIES if c in table}, "failures": failures}


def format_table(table: dict) -> str:
    lines = ["| category | inputs | clean | crash | hang | garbage | accepted |", "|---|---|---|---|---|---|---|"]
    total = Counter()
    for cat, counts in table.items():
        n = sum(counts.values())
        total.update(counts)
        total["inputs"] += n
        lines.append(f"| {cat} | {n} | " + " | ".join(str(counts.get(k, 0)) for k in
                                                       ("clean", "crash", "hang", "garbage", "accepted")) + " |")
    lines.append(f"| all | {total['inputs']} | " + " | ".join(str(total.get(k, 0)) for k in
                                                             ("clean", "crash", "hang", "garbage", "accepted")) + " |")
    return "\n".join(lines)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--scale", type=float, default=1.0, help="fraction of each category's default count")
    p.add_argument("--timeout", type=float, default=60.0, help="seconds per case before it counts as a hang")
    p.add_argument("--category", action="append", choices=CATEGORIES)
    p.add_argument("--json", help="write the table and failures here")
    p.add_argument("--verbose", action="store_true", help="print every case's outcome")
    args = p.parse_args()
    prepare_parent()
    cases = [c for c in all_cases(args.seed, args.scale) if not args.category or c.category in args.category]
    t0 = time.perf_counter()
    result = run(cases, args.timeout, verbose=args.verbose)
    print(format_table(result["table"]))
    print(f"{len(cases)} cases in {time.perf_counter() - t0:.0f} s")
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1))
    return 1 if result["failures"] else 0


if __name__ == "__main__":
    raise SystemExit(main())
