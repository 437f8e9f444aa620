"""A project on disk: one folder, saved and opened atomically (autosave.py keeps one per session; recent_files.py
lists the last ones).

A project is one folder:

    project.json                 format and version, the Document dict, an index of the runs saved
    photo.<ext>, photo-2.<ext>…  a copy of each photo (the document names them by these relative names)
    runs/<run>/                  one ResultStore entry as plain images:
        candidate_<k>.png        sRGB, 8-bit
        pbr_<k>_albedo.png       sRGB, 8-bit         pbr_<k>_normal.png     encoded normal, 16-bit
        pbr_<k>_roughness.png    16-bit              pbr_<k>_metallic.png   8-bit
        pbr_<k>_height.png       16-bit (when the maps have one)
        print_<k>.png            RGBA straight alpha, 8-bit
        crop.png                 what the backend saw, 8-bit
        info.json                RunResult.info

Why a whole-folder swap: a save is written into a hidden sibling folder and renamed into place, so a crash
at any moment leaves the old project or the new one, never a mix of both; opening a folder finishes or
undoes a swap a crash cut short. Runs never change once made, so a save hard-links the files of runs it
already wrote (or read) instead of encoding their pixels again, which keeps saves and autosaves fast.
"""

from __future__ import annotations

import copy
import json
import os
import re
import secrets
import shutil
import tempfile
import threading
import time
import weakref
from contextlib import contextmanager
from pathlib import Path
from typing import Optional

import numpy as np

from common.atomic_files import fsync_path, write_json_atomic
from inference.extraction import PBRMaps
from inference.jsonable import jsonable
from common.image_io import ImageReadError, read_image, to_grey, to_rgb, write_image

from .document import Document
from .results import ResultStore, RunResult, SpilledRun

FORMAT = "fabricdiffusion-project"
FORMAT_VERSION = 1
PROJECT_JSON = "project.json"
RUNS_DIR = "runs"
MAX_PROJECT_JSON_BYTES = 64_000_000   # the document and run index; pixels live in their own files
MAX_RUNS = 4096
MAX_RUN_FILES = 64                     # candidates, PBR sets or prints of one run
DURABLE = True          # fsync what a save wrote before swapping it in (a power cut then keeps a whole project)


class ProjectError(ValueError):
    """A project that cannot be opened or saved; the message says which folder and what to do."""


# ================================================================================================
# saving
# ================================================================================================

def save_project(folder: str | os.PathLike, doc: Document, store: ResultStore, runs: set[int] | None = None,
                 *, photo_base: str | os.PathLike | None = None) -> Path:
    """Write doc and the pixels of `runs` (default: the runs doc's captures hold) as the project `folder`.

    Each photo is copied in (photo.<ext>, photo-2.<ext>, ...) and project.json names it by that relative
    name. A relative photo name is looked up in photo_base (default: the project last opened or saved here),
    then in `folder`.
    Returns the folder's absolute path. Raises ProjectError; on any failure the old project is untouched.
    """
    folder = _absolute(folder)
    doc_dict = doc.to_dict()
    wanted = _runs_of(doc_dict) if runs is None else {int(r) for r in runs}
    available = store.runs()
    results = {r: available[r] for r in sorted(wanted) if r in available}
    base = _absolute(photo_base) if photo_base is not None else _last_project.get()
    resolve_photo_references(doc_dict, base, folder)
    doc_dict["garment"] = _resolve_reference(doc_dict.get("garment", ""), base, folder)
    _save(folder, doc_dict, results)
    _last_project.set(folder)
    return folder


