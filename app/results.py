"""The pixels the document refers to: one RunResult per extraction run, keyed by the run number a Capture
holds. Runs are never changed after they arrive (a re-run gets a new number), so undo only has to restore
which run a capture points at, and the store can be saved next to the document as plain image files."""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from inference.extraction import PBRMaps


@dataclass
class RunResult:
    kind: str                                   # 'texture' or 'print'
    candidates: list                            # HxWx3 float32 sRGB [0, 1] (prints: on black)
    pbr: dict = field(default_factory=dict)     # candidate index -> PBRMaps (textures)
    prints: dict = field(default_factory=dict)  # candidate index -> HxWx4 float32 straight alpha (prints)
    crop: Optional[np.ndarray] = None           # what the backend saw
    info: dict = field(default_factory=dict)

    def pbr_for(self, index: int) -> Optional[PBRMaps]:
        return self.pbr.get(int(index))

    def print_for(self, index: int) -> Optional[np.ndarray]:
        return self.prints.get(int(index))


class ResultStore:
    """run number -> RunResult. Written by the main thread only (the worker hands results over a queue);
    the lock covers readers such as the autosave thread."""

    def __init__(self):
        self._runs: dict[int, RunResult] = {}
        self._lock = threading.Lock()

    def put(self, run: int, result: RunResult) -> None:
        with self._lock:
            self._runs[int(run)] = result

    def get(self, run: int) -> Optional[RunResult]:
        with self._lock:
            return self._runs.get(int(run))

    def add_pbr(self, run: int, index: int, maps: PBRMaps) -> None:
        with self._lock:
            r = self._runs.get(int(run))
            if r is not None:
                r.pbr[int(index)] = maps

    def __len__(self) -> int:
        with self._lock:
            return len(self._runs)

    def runs(self) -> dict[int, RunResult]:
        with self._lock:
            return dict(self._runs)

    def keep_only(self, runs: set[int]) -> None:
        """Forget runs nothing can reach any more (not the document, not the undo history)."""
        with self._lock:
            for r in [r for r in self._runs if r not in runs]:
                del self._runs[r]
