"""Autosave with crash recovery: the project save (project_files.py) into a per-session folder, beside a lock
file naming the process; a folder whose process is gone is what a crashed session left behind, and can be
recovered once."""

from __future__ import annotations

import copy
import os
import secrets
import shutil
import socket
import tempfile
import threading
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Optional

from . import project_files as pf
from .document import Document
from .results import ResultStore, RunResult, SpilledRun


LOCK_JSON = "session.json"
AUTOSAVE_PROJECT = "project"


def default_autosave_root() -> Path:
    """$XDG_STATE_HOME/fabricdiffusion/autosave, by default ~/.local/state/fabricdiffusion/autosave."""
    state = os.environ.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(state) / "fabricdiffusion" / "autosave"


def new_session_folder(autosave_root: str | os.PathLike) -> Path:
    """A fresh folder name for this session's autosaves (not created)."""
    return pf._absolute(autosave_root) / f"{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}-{secrets.token_hex(3)}"


class Autosaver:
    """Saves the document every interval_s while it changes, into `folder`/project, beside a lock file that
    names this process; clear() on a clean exit removes both, so what is left belongs to a crashed session.

    With save_in_background the save runs on a thread that works on a deep copy of the document dict and
    on copies of the store's RunResults (their arrays are shared: runs never change them), so the UI does
    not wait for PNG encoding. A failed autosave never raises: it is kept in last_error and retried later.
    """

    def __init__(self, folder: str | os.PathLike, interval_s: float = 30.0, save_in_background: bool = False):
        self.folder = pf._absolute(folder)
        self.project_folder = self.folder / AUTOSAVE_PROJECT
        self.interval_s = float(interval_s)
        self.save_in_background = save_in_background
        self.last_error = ""
        self.saves = 0                                  # completed autosaves
        self._last_attempt: Optional[float] = None
        self._last_signature = (Document().to_dict(), ())     # an untouched new document is not worth keeping
        self._thread: Optional[threading.Thread] = None
        self._closed = False
        self._write_lock()

    def _write_lock(self) -> None:
        """The session folder appears with its lock file already in it, so find_recoverable never takes a
        starting session for a dead one."""
        lock = {"pid": os.getpid(), "host": socket.gethostname(), "process_start": pf._process_start(os.getpid()),
                "started_at": time.time()}
        if self.folder.is_dir():
            pf._write_json_atomic(self.folder / LOCK_JSON, lock)
            return
        self.folder.parent.mkdir(parents=True, exist_ok=True)
        starting = Path(tempfile.mkdtemp(prefix=".starting-", dir=self.folder.parent))
        try:
            pf._write_json_atomic(starting / LOCK_JSON, lock)
            os.rename(starting, self.folder)
        except OSError:
            if not self.folder.is_dir():
                raise
            pf._write_json_atomic(self.folder / LOCK_JSON, lock)
        finally:
            shutil.rmtree(starting, ignore_errors=True)

    def maybe_save(self, doc: Document, store: ResultStore, now: float | None = None) -> bool:
        """Autosave when interval_s passed since the last one and the document (or its runs) changed since.
        True when a save was made (or started, in the background)."""
        now = time.monotonic() if now is None else float(now)
        if self._closed or self.busy:
            return False
        if self._last_attempt is not None and now - self._last_attempt < self.interval_s:
            return False
        signature = _signature(doc, store)
        if signature == self._last_signature:
            return False
        self._last_attempt, self._last_signature = now, signature
        doc_dict = copy.deepcopy(signature[0])
        pf.resolve_photo_references(doc_dict, pf._last_project.get(), self.project_folder)
        available = store.runs()
        results = {r: _frozen_copy(available[r]) for r in sorted(pf._runs_of(doc_dict)) if r in available}
        if self.save_in_background:
            self._thread = threading.Thread(target=self._save, args=(doc_dict, results), daemon=True,
                                            name="autosave")
            self._thread.start()
        else:
            self._save(doc_dict, results)
        return True

    @property
    def busy(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def wait(self, timeout: float | None = None) -> None:
        """Until a background save in flight has finished."""
        if self._thread is not None:
            self._thread.join(timeout)

    def mark_saved(self, doc: Document, store: ResultStore) -> None:
        """The user saved (or opened) the project: the autosave of older state is of no use to a recovery, so
        remove it, and autosave again only once the document changes."""
        self.wait()
        self._last_signature = _signature(doc, store)
        pf._remove_tree(self.project_folder)
        pf._registry.forget_folder(self.project_folder)

    def clear(self) -> None:
        """On a clean exit: remove this session's autosave and lock file."""
        self._closed = True
        self.wait()
        pf._remove_tree(self.folder)
        pf._registry.forget_folder(self.project_folder)

    def _save(self, doc_dict: dict, results: dict[int, RunResult]) -> None:
        try:
            pf._save(self.project_folder, doc_dict, results)
            self.last_error = ""
            self.saves += 1
        except Exception as exc:          # an autosave must never take the app down
            self.last_error = f"autosave failed: {exc}"
            self._last_signature = None   # try again at the next interval


def _signature(doc: Document, store: ResultStore):
    """What an autosave holds: the document dict and, per run it uses, which result and maps it has."""
    doc_dict = doc.to_dict()
    runs = store.runs()
    used = tuple((r, _run_signature(runs[r])) for r in sorted(pf._runs_of(doc_dict)) if r in runs)
    return doc_dict, used


def _run_signature(result) -> tuple:
    """What an autosave of the run holds: its images (a spilled run: the files it was written as)."""
    if isinstance(result, SpilledRun):
        return ("files", result.entry.get("candidates"), str(result.entry.get("pbr")), str(result.entry.get("prints")))
    return ("pixels", len(result.candidates), tuple(sorted(result.pbr)), tuple(sorted(result.prints)))


def _frozen_copy(result):
    """A RunResult whose dicts the main thread can no longer change (ResultStore.add_pbr adds maps to a run
    in place); the arrays are shared. A spilled run is already immutable."""
    if isinstance(result, SpilledRun):
        return result
    return replace(result, candidates=list(result.candidates), pbr=dict(result.pbr), prints=dict(result.prints),
                   info=copy.deepcopy(result.info))


@dataclass(frozen=True)
class RecoveryCandidate:
    """An autosave a session left when it did not exit cleanly."""
    session_folder: Path
    project_folder: Path
    saved_at: float              # seconds since the epoch
    photo_name: str              # the file name of the photo the document was made from ('' if none)
    captures: int
    pid: int


def find_recoverable(autosave_root: str | os.PathLike) -> list[RecoveryCandidate]:
    """Autosaves of sessions whose process is gone, newest first. Sessions of live processes (this one
    included) are skipped; dead sessions that left no autosave are removed."""
    root = pf._absolute(autosave_root)
    if not root.is_dir():
        return []
    found = []
    for session in root.iterdir():
        if not session.is_dir() or session.name.startswith("."):
            if session.is_dir() and (session.name.startswith(".trash-") or (
                    session.name.startswith(".starting-") and time.time() - session.stat().st_mtime > 3600)):
                shutil.rmtree(session, ignore_errors=True)
            continue
        lock = pf._read_json_quietly(session / LOCK_JSON)
        if isinstance(lock, dict) and _session_alive(lock):
            continue
        project = session / AUTOSAVE_PROJECT
        try:
            with pf._folder_lock(project):
                pf._settle(project)
            meta = pf._read_meta(project)
        except (OSError, pf.ProjectError):
            if not project.exists():
                pf._remove_tree(session)
            continue
        source = meta.get("photo_source") if isinstance(meta.get("photo_source"), dict) else {}
        photo = str(source.get("path") or meta["document"].get("photo") or "")     # the name the user knows
        captures = meta["document"].get("captures")
        saved_at = meta.get("saved_at")
        if not isinstance(saved_at, (int, float)):
            saved_at = (project / pf.PROJECT_JSON).stat().st_mtime
        pid = lock.get("pid") if isinstance(lock, dict) else None
        found.append(RecoveryCandidate(session_folder=session, project_folder=project, saved_at=float(saved_at),
                                       photo_name=Path(photo).name if photo else "",
                                       captures=len(captures) if isinstance(captures, list) else 0,
                                       pid=pid if isinstance(pid, int) else 0))
    found.sort(key=lambda c: c.saved_at, reverse=True)
    return found


def recover(candidate: RecoveryCandidate) -> tuple[Document, ResultStore]:
    """Open a crashed session's autosave. Its photos are absolute paths: each original photo when it is still
    where it was, else the autosave's copy (so save the document before discard_recoverable())."""
    doc, store, meta = pf._open(candidate.project_folder)
    sources = meta.get("photo_sources")
    if not isinstance(sources, dict):
        sources = {doc.photo: meta.get("photo_source")} if doc.photo else {}

    def where(name: str) -> str:
        source = sources.get(name)
        original = Path(source["path"]) if isinstance(source, dict) and isinstance(source.get("path"), str) else None
        if original is not None and original.is_file() and original.stat().st_size == source.get("size"):
            return str(original)
        return str(candidate.project_folder / name)

    if doc.photo:
        doc.photo = where(doc.photo)
    for ref in doc.photos:
        ref.path = where(ref.path)
    return doc, store


def discard_recoverable(candidate: RecoveryCandidate) -> None:
    """The user declined the recovery (or has saved what was recovered)."""
    pf._remove_tree(candidate.session_folder)
    pf._registry.forget_folder(candidate.project_folder)


def _session_alive(lock: dict) -> bool:
    host = lock.get("host")
    if isinstance(host, str) and host and host != socket.gethostname():
        return True             # another machine's session (a shared home): not ours to take
    pid = lock.get("pid")
    if not isinstance(pid, int):
        return False
    return pf._pid_alive(pid, lock.get("process_start"))