def _save(folder: Path, doc_dict: dict, results: dict[int, RunResult]) -> None:
    try:
        with _folder_lock(folder):
            _settle(folder)
            if folder.exists() and not folder.is_dir():
                raise ProjectError(f"{folder}: is a file; choose a folder to save the project in")
            if folder.is_dir() and not (folder / PROJECT_JSON).is_file() and any(folder.iterdir()):
                raise ProjectError(f"{folder}: the folder is not empty and is not a FabricDiffusion project; "
                                   "choose an empty or new folder")
            folder.parent.mkdir(parents=True, exist_ok=True)
            staging = Path(tempfile.mkdtemp(prefix=f".{folder.name}.new-{os.getpid()}-", dir=folder.parent))
            try:
                written = _write_project(staging, folder, doc_dict, results)
                _swap_in(staging, folder)
            finally:
                if staging.exists():
                    shutil.rmtree(staging, ignore_errors=True)
            _registry.replace_folder(folder, written)
    except OSError as exc:
        raise ProjectError(f"could not save the project {folder}: {exc.strerror or exc}"
                           f"{' (' + exc.filename + ')' if isinstance(exc.filename, str) else ''}") from exc


def _write_project(staging: Path, old: Path, doc_dict: dict,
                   results: dict[int, RunResult]) -> list[tuple[np.ndarray, int, str]]:
    """Everything into `staging`, project.json last: its presence marks the folder complete."""
    old_meta = _read_json_quietly(old / PROJECT_JSON)
    doc_dict, photo_sources = _write_photos(staging, old, old_meta, doc_dict)
    doc_dict = dict(doc_dict, garment=_write_garment(staging, doc_dict.get("garment", "")))
    index, written = {}, []
    for run, result in results.items():
        rel_dir = f"{RUNS_DIR}/{run}"
        if isinstance(result, SpilledRun):            # its files wait on disk already: link them
            index[str(run)] = _link_spilled_run(result, staging / rel_dir)
            continue
        entry, files = write_run(staging, rel_dir, result, prefer=old)
        written += files
        index[str(run)] = entry
    meta = {"format": FORMAT, "version": FORMAT_VERSION, "saved_at": time.time(),
            "photo_source": photo_sources.get(doc_dict.get("photo", "")), "photo_sources": photo_sources,
            "document": jsonable(doc_dict), "runs": index}
    _write_json_atomic(staging / PROJECT_JSON, meta)
    _fsync(staging)
    return written


def write_run(folder: Path, rel_dir: str, result: RunResult, prefer: Optional[Path] = None, durable: bool = True
              ) -> tuple[dict, list[tuple[np.ndarray, int, str]]]:
    """One run's images and info.json into folder/rel_dir (a new folder), linking files that already hold
    the same pixels. Returns its index entry and the (pixels, bits, path) of the images written."""
    (folder / rel_dir).mkdir(parents=True)
    entry = {"kind": result.kind, "candidates": len(result.candidates),
             "pbr": {str(k): {"height": m.height is not None, "estimator": m.estimator}
                     for k, m in sorted(result.pbr.items())},
             "prints": sorted(int(k) for k in result.prints), "crop": result.crop is not None, "files": []}
    written = []
    for name, pixels, bits in _run_images(result):
        rel = f"{rel_dir}/{name}"
        if not _reuse(pixels, bits, folder / rel, prefer=prefer):
            _encode(folder / rel, pixels, bits)
            if durable:
                _fsync(folder / rel)
        written.append((pixels, bits, rel))
        entry["files"].append(name)
    _write_json_atomic(folder / rel_dir / "info.json", jsonable(result.info))
    entry["files"].append("info.json")
    if durable:
        _fsync(folder / rel_dir)
    return entry, written


def _link_spilled_run(spilled: SpilledRun, dest: Path) -> dict:
    dest.mkdir(parents=True)
    for name in spilled.entry["files"]:
        source = spilled.folder / spilled.rel_dir / name
        if not _link(source, dest / name):
            shutil.copyfile(source, dest / name)
            _fsync(dest / name)
    _fsync(dest)
    return dict(spilled.entry)


def read_run(folder: Path, rel_dir: str, entry: dict) -> RunResult:
    """A run written by write_run, back (ProjectError when its files are gone or damaged); its files are
    remembered, so a save links them instead of encoding the pixels again."""
    try:
        result, files = _load_run(folder, 0, entry, rel_dir=rel_dir)
    except _RunUnreadable as exc:
        raise ProjectError(str(exc)) from exc
    _registry.add(folder, files)
    return result


