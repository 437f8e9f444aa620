"""`fabricdiffusion synth`: builds a folder of pair shards with parallel workers, each with its own offscreen
GL context. Deterministic for a seed whatever the number of workers (shard i depends only on seed, kind,
split and i), resumable (finished shards are listed in index.json and skipped), and safe to kill (shards
appear only by atomic rename). A contact sheet of the first pairs is written for a person to look at.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from ..jsonable import jsonable
from .shards import (FORMAT_VERSION, ProgressLine, ShardWriter, read_index, read_shard,
                     remove_stale_temporaries, shard_name, write_index)

KIND_IDS = {"texture": 1, "print": 2}
SPLIT_IDS = {"train": 1, "test": 2}
PAIRS_PER_SHARD = 64


class SynthError(ValueError):
    pass


def shard_rng(seed: int, kind: str, split: str, shard: int) -> np.random.Generator:
    return np.random.default_rng([int(seed), KIND_IDS[kind], SPLIT_IDS[split], int(shard)])


def build_shard(renderer, kind: str, split: str, seed: int, shard: int, count: int) -> ShardWriter:
    """Render `count` pairs of shard `shard` with a PairRenderer into a writer."""
    rng = shard_rng(seed, kind, split, shard)
    writer = ShardWriter()
    scene_index = 0
    failures = 0
    while writer.pairs < count:
        key = f"{split}-{kind}-{shard:05d}-s{scene_index:03d}"
        scene_rng = np.random.default_rng(rng.integers(2 ** 63))
        scene = (renderer.texture_scene if kind == "texture" else renderer.print_scene)(scene_rng, key)
        scene_index += 1
        if not scene.pairs:
            failures += 1
            if failures > 50 + 4 * count:
                raise SynthError(f"shard {shard}: no crop fits on the garments after {failures} scenes")
            continue
        pairs = scene.pairs[:count - writer.pairs]
        writer.add_target(scene.target.key, scene.target.images, {**scene.target.meta, "seed": seed})
        for k, pair in enumerate(pairs):
            meta = {**pair.meta, "target": scene.target.key, "seed": seed, "shard": shard, "split": split}
            writer.add_pair(f"{scene.target.key}-p{k}", pair.x, meta, pair.passes)
    return writer


_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _worker(task_queue, result_queue, out: str, kind: str, split: str, seed: int, data_root, config_dict,
            lp_threads):
    if lp_threads:
        os.environ["LP_NUM_THREADS"] = str(lp_threads)     # llvmpipe threads, before the context exists
        import cv2
        cv2.setNumThreads(int(lp_threads))                 # OpenCV's pool: the worker's share of the cores
    try:
        renderer = _make_renderer(split, data_root, config_dict)
    except Exception as exc:  # report start-up failures instead of hanging the parent
        result_queue.put(("error", -1, f"{type(exc).__name__}: {exc}"))
        return
    parent = os.getppid()
    while True:
        task = task_queue.get()
        if task is None or os.getppid() != parent:     # done, or the builder was killed: stop rendering
            break
        shard, count = task
        try:
            t0 = time.perf_counter()
            writer = build_shard(renderer, kind, split, seed, shard, count)
            size = writer.write(Path(out) / shard_name(shard))
            result_queue.put(("done", shard, {"file": shard_name(shard), "pairs": writer.pairs, "bytes": size,
                                             "seconds": round(time.perf_counter() - t0, 3)}))
        except Exception as exc:
            result_queue.put(("error", shard, f"{type(exc).__name__}: {exc}"))
    renderer.release()


def _make_renderer(split_name: str, data_root, config_dict):
    from renderer.context import create_headless_context
    from .pair_renderer import PairConfig, PairRenderer
    from .splits import load_split
    split = load_split(split_name, data_root)
    ctx = create_headless_context()
    return PairRenderer(ctx, split, PairConfig(**config_dict))


def build(out: str | Path, pairs: int, kind: str = "texture", split: str = "train", workers: int = 2,
          seed: int = 0, data_root: str | Path | None = None, pairs_per_shard: int = PAIRS_PER_SHARD,
          config=None, show_progress: bool = True, contact_sheet: bool = True) -> dict:
    """Build (or continue building) `out` up to `pairs` pairs. Returns the index."""
    from .pair_renderer import PairConfig
    from .splits import load_split
    if kind not in KIND_IDS:
        raise SynthError(f"unknown kind '{kind}' (texture or print)")
    if split not in SPLIT_IDS:
        raise SynthError(f"unknown split '{split}' (train or test)")
    if pairs < 1:
        raise SynthError("--pairs must be at least 1")
    if workers < 1:
        raise SynthError("--workers must be at least 1")
    load_split(split, data_root)                  # fail early on a bad data folder
    config = config or PairConfig()
    config_dict = asdict(config)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(out)

    index = read_index(out)
    identity = {"format": FORMAT_VERSION, "kind": kind, "split": split, "seed": seed,
                "pairs_per_shard": pairs_per_shard, "config": jsonable(config_dict)}
    if index is None:
        index = {**identity, "shards": {}}
    else:
        for key, value in identity.items():
            if index.get(key) != value:
                raise SynthError(f"{out} was built with {key}={index.get(key)!r}, not {value!r}: "
                                 f"use another folder, or delete it to start again")
    total_shards = math.ceil(pairs / pairs_per_shard)
    wanted = {s: min(pairs_per_shard, pairs - s * pairs_per_shard) for s in range(total_shards)}
    todo = [(s, n) for s, n in wanted.items()
            if index["shards"].get(f"{s:05d}", {}).get("pairs", 0) < n or not (out / shard_name(s)).is_file()]
    done_pairs = sum(min(index["shards"][f"{s:05d}"]["pairs"], n) for s, n in wanted.items()
                     if (s, n) not in todo and f"{s:05d}" in index["shards"])
    progress = ProgressLine(f"synth {split} {kind}", pairs, done_pairs) if show_progress else None
    t0 = time.perf_counter()
    errors = []

    def finished(shard, record):
        nonlocal done_pairs
        index["shards"][f"{shard:05d}"] = record
        write_index(out, index)
        done_pairs += record["pairs"]
        if progress:
            progress.update(done_pairs)

    if todo and workers == 1:
        renderer = _make_renderer(split, data_root, config_dict)
        try:
            for shard, count in todo:
                ts = time.perf_counter()
                writer = build_shard(renderer, kind, split, seed, shard, count)
                size = writer.write(out / shard_name(shard))
                finished(shard, {"file": shard_name(shard), "pairs": writer.pairs, "bytes": size,
                                 "seconds": round(time.perf_counter() - ts, 3)})
        finally:
            renderer.release()
    elif todo:
        context = mp.get_context("spawn")
        tasks, results = context.Queue(), context.Queue()
        n_workers = min(workers, len(todo))
        lp_threads = max(1, (os.cpu_count() or 2) // n_workers)
        procs = [context.Process(target=_worker, args=(tasks, results, str(out), kind, split, seed,
                                                         str(data_root) if data_root else None, config_dict,
                                                         lp_threads), daemon=True)
                 for _ in range(n_workers)]
        # Each worker gets its share of the cores: numeric libraries read these when a spawned worker
        # imports them, and threads of their own beside llvmpipe's only contend for the same cores.
        saved = {k: os.environ.get(k) for k in _THREAD_VARIABLES}
        os.environ.update({k: str(lp_threads) for k in _THREAD_VARIABLES})
        try:
            for p in procs:
                p.start()
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        for task in todo:
            tasks.put(task)
        for _ in procs:
            tasks.put(None)
        try:
            remaining = len(todo)
            while remaining:
                status, shard, payload = results.get()
                if status == "done":
                    finished(shard, payload)
                    remaining -= 1
                else:
                    errors.append(f"shard {shard}: {payload}" if shard >= 0 else payload)
                    if shard < 0:
                        raise SynthError(f"a worker could not start: {payload}")
                    remaining -= 1
        finally:
            for p in procs:
                p.join(timeout=10)
                if p.is_alive():
                    p.terminate()
    if progress:
        progress.close()
    if errors:
        raise SynthError("; ".join(errors[:3]) + (f" (and {len(errors) - 3} more)" if len(errors) > 3 else ""))
    index["last_run"] = {"seconds": round(time.perf_counter() - t0, 2), "shards_built": len(todo),
                         "workers": workers}
    write_index(out, index)
    if contact_sheet and todo:
        write_contact_sheet(out, kind)
    return index


def write_contact_sheet(out: Path, kind: str, rows: int = 8) -> Path:
    """First pairs of the first shard as a grid: x | x0 | albedo | normal | roughness (textures) or
    x | print over a checker | print on black (prints)."""
    from common.image_io import write_image
    index = read_index(out)
    first = sorted(index["shards"])[0]
    records = read_shard(out / index["shards"][first]["file"])[:rows]
    strips = []
    for r in records:
        if kind == "texture":
            t = r.target
            cells = [r.x, t["x0"], t["albedo"], t["normal"], np.repeat(t["roughness"][:, :, None], 3, axis=2)]
        else:
            rgba = r.target["print"]
            h, w = rgba.shape[:2]
            check = ((np.arange(h)[:, None] // 16 + np.arange(w)[None, :] // 16) % 2)[:, :, None] * 0.3 + 0.45
            over = rgba[:, :, :3] * rgba[:, :, 3:] + check * (1 - rgba[:, :, 3:])
            cells = [r.x, over, r.target["print_on_black"]]
        strips.append(np.concatenate(cells, axis=1))
    sheet = np.concatenate(strips, axis=0)
    return write_image(out / "contact_sheet.png", sheet)

