"""The same renderer draws into a real window (the app's viewport) as it does offscreen."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow          # renders, trains, or runs the CLI and the app: make test-fast leaves it out

PROBE = Path(__file__).with_name("window_render_probe.py")


def _run_probe(env):
    out = subprocess.run([sys.executable, str(PROBE)], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_garment_renders_in_a_glfw_window():
    env = dict(os.environ)
    if env.get("DISPLAY"):
        result = _run_probe(env)
    else:
        if shutil.which("xvfb-run") is None:
            pytest.skip("machine: no DISPLAY and no xvfb-run (install xvfb)")
        out = subprocess.run(["xvfb-run", "-a", "-s", "-screen 0 1280x800x24", sys.executable, str(PROBE)],
                             env=env, capture_output=True, text=True, timeout=180)
        assert out.returncode == 0, out.stdout + out.stderr
        result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["size"] == [640, 400]
    # Background is the linear 0.18 grey, tone mapped and sRGB encoded (~0.46 -> ~117); the garment differs.
    assert all(abs(c - result["background"][0]) <= 2 for c in result["background"])
    assert abs(sum(result["centre_mean"]) / 3 - result["background"][0]) > 20
    assert result["std"] > 10