def _run_images(result: RunResult) -> list[tuple[str, np.ndarray, int]]:
    """(file name, pixels, bits) of every image a run is saved as."""
    images = [(f"candidate_{k}.png", c) for k, c in enumerate(result.candidates)]
    for k, maps in sorted(result.pbr.items()):
        images += [(f"pbr_{k}_albedo.png", maps.albedo), (f"pbr_{k}_normal.png", maps.normal),
                   (f"pbr_{k}_roughness.png", maps.roughness), (f"pbr_{k}_metallic.png", maps.metallic)]
        if maps.height is not None:
            images.append((f"pbr_{k}_height.png", maps.height))
    images += [(f"print_{k}.png", rgba) for k, rgba in sorted(result.prints.items())]
    if result.crop is not None:
        images.append(("crop.png", result.crop))
    return [(name, pixels, _bits_of(name)) for name, pixels in images]


def _encode(path: Path, pixels: np.ndarray, bits: int) -> None:
    write_image(path, pixels, bits=bits)        # RGBA prints keep straight alpha (common.image_io)


def _read_straight_rgba(path: Path) -> np.ndarray:
    return _to_rgba(read_image(path))


def _bits_of(name: str) -> int:
    """16 bits where 8 would band: normals and the linear maps; colour is fine at 8."""
    return 16 if name.endswith(("_normal.png", "_roughness.png", "_height.png")) else 8


def resolve_photo_references(doc_dict: dict, base: Optional[Path], folder: Path) -> None:
    """Every photo reference of the document dict (the open photo and doc.photos) as an absolute path."""
    doc_dict["photo"] = _resolve_reference(doc_dict.get("photo", ""), base, folder)
    for ref in doc_dict.get("photos") or []:
        ref["path"] = _resolve_reference(ref.get("path", ""), base, folder)


def file_identity(path) -> str:
    """A file's content hash (hex): a photo's id, the same for the file and its copy in a saved project."""
    import hashlib
    digest = hashlib.sha1()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _write_photos(staging: Path, old: Path, old_meta: Optional[dict], doc_dict: dict) -> tuple[dict, dict]:
    """Copy every photo in and name it by its file in the project: a photo that already is a project's copy
    keeps its name, the others take the first free one of photo.<ext>, photo-2.<ext>, ... Returns the
    document dict with those names and, per name, where the photo came from (photo_sources)."""
    current, current_id = doc_dict.get("photo", ""), doc_dict.get("photo_id", "")
    refs = []
    for r in doc_dict.get("photos") or []:
        r = dict(r)
        if current and current_id and r.get("id") == current_id:
            r["path"] = current                       # the open photo's path is the one the app keeps current
        if not (r.get("id") and any(o.get("id") == r["id"] for o in refs)):
            refs.append(r)
    if current and not any(r.get("path") == current for r in refs):
        refs.insert(0, {"id": doc_dict.get("photo_id", ""), "path": current, "strokes": []})
    refs = [r for r in refs if r.get("path")]
    taken: set[str] = set()
    names: dict[str, str] = {}                        # absolute source path -> name in the project
    for r in refs:                                    # project copies keep their names
        source = Path(r["path"])
        if _is_project_photo(source) and source.name not in taken:
            names[r["path"]] = source.name
            taken.add(source.name)
    for r in refs:
        if r["path"] in names:
            continue
        suffix = Path(r["path"]).suffix.lower()
        k = 1
        while (name := "photo" + ("" if k == 1 else f"-{k}") + suffix) in taken:
            k += 1
        names[r["path"]] = name
        taken.add(name)
    sources = {}
    for r in refs:
        name = names[r["path"]]
        if name not in sources:
            sources[name] = _write_photo(staging, old, old_meta, r["path"], name)
        if not r.get("id"):
            r["id"] = file_identity(staging / name)
        r["path"] = name
    out = dict(doc_dict, photos=refs, photo=names.get(current, ""))
    if current and not out.get("photo_id"):
        out["photo_id"] = next(r["id"] for r in refs if r["path"] == out["photo"])
    return out, sources


def _is_project_photo(source: Path) -> bool:
    return source.name.startswith("photo") and (source.parent / PROJECT_JSON).is_file()


