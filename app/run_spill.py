"""Where the app keeps the runs nothing shows: each written once as project files (the same images and bit
depths as a saved project, so a save or an autosave links them instead of encoding again) into a folder of
the session, and read back when a capture, an undo or a save asks for it. ResultStore.spill_cold decides
which runs go; this only writes and reads them."""

from __future__ import annotations

import itertools
import shutil
from pathlib import Path

from . import project_files as pf
from .results import RunResult, SpilledRun


class RunSpill:
    def __init__(self, folder: str | Path):
        self.folder = Path(folder).absolute()
        self.folder.mkdir(parents=True, exist_ok=True)
        self._names = itertools.count(1)

    def write(self, run: int, result: RunResult) -> SpilledRun:
        """The run's files into a new sub-folder (a run spilled again, after new maps, gets another)."""
        rel_dir = f"{pf.RUNS_DIR}/{int(run)}-{next(self._names)}"
        try:
            # no fsync: a crash loses the session's spill with the session (the autosave keeps its own links)
            entry, written = pf.write_run(self.folder, rel_dir, result, durable=False)
        except BaseException:
            shutil.rmtree(self.folder / rel_dir, ignore_errors=True)
            raise
        pf._registry.add(self.folder, written)
        return SpilledRun(self.folder, rel_dir, entry)

    def read(self, spilled: SpilledRun) -> RunResult:
        return pf.read_run(spilled.folder, spilled.rel_dir, spilled.entry)

    def clear(self) -> None:
        pf._registry.forget_folder(self.folder)
        shutil.rmtree(self.folder, ignore_errors=True)
