"""Crash recovery through the real app: a session autosaves and dies without closing; the next one finds
its autosave, recovers the capture with its pixels, and stops offering it."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
pytestmark = pytest.mark.slow          # runs the real app twice: make test-fast leaves it out

CRASH = """
import os, sys
sys.path.insert(0, {root!r})
from app.desktop import DesktopApp
d = DesktopApp(1280, 800, state_dir={state!r}, sample=True, autosave_s=0.0)
for _ in range(3):
    d.frame()
assert d.app.worker.wait_idle(120)
for _ in range(4):
    d.frame()
d.autosaver.wait()
assert d.autosaver.saves >= 1, d.autosaver.last_error
os._exit(0)                      # no clean close: the autosave and the session lock stay behind
"""

RECOVER = """
import sys
sys.path.insert(0, {root!r})
from app.desktop import DesktopApp
from app.autosave import find_recoverable, recover
d = DesktopApp(1280, 800, state_dir={state!r}, sample=True)
assert len(d.recoverable) == 1 and d.recoverable[0].captures == 1, d.recoverable
for _ in range(2):
    d.frame()                    # the Recover / Discard popup is drawn
cand = d.recoverable[0]
doc, store = recover(cand)       # what the Recover button does
d.app.adopt(doc, store, None, saved=False)
assert d.app.history.dirty              # recovered work is not on disk until saved
d.recoverable = []
d._forget_recovered_autosave(cand)
d.frame()
c = d.app.doc.captures[0]
assert c.status == "done" and d.app.store.get(c.run) is not None, c
assert d.app.photo is not None
assert find_recoverable({root_autosave!r}) == []
d.close(clean=True)
print("recovered", c.name)
"""


FAILING_FRAME = """
import sys
sys.path.insert(0, {root!r})
from app.desktop import DesktopApp
d = DesktopApp(1280, 800, state_dir={state!r}, sample=True, autosave_s=0.0)
for _ in range(3):
    d.frame()
assert d.app.worker.wait_idle(120)
for _ in range(4):
    d.frame()
d.autosaver.wait()
assert d.autosaver.saves >= 1, d.autosaver.last_error
folder = d.autosaver.project_folder
def broken(*args, **kwargs):
    raise RuntimeError("a bug in a frame")
d.frame = broken
try:
    d.run()
except RuntimeError:
    pass
assert (folder / "project.json").is_file(), "the autosave went with the failed session"
print("kept")
"""


def _run(code: str, timeout: int = 240):
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout,
                          env=dict(os.environ))


def test_a_crashed_session_is_recovered_once(display, tmp_path):
    state = str(tmp_path / "state")
    crash = _run(CRASH.format(root=str(ROOT), state=state))
    assert crash.returncode == 0, crash.stdout + crash.stderr
    rec = _run(RECOVER.format(root=str(ROOT), state=state, root_autosave=str(Path(state) / "autosave")))
    assert rec.returncode == 0 and "recovered Fabric 1" in rec.stdout, rec.stdout + rec.stderr


def test_a_session_that_fails_keeps_its_autosave(display, tmp_path):
    """Only a quit closes clean: an exception out of a frame (or Ctrl+C) leaves the autosave for the next
    start, which offers to recover it."""
    run = _run(FAILING_FRAME.format(root=str(ROOT), state=str(tmp_path / "state")))
    assert run.returncode == 0 and "kept" in run.stdout, run.stdout + run.stderr
