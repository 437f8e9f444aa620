"""Pair shards: plain tar files of PNGs and JSON that training streams and a person can unpack and look at.

A shard holds the pairs of a few scenes. Per pair `<key>.x.png` and `<key>.json` (metadata, with the key
of its target); per target `<target>.<name>.png` (x0, albedo, normal, roughness, metallic for textures;
print RGBA and print_on_black for prints) and `<target>.target.json`. Pairs of one scene share a target,
which is stored once. A shard is written to a temporary name and renamed into place, so a killed run never
leaves half a shard under a real name; index.json lists the finished shards and is rewritten atomically.
"""

from __future__ import annotations

import io
import json
import tarfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

import cv2
import numpy as np

from common.atomic_files import atomic_path, remove_stale_temporaries as remove_stale, write_text_atomic

INDEX_NAME = "index.json"
FORMAT_VERSION = 1
# zlib level 1, Huffman-only coding and the Sub filter alone: on the synthetic crops ~3x faster to encode
# than the defaults (level 3, adaptive filters) for ~7% more disk; encoding is a large share of a pair's time.
PNG_PARAMS = [cv2.IMWRITE_PNG_COMPRESSION, 1, cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_HUFFMAN_ONLY,
              cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_SUB]


def shard_name(index: int) -> str:
    return f"shard-{index:05d}.tar"


def encode_png(image: np.ndarray) -> bytes:
    """float [0, 1] or uint8 (HxW, HxWx3 RGB or HxWx4 RGBA) → 8-bit PNG bytes."""
    a = np.asarray(image)
    if a.dtype != np.uint8:
        a = np.round(np.clip(a.astype(np.float32), 0, 1) * 255).astype(np.uint8)
    a = np.ascontiguousarray(a)
    if a.ndim == 3 and a.shape[2] == 3:              # cv2 swaps the channels some 50x faster than a strided copy
        a = cv2.cvtColor(a, cv2.COLOR_RGB2BGR)
    elif a.ndim == 3 and a.shape[2] == 4:
        a = cv2.cvtColor(a, cv2.COLOR_RGBA2BGRA)
    ok, data = cv2.imencode(".png", a, PNG_PARAMS)
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return data.tobytes()


def decode_png(data: bytes) -> np.ndarray:
    """PNG bytes → float32 in [0, 1], RGB / RGBA / grey as stored."""
    a = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if a is None:
        raise ValueError("not a PNG")
    if a.ndim == 3 and a.shape[2] == 3:
        a = a[:, :, ::-1]
    elif a.ndim == 3 and a.shape[2] == 4:
        a = a[:, :, [2, 1, 0, 3]]
    return (a.astype(np.float32) / (65535.0 if a.dtype == np.uint16 else 255.0))


class ShardWriter:
    """Collects members in memory (a shard is a few MB) and writes them in one atomic step."""

    def __init__(self):
        self._members: list[tuple[str, bytes]] = []
        self.pairs = 0

    def add_target(self, key: str, images: dict[str, np.ndarray], meta: dict) -> None:
        for name, image in images.items():
            self._members.append((f"{key}.{name}.png", encode_png(image)))
        self._members.append((f"{key}.target.json", json.dumps(meta, sort_keys=True).encode()))

    def add_pair(self, key: str, x: np.ndarray, meta: dict, passes: dict[str, np.ndarray] | None = None) -> None:
        self._members.append((f"{key}.x.png", encode_png(x)))
        for name, image in (passes or {}).items():
            self._members.append((f"{key}.{name}.png", encode_png(image)))
        self._members.append((f"{key}.json", json.dumps(meta, sort_keys=True).encode()))
        self.pairs += 1

    def write(self, path: Path) -> int:
        path = Path(path)
        with atomic_path(path, durable=True) as tmp, open(tmp, "wb") as f:
            with tarfile.open(fileobj=f, mode="w", format=tarfile.USTAR_FORMAT) as tar:
                for name, data in self._members:
                    info = tarfile.TarInfo(name)
                    info.size = len(data)
                    info.mtime = 0                       # byte-identical shards for the same seed
                    tar.addfile(info, io.BytesIO(data))
        return path.stat().st_size


# ---- index ---------------------------------------------------------------------------------------------