def _old_photo_source(old_meta: Optional[dict], name: str) -> Optional[dict]:
    if not isinstance(old_meta, dict):
        return None
    sources = old_meta.get("photo_sources")
    if isinstance(sources, dict):
        record = sources.get(name)
        return record if isinstance(record, dict) else None
    if _dict_get(old_meta, "document", "photo") == name and isinstance(old_meta.get("photo_source"), dict):
        return old_meta["photo_source"]             # a project saved before photos_sources
    return None


def _write_photo(staging: Path, old: Path, old_meta: Optional[dict], photo: str, name: str) -> Optional[dict]:
    """Copy one photo in as `name`; returns where it came from (path, size, mtime) so the next save can reuse
    the old copy instead of copying again, even after the original is gone."""
    source = Path(photo)
    old_source = _old_photo_source(old_meta, name)
    old_copy = old / name
    same_as_before = isinstance(old_source, dict) and old_source.get("path") == str(source)
    if source.is_file():
        stat = source.stat()
        record = {"path": str(source), "size": stat.st_size, "mtime_ns": stat.st_mtime_ns}
        if (same_as_before and old_copy.is_file()
                and (old_source.get("size"), old_source.get("mtime_ns")) == (stat.st_size, stat.st_mtime_ns)
                and _link(old_copy, staging / name)):
            return record
        if _is_project_photo(source):
            # a project's own copy: never edited in place, so a link is as good as a copy
            if not _link(source, staging / name):
                shutil.copyfile(source, staging / name)
        else:
            # the user's original: copy it, so editing it later cannot change the project
            shutil.copyfile(source, staging / name)
        _fsync(staging / name)
        return record
    if same_as_before and old_copy.is_file() and _link(old_copy, staging / name):
        return old_source
    raise ProjectError(f"the photo {source} is missing, so the project cannot include it; "
                       "open the photo again or choose another")


def _write_garment(staging: Path, garment: str) -> str:
    """Copy the garment mesh in as garment.<ext> (a project holds its own files); '' is the bundled default."""
    if not garment:
        return ""
    source = Path(garment)
    if not source.is_file():
        raise ProjectError(f"the garment {str(source)!r} is missing, so the project cannot include it; "
                           "open the garment again or choose another")
    name = "garment" + source.suffix.lower()
    if not _link(source, staging / name):
        shutil.copyfile(source, staging / name)
    _fsync(staging / name)
    return name


def _resolve_reference(name: str, base: Optional[Path], folder: Path) -> str:
    """An absolute path for doc.photo or doc.garment (or '' for none). An absolute path is a file the user
    opened; a relative name belongs to the project the document came from (`base` when known, else the
    folder being saved to) and must be a file inside it, reached through no symbolic link."""
    if not name:
        return ""
    p = Path(name).expanduser()
    if p.is_absolute():
        return str(p)
    return str(_absolute(contained_file(base or folder, name, f"'{name[:80]}'")))


def contained_file(folder: Path, name, what: str, error=None) -> Path:
    """folder/name, where name is a relative path that stays inside `folder` and passes through no symbolic
    link; otherwise `error` (ProjectError by default) before anything is read. A project refers only to
    files inside its own folder, so opening and re-saving a crafted one can neither read nor copy others."""
    error = error or ProjectError
    if (not isinstance(name, str) or not name or len(name) > 255 or "\\" in name
            or any(ord(ch) < 32 or ord(ch) == 127 for ch in name)):
        raise error(f"{folder}: {what} is not a file name ({str(name)[:60]!r})")
    parts = Path(name).parts
    if os.path.isabs(name) or name.startswith("~") or any(part in ("..", ".") for part in parts):
        raise error(f"{folder}: {what} '{name[:80]}' is outside the project folder; a project refers only "
                    "to files inside its own folder")
    path = folder
    for part in parts:
        path = path / part
        if path.is_symlink():
            raise error(f"{folder}: {what} '{name[:80]}' is a symbolic link; a project holds its own files, "
                        "never links to others")
    return path


