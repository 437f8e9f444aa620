"""Streams training examples from pair shards in a seeded order that any step can be resumed from exactly.

The order of epoch e: shards shuffled by (seed, e), taken in chunks of `chunk_shards`, the units of a chunk
shuffled by (seed, e, chunk). Global batch s is units [s·B, (s+1)·B) of that endless sequence; rank r of
a world of w processes takes every w-th unit of it (DistributedDataParallel). Resuming at step s skips whole
chunks by their counts from index.json without reading them. Only one chunk is decoded in memory.

Units: 'pair' (x, x0: the normaliser and print model) or 'target' (x0 and its maps, once per scene: the
PBR estimator).
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterator

import numpy as np

from ..synth.shards import read_index, read_shard


def _count_targets(path: Path) -> int:
    """Targets in a shard, from member names alone (no image is decoded)."""
    import tarfile
    with tarfile.open(path, "r") as tar:
        return sum(1 for name in tar.getnames() if name.endswith(".target.json"))


class PairStream:
    def __init__(self, folder: str | Path, seed: int = 0, unit: str = "pair", chunk_shards: int = 8,
                 rank: int = 0, world: int = 1):
        if unit not in ("pair", "target"):
            raise ValueError(f"unit must be 'pair' or 'target', not '{unit}'")
        self.folder = Path(folder)
        index = read_index(self.folder)
        if index is None:
            raise ValueError(f"{folder}: no index.json (build it with `fabricdiffusion synth`)")
        self.kind = index["kind"]
        self.shards = [index["shards"][k]["file"] for k in sorted(index["shards"])]
        if not self.shards:
            raise ValueError(f"{folder}: the index lists no shards")
        self.seed, self.unit, self.chunk_shards = int(seed), unit, int(chunk_shards)
        self.rank, self.world = int(rank), int(world)
        # Units per shard: pairs from the index; targets need one look (cached after the first read).
        self._units = {f: index["shards"][k]["pairs"] for k, f in zip(sorted(index["shards"]), self.shards)}
        if unit == "target":
            for f in self.shards:
                self._units[f] = _count_targets(self.folder / f)
        self.epoch_length = sum(self._units.values())
        self._chunk_cache: tuple | None = None

    def _chunks(self, epoch: int):
        order = np.random.default_rng([self.seed, epoch]).permutation(len(self.shards))
        names = [self.shards[i] for i in order]
        for c in range(0, len(names), self.chunk_shards):
            yield c // self.chunk_shards, names[c:c + self.chunk_shards]

    def _load_chunk(self, epoch: int, chunk: int, names: list[str]) -> list:
        key = (epoch, chunk)
        if self._chunk_cache and self._chunk_cache[0] == key:
            return self._chunk_cache[1]
        units = []
        for name in names:
            records = read_shard(self.folder / name)
            if self.unit == "pair":
                units += [{"x": r.x, **r.target, **{f"crop_{k}": v for k, v in r.passes.items()},
                           "meta": r.meta, "key": r.key} for r in records]
            else:
                seen = set()
                for r in records:
                    if r.meta["target"] not in seen:
                        seen.add(r.meta["target"])
                        units.append({**r.target, "meta": r.target_meta, "key": r.meta["target"]})
        order = np.random.default_rng([self.seed, epoch, chunk, 7]).permutation(len(units))
        units = [units[i] for i in order]
        self._chunk_cache = (key, units)
        return units

    def units_from(self, position: int) -> Iterator[dict]:
        """Every unit of the endless sequence from a global position on."""
        epoch, offset = divmod(position, self.epoch_length)
        while True:
            start = 0
            for chunk, names in self._chunks(epoch):
                size = sum(self._units[n] for n in names)
                if start + size <= offset:                  # skipped without reading
                    start += size
                    continue
                units = self._load_chunk(epoch, chunk, names)
                for i in range(max(0, offset - start), len(units)):
                    yield units[i]
                start += size
            epoch, offset = epoch + 1, 0

    def batches(self, batch_size: int, start_step: int = 0) -> Iterator[tuple[int, list[dict]]]:
        """(step, this rank's share of global batch `step`), from start_step on."""
        if batch_size % self.world:
            raise ValueError(f"batch size {batch_size} is not divisible by {self.world} processes")
        stream = self.units_from(start_step * batch_size)
        step = start_step
        while True:
            batch = [next(stream) for _ in range(batch_size)]
            yield step, batch[self.rank::self.world]
            step += 1