def read_index(folder: str | Path) -> dict | None:
    path = Path(folder) / INDEX_NAME
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: damaged index ({exc}); delete it to rebuild the folder") from exc


def write_index(folder: str | Path, index: dict) -> None:
    write_text_atomic(Path(folder) / INDEX_NAME, json.dumps(index, indent=1, sort_keys=True))


def remove_stale_temporaries(folder: str | Path) -> int:
    """Delete what killed runs left behind (temporary shard and index files)."""
    return len(remove_stale(Path(folder)))


# ---- reading -------------------------------------------------------------------------------------------

@dataclass
class PairRecord:
    key: str
    x: np.ndarray                      # HxWx3 float32 sRGB
    target: dict[str, np.ndarray]      # x0/albedo/normal/roughness/metallic or print/print_on_black
    meta: dict
    target_meta: dict
    passes: dict[str, np.ndarray] = field(default_factory=dict)   # the crop's own passes (PairConfig.crop_passes)


def read_shard(path: str | Path) -> list[PairRecord]:
    members: dict[str, bytes] = {}
    with tarfile.open(path, "r") as tar:
        for info in tar:
            if info.isfile():
                members[info.name] = tar.extractfile(info).read()
    targets: dict[str, dict] = {}
    records = []
    for name in sorted(members):
        if not name.endswith(".json") or name.endswith(".target.json"):
            continue
        key = name[:-len(".json")]
        meta = json.loads(members[name])
        tkey = meta["target"]
        if tkey not in targets:
            prefix = f"{tkey}."
            images = {n[len(prefix):-len(".png")]: decode_png(d) for n, d in members.items()
                      if n.startswith(prefix) and n.endswith(".png")}
            targets[tkey] = {"images": images, "meta": json.loads(members[f"{tkey}.target.json"])}
        prefix = f"{key}."
        passes = {n[len(prefix):-len(".png")]: decode_png(d) for n, d in members.items()
                  if n.startswith(prefix) and n.endswith(".png") and n != f"{key}.x.png"}
        records.append(PairRecord(key, decode_png(members[f"{key}.x.png"]), targets[tkey]["images"], meta,
                                  targets[tkey]["meta"], passes))
    return records


def iter_pairs(folder: str | Path, shuffle_seed: int | None = None, limit: int | None = None) -> Iterator[PairRecord]:
    """Stream the pairs of a built folder, shard by shard (optionally in a seeded shard order)."""
    index = read_index(folder)
    if index is None:
        raise ValueError(f"{folder}: no {INDEX_NAME}; build it with `fabricdiffusion synth --out {folder}`")
    names = [index["shards"][k]["file"] for k in sorted(index["shards"])]
    if shuffle_seed is not None:
        names = [names[i] for i in np.random.default_rng(shuffle_seed).permutation(len(names))]
    count = 0
    for name in names:
        for record in read_shard(Path(folder) / name):
            yield record
            count += 1
            if limit is not None and count >= limit:
                return


class ProgressLine:
    """One self-overwriting stderr line: done/total, rate and ETA."""

    def __init__(self, label: str, total: int, done: int = 0, stream=None, min_interval: float = 0.5):
        import sys
        self.label, self.total, self.start_done = label, total, done
        self.done = done
        self.stream = stream or sys.stderr
        self.t0 = time.perf_counter()
        self._last = 0.0
        self.min_interval = min_interval

    def update(self, done: int, force: bool = False) -> None:
        self.done = done
        now = time.perf_counter()
        if not force and now - self._last < self.min_interval:
            return
        self._last = now
        elapsed = max(now - self.t0, 1e-9)
        rate = (done - self.start_done) / elapsed
        left = (self.total - done) / rate if rate > 0 else float("inf")
        eta = "?" if not np.isfinite(left) else f"{int(left // 60)}m{int(left % 60):02d}s"
        pct = 100.0 * done / max(self.total, 1)
        self.stream.write(f"\r{self.label}: {done}/{self.total} pairs ({pct:.1f}%)  {rate:.1f} pairs/s  ETA {eta}   ")
        self.stream.flush()

    def close(self) -> None:
        self.update(self.done, force=True)
        self.stream.write("\n")
        self.stream.flush()