def _swap_in(staging: Path, folder: Path) -> None:
    """Replace `folder` by `staging` with two renames; on failure put the old folder back."""
    old = None
    if folder.exists():
        old = folder.parent / f".{folder.name}.old-{os.getpid()}-{secrets.token_hex(4)}"
        os.rename(folder, old)
    try:
        os.rename(staging, folder)
    except BaseException:
        if old is not None and not folder.exists():
            try:
                os.rename(old, folder)
            except OSError:
                pass            # _settle puts one of the two complete folders back on the next open or save
        raise
    _fsync(folder.parent)
    if old is not None:
        try:
            shutil.rmtree(old, ignore_errors=True)
        except OSError:
            pass                # the new project is in place; _settle removes the old one later


_LEFTOVER = re.compile(r"\.(?P<name>.+)\.(?P<stage>new|old)-(?P<pid>\d+)-[0-9a-z_]+")


def _settle(folder: Path) -> None:
    """Finish what a crashed save left: if `folder` is gone, rename back the complete project beside it (a
    complete new one before an old one); then remove the leftovers. Leftovers of a save another live process
    is making are left alone."""
    parent = folder.parent
    if not parent.is_dir():
        return
    leftovers = []
    for p in parent.iterdir():
        m = _LEFTOVER.fullmatch(p.name)
        if not m or m["name"] != folder.name or not p.is_dir():
            continue
        pid = int(m["pid"])
        if pid != os.getpid() and _pid_alive(pid):
            continue
        leftovers.append((m["stage"], p))
    if not leftovers:
        return
    if not folder.exists():
        complete = [(stage == "new", p.stat().st_mtime, p) for stage, p in leftovers if (p / PROJECT_JSON).is_file()]
        if complete:
            best = max(complete)[2]
            os.rename(best, folder)
            leftovers = [(s, p) for s, p in leftovers if p != best]
    for _, p in leftovers:
        shutil.rmtree(p, ignore_errors=True)


# ================================================================================================
# opening
# ================================================================================================

def open_project(folder: str | os.PathLike) -> tuple[Document, ResultStore]:
    """Read a project folder. doc.photo is the relative name of its photo copy.

    A run whose files are missing or damaged does not stop the open: its captures come back 'failed' with a
    message and no run, so they can be run again. Captures that were queued or running come back 'cancelled'.
    """
    doc, store = read_project(folder)
    project_opened(folder)
    return doc, store


def read_project(folder: str | os.PathLike) -> tuple[Document, ResultStore]:
    """open_project without making `folder` the project that later saves resolve a relative photo against.
    Safe on any thread: a background open reads with this while the current document stays in use (and is
    still saved against its own folder), then calls project_opened once the read document becomes current."""
    doc, store, _ = _open(_absolute(folder))
    return doc, store


def project_opened(folder: str | os.PathLike) -> None:
    """`folder` holds the current document now: a save without photo_base resolves its relative photo there."""
    _last_project.set(_absolute(folder))


def _open(folder: Path) -> tuple[Document, ResultStore, dict]:
    with _folder_lock(folder):
        try:
            _settle(folder)
        except OSError:
            pass                # a read-only place: open what is there
        meta = _read_meta(folder)
        try:
            doc = Document.from_dict(copy.deepcopy(meta["document"]))
        except (TypeError, ValueError, AttributeError, KeyError) as exc:
            raise ProjectError(f"{folder}: the document in {PROJECT_JSON} is damaged ({exc})") from exc
        for c in doc.captures:
            c.settings.checkpoint = ""    # weights never come from a project file: the user picks the folder
        if doc.garment and not contained_file(folder, doc.garment, "the project's garment").is_file():
            raise ProjectError(f"{folder}: the project's garment {doc.garment[:80]!r} is missing; copy it back "
                               "into the folder under that name")
        if any(sep in doc.view.environment for sep in ("/", "\\")) or doc.view.environment.startswith("."):
            raise ProjectError(f"{folder}: view.environment must name a bundled environment, not a path "
                               f"({doc.view.environment[:80]!r})")
        for name in dict.fromkeys([doc.photo] + [p.path for p in doc.photos]):
            if name and not contained_file(folder, name, "the project's photo").is_file():
                raise ProjectError(f"{folder}: the project's photo '{name}' is missing; "
                                   "copy the photo back into the folder under that name")
        store = ResultStore()
        failures, loaded = {}, []
        index = meta.get("runs") if isinstance(meta.get("runs"), dict) else {}
        if len(index) > MAX_RUNS:
            raise ProjectError(f"{folder}: {PROJECT_JSON} lists {len(index)} runs (at most {MAX_RUNS})")
        for key, entry in index.items():
            try:
                run = int(key)
            except ValueError:
                continue
            try:
                result, files = _load_run(folder, run, entry)
            except _RunUnreadable as exc:
                failures[run] = str(exc)
                continue
            store.put(run, result)
            loaded += files
        _settle_captures(doc, store, failures)
        _registry.replace_folder(folder, loaded)
    return doc, store, meta


