"""Atomic file writes: a file is written under a temporary name beside its target and renamed over it, so a
reader (or a kill at any moment) sees the old file or the new one, never a part of either.

Temporaries are named `.<name>.tmp-<pid>-<random>`; one left by a process that is gone (a kill, a power cut)
is removed the next time anything writes that target, so failed writes leave no stray files behind.
"""

from __future__ import annotations

import json
import os
import re
import secrets
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

publish = os.replace          # the one call that makes a written file visible (a seam for failure tests)
_TEMPORARY = re.compile(r"\.(?P<name>.+)\.tmp-(?P<pid>\d+)(-[0-9a-f]+)?(?P<suffix>\.[A-Za-z0-9]+)?")


def temporary_name(path: Path, suffix: str = "") -> Path:
    return path.with_name(f".{path.name}.tmp-{os.getpid()}-{secrets.token_hex(4)}{suffix}")


def pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale_temporaries(folder: Path, name: str | None = None) -> list[Path]:
    """Delete the temporaries in `folder` (of target `name`, or of any target) whose writer is gone."""
    removed = []
    try:
        entries = list(Path(folder).iterdir())
    except OSError:
        return removed
    for p in entries:
        m = _TEMPORARY.fullmatch(p.name)
        if not m or (name is not None and m["name"] != name) or pid_alive(int(m["pid"])):
            continue
        try:
            if p.is_dir() and not p.is_symlink():
                import shutil
                shutil.rmtree(p, ignore_errors=True)
            else:
                p.unlink()
            removed.append(p)
        except OSError:
            pass
    return removed


def fsync_path(path: Path) -> None:
    """Flush a file or folder to disk (best effort: some filesystems refuse folders)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextmanager
def atomic_path(path: str | os.PathLike, *, durable: bool = False, keep_suffix: bool = False,
                mode: int | None = None) -> Iterator[Path]:
    """Yield a temporary path beside `path` to write; on success it replaces `path` in one rename.

    keep_suffix: the temporary ends in the target's suffix (writers that pick a format by the file name).
    durable: fsync the file and its folder, so a power cut after the rename keeps the new file.
    mode: permission bits of the new file (default: those of the file it replaces, else 0o644).
    On any exception the temporary is removed and `path` is untouched.
    """
    path = Path(path)
    remove_stale_temporaries(path.parent, path.name)
    tmp = temporary_name(path, path.suffix if keep_suffix else "")
    try:
        yield tmp
        if durable:
            fsync_path(tmp)
        if mode is None:
            mode = (path.stat().st_mode & 0o777) if path.is_file() else 0o644
        os.chmod(tmp, mode)
        publish(tmp, path)
        if durable:
            fsync_path(path.parent)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def write_bytes_atomic(path: str | os.PathLike, data: bytes, *, durable: bool = False) -> Path:
    path = Path(path)
    with atomic_path(path, durable=durable) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)
    return path


def write_text_atomic(path: str | os.PathLike, text: str, *, durable: bool = False) -> Path:
    return write_bytes_atomic(path, text.encode("utf-8"), durable=durable)


def write_json_atomic(path: str | os.PathLike, data, *, durable: bool = False, indent: int | None = 1) -> Path:
    """JSON with NaN and infinity refused (they are not JSON: other readers reject the file)."""
    return write_text_atomic(path, json.dumps(data, indent=indent, allow_nan=False), durable=durable)


# ---- whole folders ----------------------------------------------------------------------------------------

_RENAME_EXCHANGE = 2


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one step (Linux renameat2 RENAME_EXCHANGE); False where the system cannot."""
    import ctypes
    import ctypes.util
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd = -100
    result = renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), _RENAME_EXCHANGE)
    if result == 0:
        return True
    err = ctypes.get_errno()
    if err in (22, 38, 95):          # EINVAL, ENOSYS, EOPNOTSUPP: this filesystem or kernel cannot
        return False
    raise OSError(err, os.strerror(err), str(b))


def _old_name(path: Path) -> Path:
    return path.with_name(f".{path.name}.old-{os.getpid()}-{secrets.token_hex(4)}")


_OLD = re.compile(r"\.(?P<name>.+)\.old-(?P<pid>\d+)-[0-9a-f]+")


def settle_folder(path: Path) -> None:
    """Finish what a killed atomic_folder left beside `path`: if `path` is gone, put the previous folder back;
    then remove the stale temporaries."""
    import shutil
    parent = path.parent
    try:
        entries = list(parent.iterdir())
    except OSError:
        return
    olds = [p for p in entries if (m := _OLD.fullmatch(p.name)) and m["name"] == path.name
            and not pid_alive(int(m["pid"]))]
    if olds and not path.exists():
        newest = max(olds, key=lambda p: p.stat().st_mtime)
        os.rename(newest, path)
        olds.remove(newest)
    for p in olds:
        shutil.rmtree(p, ignore_errors=True)
    remove_stale_temporaries(parent, path.name)


@contextmanager
def atomic_folder(path: str | os.PathLike, *, durable: bool = False) -> Iterator[Path]:
    """Yield an empty staging folder beside `path`; on success it replaces `path` (a folder or nothing) as a
    whole, in one exchange where the system has one. A kill at any moment leaves the previous folder or the
    new one at `path`; leftovers are removed by the next call for the same path."""
    import shutil
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    settle_folder(path)
    staging = temporary_name(path)
    staging.mkdir()
    try:
        yield staging
        if durable:
            for p in staging.rglob("*"):
                fsync_path(p)
            fsync_path(staging)
        if not path.exists():
            os.rename(staging, path)
        elif not path.is_dir() or path.is_symlink():
            raise OSError(20, "not a folder", str(path))
        elif _exchange(staging, path):
            shutil.rmtree(staging, ignore_errors=True)        # now the previous folder
        else:
            old = _old_name(path)
            os.rename(path, old)
            os.rename(staging, path)
            shutil.rmtree(old, ignore_errors=True)
        if durable:
            fsync_path(path.parent)
    finally:
        if staging.exists():
            shutil.rmtree(staging, ignore_errors=True)
