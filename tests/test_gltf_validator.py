"""The GLBs the project writes pass the Khronos glTF-Validator (npm gltf-validator, which .ci/setup.sh
installs into .tools/) with 0 errors and 0 warnings: the bundled garment wearing the bundled fabric with
sheen, as KHR_texture_transform tiles and baked with a print; and the one `extract --glb` writes."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.slow          # bakes and renders: make test-fast leaves it out

ROOT = Path(__file__).resolve().parent.parent
VALIDATE = ROOT / "tests" / "tools" / "validate_gltf.js"


def validator_report(path: Path) -> dict:
    node = shutil.which("node")
    if node is None or not (ROOT / ".tools" / "node_modules" / "gltf-validator").is_dir():
        pytest.skip("machine: no node.js or no glTF-Validator in .tools/ (.ci/setup.sh installs it with npm)")
    out = subprocess.run([node, str(VALIDATE), str(path)], capture_output=True, text=True, timeout=180)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def assert_valid(path: Path) -> dict:
    report = validator_report(path)
    issues = report["issues"]
    shown = [(m["code"], m.get("pointer"), m["message"]) for m in issues["messages"] if m["severity"] <= 1]
    assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, shown
    return report


def bundled_looks(prints: bool = False):
    from renderer.assets import DEFAULT_GARMENT, DEFAULT_MATERIAL
    from renderer.garment import load_garment
    from renderer.material import PanelLook, PrintDecal, TilingTransform
    from renderer.texture_set import load_texture_set
    garment = load_garment(DEFAULT_GARMENT)
    material = load_texture_set(DEFAULT_MATERIAL, max_size=256)
    material.sheen_color, material.sheen_roughness = (0.25, 0.22, 0.2), 0.5
    looks = [PanelLook(material, TilingTransform(6.0, 6.0, rotation_deg=90.0 * (i % 2))) for i in range(len(garment.panels))]
    if prints:
        rgba = np.zeros((32, 32, 4), np.float32)
        rgba[8:24, 8:24] = (0.9, 0.2, 0.1, 1.0)
        looks[0] = PanelLook(material, looks[0].tiling, [PrintDecal(rgba, center_cm=(20.0, 30.0), size_cm=(12.0, 12.0))])
    return garment, looks


@pytest.mark.parametrize("mode", ["transform", "baked"])
def test_glb_exports_pass_the_khronos_validator(tmp_path, mode):
    from app.export import export_glb
    garment, looks = bundled_looks(prints=mode == "baked")
    path = tmp_path / f"tee_{mode}.glb"
    report = export_glb(path, garment, looks, mode=mode, bake_size=256)
    assert report.mode == mode
    info = assert_valid(path)["info"]
    assert "KHR_materials_sheen" in info.get("extensionsUsed", [])
    if mode == "transform":
        assert "KHR_texture_transform" in info.get("extensionsUsed", [])


def test_the_glb_extract_writes_passes_the_khronos_validator(tmp_path):
    import sys
    photo = ROOT / "assets" / "photos" / "sample_tee_check.png"
    out = subprocess.run([sys.executable, "-m", "app.cli", "extract", str(photo), "--box", "460,620,200,200",
                          "--pbr-estimator", "analytic", "--out", str(tmp_path / "x"), "--glb", str(tmp_path / "x.glb")],
                         cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert_valid(tmp_path / "x.glb")