def _read_meta(folder: Path) -> dict:
    if not folder.exists():
        raise ProjectError(f"{folder}: no such project folder")
    if not folder.is_dir():
        raise ProjectError(f"{folder}: is a file, not a project folder")
    path = folder / PROJECT_JSON
    if not path.is_file():
        raise ProjectError(f"{folder}: not a FabricDiffusion project ({PROJECT_JSON} is missing)")
    try:
        size = path.stat().st_size
        if size > MAX_PROJECT_JSON_BYTES:
            raise ProjectError(f"{folder}: {PROJECT_JSON} is {size / 1e6:.0f} MB, more than a project holds "
                               f"(at most {MAX_PROJECT_JSON_BYTES // 1_000_000} MB); it is not opened")
        meta = json.loads(path.read_text(encoding="utf-8"))
    except RecursionError as exc:
        raise ProjectError(f"{folder}: {PROJECT_JSON} is damaged (nested too deeply to read)") from exc
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        if isinstance(exc, ProjectError):
            raise
        raise ProjectError(f"{folder}: {PROJECT_JSON} is damaged and cannot be read ({exc})") from exc
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise ProjectError(f"{folder}: {PROJECT_JSON} is not a FabricDiffusion project file")
    version = meta.get("version")
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise ProjectError(f"{folder}: {PROJECT_JSON} is damaged (format version {version!r})")
    if version > FORMAT_VERSION:
        raise ProjectError(f"{folder}: the project was saved by a newer FabricDiffusion (project format "
                           f"{version}; this version opens format {FORMAT_VERSION} and older); update to open it")
    if not isinstance(meta.get("document"), dict):
        raise ProjectError(f"{folder}: {PROJECT_JSON} is damaged (it holds no document)")
    return meta


class _RunUnreadable(Exception):
    """One run's files are missing or damaged; the message goes on its captures."""


