import numpy as np
import pytest

from app.cli import main
from common.image_io import read_image

pytestmark = pytest.mark.slow          # renders, trains, or runs the CLI and the app: make test-fast leaves it out


def test_render_default_garment_to_file(tmp_path):
    out = tmp_path / "tee.png"
    assert main(["render", "--size", "160x128", "--env", "studio_small_03", "--tile-cm", "6,6", "--out", str(out)]) == 0
    img = read_image(out)
    assert img.shape == (128, 160, 3) and img.std() > 0.02


def test_render_turntable_to_folder(tmp_path):
    assert main(["render", "--size", "64x64", "--env", "venice_sunset", "--turntable", "3", "--out", str(tmp_path)]) == 0
    frames = sorted(tmp_path.glob("*.png"))
    assert len(frames) == 3
    a, b = read_image(frames[0]), read_image(frames[1])
    assert np.abs(a - b).mean() > 0.005


def test_render_bad_input_is_one_clear_line(tmp_path, capsys):
    assert main(["render", "--maps", str(tmp_path), "--out", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert "no colour map found" in err and "Traceback" not in err
    assert main(["render", "--env", "nowhere", "--out", str(tmp_path / "x.png")]) == 2
    assert "bundled" in capsys.readouterr().err


def test_render_takes_the_tile_size_a_maps_folder_records(tmp_path, capsys):
    """`extract`'s meta.json (and a texture set's JSON) carry the tile size in cm; `render --maps` uses it when
    no --tile-cm is given, and --tile-cm still wins."""
    import json
    import shutil
    from renderer.assets import DEFAULT_MATERIAL
    maps = tmp_path / "maps"
    shutil.copytree(DEFAULT_MATERIAL, maps)
    (maps / "meta.json").write_text(json.dumps({"tile_size_cm": {"width": 5.5, "height": 6.25, "sigma": 0.4}}))
    args = ["render", "--size", "64x64", "--env", "studio_small_03", "--maps", str(maps)]
    assert main(args + ["--out", str(tmp_path / "a.png")]) == 0
    assert "tiles 5.5x6.25 cm" in capsys.readouterr().out
    assert main(args + ["--tile-cm", "3,3", "--out", str(tmp_path / "b.png")]) == 0
    assert "tiles 3x3 cm" in capsys.readouterr().out
    (maps / "meta.json").unlink()
    (maps / "x_material.json").write_text(json.dumps({"tile_size_cm": [7.0, 7.5]}))
    assert main(args + ["--out", str(tmp_path / "c.png")]) == 0
    assert "tiles 7x7.5 cm" in capsys.readouterr().out


def test_version_prints_the_package_version():
    import re
    import subprocess
    import sys
    from conftest import ROOT
    result = subprocess.run([sys.executable, "-m", "app.cli", "--version"], cwd=ROOT, capture_output=True, text=True)
    assert result.returncode == 0
    version = re.search(r'^version\s*=\s*"([^"]+)"', (ROOT / "pyproject.toml").read_text(), re.M).group(1)
    assert result.stdout.strip() == f"fabricdiffusion {version}"
