"""kill -9 at random moments of every write that replaces an output: project save, GLB export, texture-set
export, extraction output, synth shards. After each kill the output must be the previous one intact or the
new one complete (never a mix, never missing), and after the next run completes no stray file may be left
beside it.

    make fuzz                                              # with the fuzz cases: 20 kill points each
    PYTHONPATH=. .venv/bin/python tests/fuzz/kill.py --points 5
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import random
import shutil
import signal
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))


def snapshot(path: Path) -> dict:
    if path.is_file():
        return {"": path.read_bytes()}
    if not path.is_dir():
        return {}
    return {str(p.relative_to(path)): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()}


# ---- the writes under test: each makes version `v` (0 = previous, 1 = new) of its output at `target` ----------

def _material(v: int):
    from renderer.material import Material
    rng = np.random.default_rng(v)
    return Material(f"m{v}", rng.random((256, 256, 3)), roughness=rng.random((256, 256)),
                    normal=np.clip(rng.normal(0.5, 0.05, (256, 256, 3)), 0, 1))


def write_glb(target: Path, v: int) -> None:
    from app.export import export_glb
    from renderer.material import PanelLook, TilingTransform
    from renderer.primitives import make_plane
    export_glb(target, make_plane(0.5), [PanelLook(_material(v), TilingTransform(8 + v, 8 + v))], mode="transform")


def write_texture_set(target: Path, v: int) -> None:
    from app.export import export_texture_set
    export_texture_set(target, "F", _material(v), bits=16)


def write_extraction_output(target: Path, v: int) -> None:
    from inference.extraction import Extraction, PBRMaps
    from inference.extraction_files import write_extraction
    rng = np.random.default_rng(v)
    candidates = [rng.random((256, 256, 3)).astype(np.float32) for _ in range(3 - 2 * v)]   # 3, then 1
    pbr = PBRMaps(albedo=candidates[0], normal=candidates[0], roughness=candidates[0][:, :, 0],
                  metallic=candidates[0][:, :, 1])
    result = Extraction(candidates=candidates, chosen=0, pbr=pbr, confidence=0.5)
    write_extraction(target, result, {"version": v, "candidates": len(candidates)}, bits=16)


def write_project(target: Path, v: int) -> None:
    from app.document import Document
    from app.project_files import save_project
    from app.results import ResultStore, RunResult
    from common.image_io import write_image
    rng = np.random.default_rng(v)
    photo = target.parent / f"photo_source_{v}.png"
    if not photo.exists():
        write_image(photo, rng.random((64, 64, 3)))
    doc = Document(photo=str(photo), next_run=2 + v)
    store = ResultStore()
    for run in range(1, 2 + v):
        c = doc.new_capture("texture", [[1, 1], [30, 1], [30, 30], [1, 30]], quad=False)
        c.run, c.status = run, "done"
        store.put(run, RunResult(kind="texture", candidates=[rng.random((128, 128, 3)).astype(np.float32)
                                                             for _ in range(3)], info={"v": v}))
    save_project(target, doc, store)


def project_state(target: Path):
    from app.project_files import open_project
    doc, store = open_project(target)
    return len(doc.captures)


def write_shards(target: Path, v: int) -> None:
    from inference.synth.builder import build
    build(target, pairs=6 + 6 * v, kind="texture", split="train", workers=1, seed=5, pairs_per_shard=3,
          show_progress=False, contact_sheet=False)


OPERATIONS = {"project save": write_project, "GLB export": write_glb, "texture-set export": write_texture_set,
              "extraction output": write_extraction_output, "synth shards": write_shards}
TARGET_NAMES = {"GLB export": "out.glb"}          # the others write a folder called out


# ---- one operation under kills ----------------------------------------------------------------------------

def _run_in_child(fn, target: Path, v: int) -> mp.Process:
    p = mp.get_context("fork").Process(target=fn, args=(target, v))
    p.start()
    return p


def _stray(target: Path) -> list[str]:
    """Hidden leftovers beside the output (temporaries, staging folders) and inside it."""
    beside = [p.name for p in target.parent.iterdir() if p.name.startswith(".") and p.name != ".lock"]
    inside = [p.name for p in target.iterdir() if p.name.startswith(".") and ".tmp-" in p.name] if target.is_dir() else []
    return beside + inside


def check_operation(name: str, points: int, seed: int, print_fn=print) -> list[str]:
    fn = OPERATIONS[name]
    problems = []
    rng = random.Random(seed)
    with tempfile.TemporaryDirectory(prefix="kill-") as tmp:
        tmp = Path(tmp)
        # Reference outputs, and how long the new write takes (kill points are spread over it).
        out_name = TARGET_NAMES.get(name, "out")
        refs = {}
        for v in (0, 1):
            (tmp / f"ref{v}").mkdir()
            t0 = time.perf_counter()
            p = _run_in_child(fn, tmp / f"ref{v}" / out_name, v)
            p.join()
            refs[v] = (time.perf_counter() - t0, tmp / f"ref{v}" / out_name)
            if p.exitcode != 0 or not snapshot(refs[v][1]):
                raise RuntimeError(f"{name}: the reference write {v} failed (exit code {p.exitcode})")
        duration = refs[1][0]
        states = {v: (project_state(refs[v][1]) if name == "project save" else snapshot(refs[v][1])) for v in (0, 1)}
        if states[0] == states[1]:
            raise RuntimeError(f"{name}: the previous and the new output are the same; the check would prove nothing")
        for k in range(points):
            work = tmp / f"kill{k}"
            work.mkdir()
            target = work / out_name
            p = _run_in_child(fn, target, 0)
            p.join()
            before = project_state(target) if name == "project save" else snapshot(target)
            p = _run_in_child(fn, target, 1)
            time.sleep(rng.uniform(0.0, duration))
            if p.is_alive():
                os.kill(p.pid, signal.SIGKILL)
            p.join()
            if name == "synth shards":
                # A build is resumable rather than replaced: shards that were complete stay, and the next run
                # finishes the rest (shards.py). The previous shards must still read back.
                from inference.synth.shards import read_index, read_shard
                index = read_index(target)
                for s in (index or {}).get("shards", {}).values():
                    read_shard(target / s["file"])
                state_ok = True
            else:
                try:
                    state = project_state(target) if name == "project save" else snapshot(target)
                    state_ok = state in (before, states[1])
                except Exception as exc:          # an unreadable output after a kill is what this catches
                    state_ok, state = False, f"{type(exc).__name__}: {exc}"
            if not state_ok:
                problems.append(f"{name}, kill {k}: the output is neither the previous one nor the new one")
            p = _run_in_child(fn, target, 1)
            p.join()
            after = project_state(target) if name == "project save" else snapshot(target)
            if name != "synth shards" and after != states[1]:
                problems.append(f"{name}, kill {k}: the run after the kill did not write the new output")
            stray = _stray(target)
            if stray:
                problems.append(f"{name}, kill {k}: stray files after the next run: {stray}")
            shutil.rmtree(work, ignore_errors=True)
    print_fn(f"{name}: {points} kill points, {len(problems)} problems")
    return problems


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--points", type=int, default=20)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--operation", action="append", choices=sorted(OPERATIONS))
    args = p.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    problems = []
    for name in args.operation or OPERATIONS:
        problems += check_operation(name, args.points, args.seed)
    for line in problems:
        print(line)
    return 1 if problems else 0


if __name__ == "__main__":
    raise SystemExit(main())