def _load_run(folder: Path, run: int, entry, rel_dir: Optional[str] = None
              ) -> tuple[RunResult, list[tuple[np.ndarray, int, str]]]:
    rel_dir = rel_dir or f"{RUNS_DIR}/{run}"
    try:
        kind = str(entry["kind"])
        n = int(entry["candidates"])
        pbr_entries = {int(k): dict(v) for k, v in dict(entry.get("pbr") or {}).items()}
        pbr_keys = {k: bool(v.get("height")) for k, v in pbr_entries.items()}
        print_keys = [int(k) for k in entry.get("prints") or []]
        has_crop = bool(entry.get("crop"))
        if not 0 <= n <= MAX_RUN_FILES or len(pbr_keys) > MAX_RUN_FILES or len(print_keys) > MAX_RUN_FILES:
            raise ValueError(f"more than {MAX_RUN_FILES} images of one kind")
        if any(k < 0 for k in [*pbr_keys, *print_keys]):
            raise ValueError("a negative image index")
    except (KeyError, TypeError, ValueError, AttributeError, OverflowError) as exc:
        raise _RunUnreadable(f"the project's record of run {run} is damaged ({exc}); run it again") from exc
    names = [f"candidate_{k}.png" for k in range(n)]
    for k, height in sorted(pbr_keys.items()):
        names += [f"pbr_{k}_{m}.png" for m in ("albedo", "normal", "roughness", "metallic")]
        names += [f"pbr_{k}_height.png"] if height else []
    names += [f"print_{k}.png" for k in sorted(print_keys)] + (["crop.png"] if has_crop else []) + ["info.json"]
    for name in names:
        contained_file(folder, f"{rel_dir}/{name}", "a result file", error=_RunUnreadable)
    missing = [name for name in names if not (folder / rel_dir / name).is_file()]
    if missing:
        shown = ", ".join(missing[:3]) + (f" and {len(missing) - 3} more" if len(missing) > 3 else "")
        raise _RunUnreadable(f"the results of this capture are missing from the project ({rel_dir}/: {shown}); "
                             "run it again")
    files: list[tuple[np.ndarray, int, str]] = []

    def image(name: str, reader) -> np.ndarray:
        try:
            pixels = reader(folder / rel_dir / name)
        except (ImageReadError, OSError) as exc:
            raise _RunUnreadable(f"the file {rel_dir}/{name} is damaged ({exc}); run the capture again") from exc
        files.append((pixels, _bits_of(name), f"{rel_dir}/{name}"))
        return pixels

    result = RunResult(kind=kind, candidates=[image(f"candidate_{k}.png", _rgb) for k in range(n)])
    for k, height in sorted(pbr_keys.items()):
        result.pbr[k] = PBRMaps(albedo=image(f"pbr_{k}_albedo.png", _rgb),
                                normal=image(f"pbr_{k}_normal.png", _rgb),
                                roughness=image(f"pbr_{k}_roughness.png", _grey),
                                metallic=image(f"pbr_{k}_metallic.png", _grey),
                                height=image(f"pbr_{k}_height.png", _grey) if height else None,
                                estimator=str(pbr_entries[k].get("estimator", "analytic")))
    for k in sorted(print_keys):
        result.prints[k] = image(f"print_{k}.png", _read_straight_rgba)
    if has_crop:
        result.crop = image("crop.png", _rgb)
    try:
        info = json.loads((folder / rel_dir / "info.json").read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise _RunUnreadable(f"the file {rel_dir}/info.json is damaged ({exc}); run the capture again") from exc
    result.info = info if isinstance(info, dict) else {}
    return result, files


def _rgb(path: Path) -> np.ndarray:
    return to_rgb(read_image(path))


def _grey(path: Path) -> np.ndarray:
    return to_grey(read_image(path))


def _to_rgba(pixels: np.ndarray) -> np.ndarray:
    if pixels.ndim == 3 and pixels.shape[2] >= 4:
        return np.ascontiguousarray(pixels[:, :, :4])
    rgb = to_rgb(pixels)
    return np.concatenate([rgb, np.ones(rgb.shape[:2] + (1,), np.float32)], axis=2)


def _settle_captures(doc: Document, store: ResultStore, failures: dict[int, str]) -> None:
    """What a capture's status means once no job is running for it."""
    for c in doc.captures:
        if c.status in ("queued", "running"):
            c.status, c.message = "cancelled", "stopped: the project was saved before this capture finished"
            if c.run and store.get(c.run) is None:
                c.run = 0
        elif c.run and store.get(c.run) is None:
            c.message = failures.get(c.run, f"the results of run {c.run} were not saved with the project; "
                                            "run it again")
            c.status, c.run = "failed", 0


# ================================================================================================
# reusing files already written
# ================================================================================================

class _FileRegistry:
    """Which pixel arrays already sit in which project file, so a save links that file instead of encoding
    the array again. Keyed by the array object itself (runs never change their arrays in place)."""

    def __init__(self):
        self._lock = threading.Lock()
        # (id(array), bits) -> [(weakref to the array, folder, file inside it)]
        self._files: dict[tuple[int, int], list[tuple[weakref.ref, Path, str]]] = {}

    def replace_folder(self, folder: Path, files: list[tuple[np.ndarray, int, str]]) -> None:
        """`folder` now holds exactly these files (array, bits it was written with, relative path)."""
        with self._lock:
            for key in list(self._files):
                kept = [e for e in self._files[key] if e[1] != folder and e[0]() is not None]
                if kept:
                    self._files[key] = kept
                else:
                    del self._files[key]
            for pixels, bits, rel in files:
                self._files.setdefault((id(pixels), bits), []).append((weakref.ref(pixels), folder, rel))

    def add(self, folder: Path, files: list[tuple[np.ndarray, int, str]]) -> None:
        """These files of `folder` hold these arrays too (the folder's other entries stay)."""
        with self._lock:
            for pixels, bits, rel in files:
                self._files.setdefault((id(pixels), bits), []).append((weakref.ref(pixels), folder, rel))

    def forget_folder(self, folder: Path) -> None:
        self.replace_folder(folder, [])

    def places(self, pixels: np.ndarray, bits: int, prefer: Path) -> list[Path]:
        with self._lock:
            entries = [e for e in self._files.get((id(pixels), bits), []) if e[0]() is pixels]
        entries.sort(key=lambda e: e[1] != prefer)
        return [folder / rel for _, folder, rel in entries]


_registry = _FileRegistry()


def _reuse(pixels: np.ndarray, bits: int, dest: Path, prefer: Path) -> bool:
    """Link (or copy) a file that already holds exactly these pixels at this bit depth; False if none does."""
    for source in _registry.places(pixels, bits, prefer):
        if _link(source, dest):
            return True
        try:
            shutil.copyfile(source, dest)
            return True
        except OSError:
            continue            # moved away by a save of that folder meanwhile: try the next, or encode
    return False


def _link(source: Path, dest: Path) -> bool:
    try:
        os.link(source, dest)
        return True
    except OSError:
        return False


# ================================================================================================
# small helpers
# ================================================================================================

class _LastProject:
    """The project this process last opened or saved: where relative photo names point."""

    def __init__(self):
        self._lock = threading.Lock()
        self._folder: Optional[Path] = None

    def get(self) -> Optional[Path]:
        with self._lock:
            return self._folder

    def set(self, folder: Path) -> None:
        with self._lock:
            self._folder = folder


_last_project = _LastProject()
_folder_locks: dict[Path, threading.Lock] = {}
_folder_locks_guard = threading.Lock()


@contextmanager
def _folder_lock(folder: Path):
    """One save or open of a folder at a time within this process (the autosave thread included)."""
    with _folder_locks_guard:
        lock = _folder_locks.setdefault(folder, threading.Lock())
    with lock:
        yield


def _runs_of(doc_dict: dict) -> set[int]:
    return {int(c.get("run") or 0) for c in doc_dict.get("captures", [])} - {0}


def _absolute(path: str | os.PathLike) -> Path:
    return Path(os.path.abspath(os.path.expanduser(os.fspath(path))))


def _dict_get(d, *keys):
    for k in keys:
        if not isinstance(d, dict):
            return None
        d = d.get(k)
    return d


def _read_json_quietly(path: Path):
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return None


def _write_json_atomic(path: Path, data, durable: bool = True) -> None:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(path, data, durable=durable and DURABLE)


def _fsync(path: Path) -> None:
    if DURABLE:
        fsync_path(path)


def _remove_tree(path: Path) -> None:
    """Rename away, then delete: a reader never sees a half-deleted folder."""
    if not path.exists():
        return
    trash = path.parent / f".trash-{path.name}-{secrets.token_hex(4)}"
    try:
        os.rename(path, trash)
    except OSError:
        trash = path
    shutil.rmtree(trash, ignore_errors=True)


def _pid_alive(pid: int, process_start: Optional[str] = None) -> bool:
    """The process exists, and, when its start time is known, is the same process (pids get reused)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass                    # exists, owned by someone else
    except OSError:
        return False
    if process_start:
        now_start = _process_start(pid)
        if now_start is not None and now_start != process_start:
            return False
    return True


def _process_start(pid: int) -> Optional[str]:
    """The process's start time in clock ticks since boot (Linux /proc), which tells a reused pid apart."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
        return stat.rsplit(")", 1)[1].split()[19]
    except (OSError, IndexError):
        return None
