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


@pytest.mark.parametrize("mode", ["transform", "baked"])
def test_render_of_an_exported_glb_wears_its_own_materials(tmp_path, capsys, mode):
    """A GLB exported from the viewer, rendered with no --maps, looks as it did when exported (transform: its
    metric tiles and turned normals come back from the material extras; baked: the atlas at the mesh's UVs,
    at the atlas's lower resolution), with its panels named after its materials. The same fabric at 8 cm
    instead of 5 is several times further from the exported look."""
    import cv2
    from app.export import export_glb
    from renderer.assets import DEFAULT_GARMENT, DEFAULT_MATERIAL, resolve_environment
    from renderer.camera import orbit_camera
    from renderer.context import create_headless_context
    from renderer.environment import load_environment
    from renderer.garment import load_garment
    from renderer.material import PanelLook, TilingTransform
    from renderer.render_settings import RenderSettings
    from renderer.scene_renderer import GarmentRenderer
    from renderer.texture_set import load_texture_set
    garment = load_garment(DEFAULT_GARMENT)
    fabric = load_texture_set(DEFAULT_MATERIAL, max_size=256)
    quadrants = np.zeros((64, 64, 3), np.float32)               # a colour per quarter tile: where texels land shows
    quadrants[:32, :32], quadrants[:32, 32:], quadrants[32:, :32], quadrants[32:, 32:] = (
        (0.8, 0.2, 0.2), (0.2, 0.7, 0.3), (0.2, 0.3, 0.8), (0.9, 0.8, 0.3))
    fabric.albedo = quadrants
    fabric.sheen_color = (0.3, 0.28, 0.25)

    def looks(tile_cm):
        return [PanelLook(fabric, TilingTransform(tile_cm, tile_cm, rotation_deg=90.0 * (i % 2), offset_cm=(1.0, 2.0)))
                for i in range(len(garment.panels))]
    glb = tmp_path / "tee.glb"
    export_glb(glb, garment, looks(5.0), mode=mode, bake_size=1024)
    assert [p.name for p in load_garment(glb).panels] == [p.name for p in garment.panels]

    r = GarmentRenderer(create_headless_context(), 192, 192)
    r.set_garment(garment)
    r.set_environment(load_environment(resolve_environment("studio_small_03")))

    def viewer(panel_looks, shown=garment, view="lit"):
        r.set_garment(shown)
        for i, look in enumerate(panel_looks):
            r.set_look(i, look)
        return np.clip(r.render_image(orbit_camera(*shown.bounds), RenderSettings(debug_view=view)), 0, 1)
    expected = viewer(looks(5.0))
    # where each panel samples which texel: the base colour seen alone, through the reader
    from renderer.glb_materials import read_glb_looks
    loaded = load_garment(glb)
    own, notes = read_glb_looks(glb, loaded)
    assert notes == []
    albedo = viewer(own, loaded, "albedo")
    albedo_expected, albedo_other = viewer(looks(5.0), view="albedo"), viewer(looks(8.0), view="albedo")
    r.release()
    assert main(["render", "--size", "192x192", "--env", "studio_small_03", "--garment", str(glb),
                 "--out", str(tmp_path / "glb.png")]) == 0
    assert "its own materials" in capsys.readouterr().out
    body = (slice(60, 150), slice(60, 132))                     # the tee's front: cloth only

    def far(a, b):                                               # at the bake's detail: blur out what it cannot hold
        return float(np.abs(cv2.GaussianBlur(a, (0, 0), 1.0) - cv2.GaussianBlur(b, (0, 0), 1.0))[body].mean())
    # exact with tiles; a bake resamples the texels into its atlas (0.017 here against 0.17 for the wrong size)
    assert far(albedo, albedo_expected) < (0.002 if mode == "transform" else 0.03)
    assert far(albedo_other, albedo_expected) > 5 * far(albedo, albedo_expected)
    # lit through the CLI: as exported with tiles; a bake's resampled colour edges and normals give 0.03 here
    got = read_image(tmp_path / "glb.png")
    assert far(got, expected) < (0.004 if mode == "transform" else 0.05), far(got, expected)
