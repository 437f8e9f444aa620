"""The recent-projects list: a small JSON file shared by all sessions."""

from __future__ import annotations

import os
from pathlib import Path

from . import project_files as pf


class RecentFiles:
    """The projects opened or saved lately, newest first, in a small JSON file shared by all sessions."""

    def __init__(self, path: str | os.PathLike, limit: int = 10):
        self.path = pf._absolute(path)
        self.limit = int(limit)

    def add(self, folder: str | os.PathLike) -> None:
        folder = str(pf._absolute(folder))
        entries = [folder] + [e for e in self._read() if e != folder]
        pf._write_json_atomic(self.path, {"version": 1, "projects": entries[:self.limit]}, durable=False)

    def items(self) -> list[Path]:
        """The folders that still exist."""
        return [Path(e) for e in self._read() if Path(e).is_dir()][:self.limit]

    def _read(self) -> list[str]:
        data = pf._read_json_quietly(self.path)
        entries = data.get("projects") if isinstance(data, dict) else None
        if not isinstance(entries, list):
            return []
        seen, out = set(), []
        for e in entries:
            if isinstance(e, str) and e not in seen:
                seen.add(e)
                out.append(e)
        return out
