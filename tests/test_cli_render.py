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
