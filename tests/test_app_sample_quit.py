"""The embedded sample is where an untitled session starts, not the designer's work: once its capture has
settled, quitting does not ask to save it; the first edit makes the question come back, and so does an edit
made while the sample's capture was still running (even one that undoes a step and makes another)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
pytestmark = pytest.mark.slow          # runs the real app: make test-fast leaves it out

SESSION = """
import sys
sys.path.insert(0, {root!r})
from app.desktop import DesktopApp
d = DesktopApp(1280, 800, state_dir={state!r}, sample=True)
for _ in range(3):
    d.frame()
assert d.app.worker.wait_idle(120)
for _ in range(4):
    d.frame()
c = d.app.doc.captures[0]
assert c.status == "done" and not d.app.history.dirty, (c.status, d.app.history.dirty)
assert d._title().endswith("untitled"), d._title()
d.request_quit()
assert d.ui.quit_requested and not d.ui.unsaved_question
d.ui.quit_requested = False
width = d.app.doc.panel("front").tiling.width_cm
d.app.set_tiling("front", width_cm=width + 1)
assert d.app.history.dirty
d.request_quit()
assert d.ui.unsaved_question and not d.ui.quit_requested
d.frame()
d.answer_unsaved("discard")
assert d.ui.quit_requested
d.close(clean=True)
print("asked once")
"""


EDITED_EARLY = """
import sys
sys.path.insert(0, {root!r})
from app.desktop import DesktopApp
d = DesktopApp(1280, 800, state_dir={state!r}, sample=True)
assert d.app.doc.captures[0].status != "done"
d.app.undo()                                  # the sample's last step undone, another edit made in its place
width = d.app.doc.panel("front").tiling.width_cm
d.app.set_tiling("front", width_cm=width + 1)
for _ in range(3):
    d.frame()
assert d.app.worker.wait_idle(120)
for _ in range(4):
    d.frame()
assert d.app.doc.captures[0].status == "done"
assert d.app.history.dirty
d.request_quit()
assert d.ui.unsaved_question and not d.ui.quit_requested
d.close(clean=True)
print("asked")
"""


def _run(code: str):
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=240,
                          env=dict(os.environ))


def test_the_sample_alone_quits_without_asking(display, tmp_path):
    run = _run(SESSION.format(root=str(ROOT), state=str(tmp_path / "state")))
    assert run.returncode == 0 and "asked once" in run.stdout, run.stdout + run.stderr


def test_an_edit_made_while_the_sample_settles_is_not_forgotten(display, tmp_path):
    run = _run(EDITED_EARLY.format(root=str(ROOT), state=str(tmp_path / "state")))
    assert run.returncode == 0 and "asked" in run.stdout, run.stdout + run.stderr
