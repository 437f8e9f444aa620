import os
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
ASSETS = ROOT / "assets"
SYNTH_DATA = ASSETS / "synth_data"          # the bundled data root of `fabricdiffusion synth`
TEST_DATA = ROOT / "tests" / "data"          # CC0 files only the tests read (tests/data/README.md)
PHOTOS = ASSETS / "photos"


@pytest.fixture(scope="session")
def gl_ctx():
    from renderer.context import create_headless_context

    ctx = create_headless_context()
    yield ctx
    ctx.release()


@pytest.fixture()
def renderer(gl_ctx):
    from renderer.scene_renderer import GarmentRenderer

    r = GarmentRenderer(gl_ctx, 256, 256)
    yield r
    r.release()


def checker(size_px: int, squares: int, a=(0.0, 0.0, 0.0), b=(1.0, 1.0, 1.0)) -> np.ndarray:
    """squares x squares checker of size_px: one tile of a pattern whose period is the tile (squares even)."""
    idx = (np.arange(size_px) * squares // size_px)
    mask = (idx[:, None] + idx[None, :]) % 2 == 0
    return np.where(mask[:, :, None], np.asarray(a, np.float32), np.asarray(b, np.float32)).astype(np.float32)


@pytest.fixture(scope="session")
def display():
    """An X display for window tests: the one we have, or a private Xvfb started for the session."""
    import shutil
    import subprocess

    if os.environ.get("DISPLAY"):
        yield os.environ["DISPLAY"]
        return
    if shutil.which("Xvfb") is None:
        pytest.skip("machine: no DISPLAY and no Xvfb (apt-get install xvfb)")
    read_fd, write_fd = os.pipe()
    proc = subprocess.Popen(["Xvfb", "-displayfd", str(write_fd), "-screen", "0", "1600x1000x24", "-nolisten", "tcp"],
                            pass_fds=(write_fd,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(write_fd)
    with os.fdopen(read_fd) as f:
        number = f.readline().strip()
    if not number:
        proc.kill()
        pytest.skip("machine: Xvfb did not start")
    os.environ["DISPLAY"] = f":{number}"
    yield os.environ["DISPLAY"]
    del os.environ["DISPLAY"]
    proc.terminate()
    proc.wait(timeout=10)


# ---- skips: only for what the machine cannot do ----------------------------------------------------------
# A test may skip only when the machine lacks something (a display, fonts, root's write permissions), and
# then its reason starts with "machine:". Any other skip fails the run, so a green run never hides tests
# that did not run (missing data, a missing package).
ALLOWED_SKIP_PREFIX = "machine:"
_unexpected_skips: list[str] = []


def pytest_runtest_logreport(report):
    if report.skipped and not hasattr(report, "wasxfail"):
        reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
        reason = reason.removeprefix("Skipped: ")
        if not reason.startswith(ALLOWED_SKIP_PREFIX):
            _unexpected_skips.append(f"{report.nodeid}: {reason}")


def pytest_sessionfinish(session, exitstatus):
    if _unexpected_skips and exitstatus == 0:
        session.exitstatus = 1


def pytest_terminal_summary(terminalreporter):
    if _unexpected_skips:
        terminalreporter.section("unexpected skips (a skip is allowed only for what the machine cannot do)")
        for line in _unexpected_skips:
            terminalreporter.line(line)
