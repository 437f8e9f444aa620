"""The pixels the document refers to: one RunResult per extraction run, keyed by the run number a Capture
holds. Runs are never changed after they arrive (a re-run gets a new number), so undo only has to restore
which run a capture points at, and the store can be saved next to the document as plain image files.

A long session makes hundreds of runs. With a spill (app/run_spill.py), the runs nothing shows wait on disk
as project files (SpilledRun) and come back when asked for, so memory holds only the recent ones."""

from __future__ import annotations

import itertools
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Optional, Protocol, Union

import numpy as np

from inference.extraction import PBRMaps


CANDIDATE_PREVIEW_PX = 256      # the Materials pane's samples, and the tile its 3x3 preview repeats
THUMBNAIL_PX = 112              # the list's thumbnail (shown at 56 px)
PBR_PREVIEW_PX = 128            # each PBR map of the picked sample


@dataclass
class RunResult:
    kind: str                                   # 'texture' or 'print'
    candidates: list                            # HxWx3 float32 sRGB [0, 1] (prints: on black)
    pbr: dict = field(default_factory=dict)     # candidate index -> PBRMaps (textures)
    prints: dict = field(default_factory=dict)  # candidate index -> HxWx4 float32 straight alpha (prints)
    crop: Optional[np.ndarray] = None           # what the backend saw
    info: dict = field(default_factory=dict)
    # The Materials pane's pictures of the run, made on the worker thread as 8-bit RGBA at the size they are
    # uploaded at, so that the frames a result arrives in only upload them; each is handed out once
    # (take_preview) and not saved.
    previews: dict = field(default_factory=dict, repr=False)

    def pbr_for(self, index: int) -> Optional[PBRMaps]:
        return self.pbr.get(int(index))

    def print_for(self, index: int) -> Optional[np.ndarray]:
        return self.prints.get(int(index))

    def take_preview(self, name: tuple, make):
        """The preview made for name (then forgotten), or make() where there is none."""
        pixels = self.previews.pop(name, None)
        return make() if pixels is None else pixels

    def thumbnail_pixels(self, index: int) -> np.ndarray:
        """What the list shows for a sample: the texture, or the print over a checkerboard."""
        rgba = self.print_for(index) if self.kind == "print" else None
        if rgba is None:
            return self.candidates[index]
        checker = ((np.indices(rgba.shape[:2]).sum(0) // 8) % 2 * 0.25 + 0.5)[..., None]
        return rgba[..., :3] * rgba[..., 3:] + checker * (1 - rgba[..., 3:])

    def make_previews(self, chosen: int) -> None:
        """Every picture the Materials pane shows of the run when it arrives: the samples, the chosen one's
        thumbnail, PBR maps and 3x3 tiling (worker thread: numpy and OpenCV only)."""
        from .gl_images import fit, to_rgba8
        cands = [to_rgba8(fit(np.asarray(c), CANDIDATE_PREVIEW_PX)) for c in self.candidates]
        self.previews.update({("cand", k): c for k, c in enumerate(cands)})
        if not 0 <= chosen < len(cands):
            return
        self.previews[("thumb", chosen)] = to_rgba8(fit(np.asarray(self.thumbnail_pixels(chosen)), THUMBNAIL_PX))
        self.previews[("tiled3", chosen)] = np.tile(cands[chosen], (3, 3, 1))
        maps = self.pbr_for(chosen)
        if maps is not None:
            for name in ("albedo", "normal", "roughness", "metallic"):
                self.previews[("pbr", chosen, name)] = to_rgba8(fit(np.asarray(getattr(maps, name)), PBR_PREVIEW_PX))


@dataclass(frozen=True)
class SpilledRun:
    """A run whose pixels wait on disk: folder/rel_dir holds its files as a project does, `entry` is its
    project index entry (project_files.write_run)."""
    folder: Path
    rel_dir: str
    entry: dict


class Spill(Protocol):
    def write(self, run: int, result: RunResult) -> SpilledRun: ...
    def read(self, spilled: SpilledRun) -> RunResult: ...


class ResultStore:
    """run number -> RunResult (or SpilledRun). Written by the main thread (the worker hands results over a
    queue); the lock covers readers such as the autosave thread and the spill's own thread."""

    def __init__(self):
        self._runs: dict[int, Union[RunResult, SpilledRun]] = {}
        self._lock = threading.Lock()
        self._used: dict[int, int] = {}              # run -> when it was last put or asked for
        self._clock = itertools.count(1)
        self._spill: Optional[Spill] = None
        self._spilling: set[int] = set()
        self._executor: Optional[ThreadPoolExecutor] = None

    def use_spill(self, spill: Optional[Spill]) -> None:
        """Where spill_cold() puts runs (None: every run stays in memory)."""
        self._spill = spill

    def put(self, run: int, result: RunResult) -> None:
        with self._lock:
            self._runs[int(run)] = result
            self._used[int(run)] = next(self._clock)

    def get(self, run: int) -> Optional[RunResult]:
        """The run's pixels, read back from the spill if they wait there (None if the run is unknown, or
        its spilled files cannot be read any more)."""
        run = int(run)
        with self._lock:
            r = self._runs.get(run)
            if r is not None:
                self._used[run] = next(self._clock)
        if not isinstance(r, SpilledRun):
            return r
        try:
            result = self._spill.read(r) if self._spill is not None else None
        except (OSError, ValueError):
            result = None
        with self._lock:
            if result is not None and self._runs.get(run) is r:
                self._runs[run] = result
            elif result is None and self._runs.get(run) is r:
                del self._runs[run]
        return result

    def add_pbr(self, run: int, index: int, maps: PBRMaps) -> None:
        """A new RunResult with these maps replaces the run (never changed in place: a copy being saved or
        spilled meanwhile stays whole, and the spill does not swap out the newer one)."""
        r = self.get(run)
        with self._lock:
            if r is not None and self._runs.get(int(run)) is r:
                self._runs[int(run)] = replace(r, pbr={**r.pbr, int(index): maps})

    def __len__(self) -> int:
        with self._lock:
            return len(self._runs)

    def in_memory(self) -> int:
        with self._lock:
            return sum(isinstance(r, RunResult) for r in self._runs.values())

    def runs(self) -> dict[int, Union[RunResult, SpilledRun]]:
        """Every run as held now: a spilled one as its SpilledRun (project saves link its files)."""
        with self._lock:
            return dict(self._runs)

    def spill_cold(self, keep: set[int], hot: int) -> int:
        """Move to the spill, on its own thread, the runs beyond the `hot` most recently used that are not in
        `keep` (what the viewport and the panes show). Returns how many were sent."""
        if self._spill is None:
            return 0
        with self._lock:
            cold = [r for r, v in self._runs.items()
                    if isinstance(v, RunResult) and r not in keep and r not in self._spilling]
            if len(cold) <= hot:
                return 0
            cold.sort(key=lambda r: self._used.get(r, 0))
            victims = [(r, self._runs[r]) for r in cold[:len(cold) - hot]]
            self._spilling.update(r for r, _ in victims)
        if self._executor is None:
            self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="fabricdiffusion-spill")
        for run, result in victims:
            self._executor.submit(self._spill_one, run, result)
        return len(victims)

    def _spill_one(self, run: int, result: RunResult) -> None:
        try:
            spilled = self._spill.write(run, result)
        except Exception:       # a full disk: the run simply stays in memory
            spilled = None
        with self._lock:
            self._spilling.discard(run)
            if spilled is not None and self._runs.get(run) is result:
                self._runs[run] = spilled

    def wait_spilled(self) -> None:
        """Until the runs sent to the spill are there (tests, benchmarks, closing)."""
        if self._executor is not None:
            self._executor.submit(lambda: None).result()

    def keep_only(self, runs: set[int]) -> None:
        """Forget runs nothing can reach any more (not the document, not the undo history)."""
        with self._lock:
            for r in [r for r in self._runs if r not in runs]:
                del self._runs[r]
                self._used.pop(r, None)
