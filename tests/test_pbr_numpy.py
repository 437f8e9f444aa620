"""The compact PBR estimator's numpy forward pass (inference/compact/pbr_numpy.py) against the torch network it
mirrors, and a cold analytic extraction that never imports torch."""

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest
import torch

from conftest import ROOT

CONFIGS = [
    {"widths": (16, 32, 48), "albedo_residual": False},
    {"widths": (16, 16, 24), "albedo_residual": True, "albedo_base": "texture"},
    {"widths": (16, 32, 32), "albedo_residual": True, "albedo_base": "analytic", "albedo_gain": True},
    {"widths": (8, 16), "blocks_per_level": 2, "patch": 2},
    {"widths": (16, 32, 32), "albedo_residual": True, "albedo_base": "analytic", "albedo_gain": True,
     "normal_base": "analytic"},
]


def _base_normal(net, x: np.ndarray):
    """What PBREstimator.forward takes beside the texture: the analytic normal map where it refines it."""
    if net.config.normal_base != "analytic":
        return None
    from inference.pbr_analytic import estimate_pbr
    return torch.from_numpy(estimate_pbr(x).normal.transpose(2, 0, 1).copy())[None]


def _randomised(net):
    g = torch.Generator().manual_seed(3)
    with torch.no_grad():
        for p in net.parameters():         # zero-initialised heads would hide a wrong head layout
            p.copy_(torch.randn(p.shape, generator=g) * 0.2)
    return net.eval()


@pytest.mark.parametrize("values", CONFIGS)
def test_numpy_forward_gives_the_torch_networks_maps(values):
    from inference.compact.pbr_net import PBREstimator
    from inference.compact.pbr_config import PBRConfig
    from inference.compact.pbr_numpy import NumpyPBREstimator
    cfg = PBRConfig(**values)
    net = _randomised(PBREstimator(cfg))
    mirror = NumpyPBREstimator(cfg, {k: v.numpy() for k, v in net.state_dict().items()})
    assert mirror.multiple == net.multiple
    x = np.random.default_rng(0).random((2 * net.multiple, 3 * net.multiple, 3)).astype(np.float32)
    with torch.inference_mode():
        want = net(torch.from_numpy(x.transpose(2, 0, 1).copy())[None], _base_normal(net, x))
    got = mirror(x)
    for name, value in want.items():
        expected = value[0].numpy().transpose(1, 2, 0)
        assert got[name].shape == expected.shape, name
        assert np.abs(got[name] - expected).max() < 1e-4, name


def test_shipped_estimator_in_numpy_matches_torch_and_refuses_a_changed_file(tmp_path):
    from inference.compact.pbr_numpy import load_pbr_numpy
    from inference.compact.weights import WeightsError, load_verified
    models = ROOT / "assets" / "models"
    mirror, card = load_pbr_numpy(models)
    net, _, _ = load_verified(models, "pbr")
    x = np.random.default_rng(1).random((64, 96, 3)).astype(np.float32)
    with torch.inference_mode():
        want = net(torch.from_numpy(x.transpose(2, 0, 1).copy())[None], _base_normal(net, x))
    got = mirror(x)
    for name, value in want.items():
        assert np.abs(got[name] - value[0].numpy().transpose(1, 2, 0)).max() < 1e-4, name

    for name in ("pbr_estimator.json", card["weights"]):
        shutil.copy(models / name, tmp_path / name)
    weights = tmp_path / card["weights"]
    data = bytearray(weights.read_bytes())
    data[-1] ^= 1
    weights.write_bytes(bytes(data))
    with pytest.raises(WeightsError, match="checksum"):
        load_pbr_numpy(tmp_path)
    narrower = {**card, "model": {**card["model"], "widths": [16, 32, 48]}}
    weights.write_bytes((models / card["weights"]).read_bytes())
    (tmp_path / "pbr_estimator.json").write_text(json.dumps(narrower))
    with pytest.raises(WeightsError, match="does not fit"):
        load_pbr_numpy(tmp_path)


def test_cold_analytic_extract_with_auto_pbr_does_not_import_torch(tmp_path):
    """A fresh process running the CLI's extraction (analytic backend, auto PBR with the compact roughness, and
    its normal map where it refines the analytic one; auto delighting with the shipped network) leaves torch
    unimported: the numpy passes stand in for both, and the maps say the compact estimator and the learned
    delighting ran."""
    script = f"""
import sys
from app.cli import main
code = main(["extract", {str(ROOT / 'assets' / 'photos' / 'sample_tee_check.png')!r}, "--box", "460,620,262,262",
             "-o", {str(tmp_path / 'out')!r}])
assert code in (0, None), code
print("torch" in sys.modules)
"""
    out = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().splitlines()[-1] == "False"
    meta = json.loads((tmp_path / "out" / "meta.json").read_text())
    card = json.loads((ROOT / "assets" / "models" / "pbr_estimator.json").read_text())
    refines = card["model"].get("normal_base") == "analytic"
    assert ("compact normal and roughness" if refines else "compact roughness") in json.dumps(meta)
    # the shipped delighting network ran too, in numpy
    assert (ROOT / "assets" / "models" / "delighting_net.json").is_file()
    assert '"delighting": "learned"' in json.dumps(meta)


def test_worker_limits_opencv_and_blas_threads_only_while_a_limit_is_set():
    """The app sets Worker.thread_limit = 1 while the user drags: the next job runs OpenCV and the BLAS behind
    numpy's matrix products (the numpy PBR pass) on one thread, and the defaults come back after, and when the
    worker stops."""
    import cv2
    from threadpoolctl import threadpool_info
    from app.jobs import Job, Worker

    def counts(progress, cancel):
        blas = [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"]
        return cv2.getNumThreads(), max(blas)

    worker = Worker("test-worker")
    try:
        seen = []
        for limit in (None, 1, None):
            worker.thread_limit = limit
            worker.submit(Job("extract", "count", counts))
            assert worker.wait_idle(10)
            (outcome,) = worker.collect()
            assert outcome.status == "done", outcome.message
            seen.append(outcome.result)
        (cv_free, blas_free), (cv_one, blas_one), again = seen
        assert (cv_one, blas_one) == (1, 1)
        assert again == (cv_free, blas_free)
        assert cv_free > 1 and blas_free > 1         # this machine has 2 cores: the limit does something
        worker.thread_limit = 1                       # a worker stopped after a limited job gives them back
        worker.submit(Job("extract", "count", counts))
        assert worker.wait_idle(10) and worker.collect()[0].result == (1, 1)
    finally:
        worker.stop()
    assert cv2.getNumThreads() == cv_free


def test_shipped_auto_normals_emboss_a_black_and_white_print_less_than_the_analytic_ones():
    """A zebra-like print has no colour cue for pbr_analytic.dye_luminance, so the analytic normals emboss its
    edges; where the shipped estimator refines them (normal_base='analytic'), `auto` keeps under half that tilt."""
    import cv2
    from inference.extraction import ExtractOptions
    from inference.pbr_analytic import estimate_pbr as analytic_pbr
    from inference.pipeline import estimate_pbr
    card = json.loads((ROOT / "assets" / "models" / "pbr_estimator.json").read_text())
    if card["model"].get("normal_base") != "analytic":
        pytest.fail("the shipped PBR estimator does not refine the analytic normals")
    y, x = np.mgrid[0:256, 0:256] / 256.0
    phase = 2 * np.pi * (5 * x + 0.6 * np.sin(2 * np.pi * 2 * y) + 0.3 * np.sin(2 * np.pi * (x + 3 * y)))
    stripes = cv2.GaussianBlur((np.sin(phase) > 0).astype(np.float32), (0, 0), 1.0)
    texture = np.repeat((0.06 + 0.82 * stripes)[:, :, None], 3, axis=2).astype(np.float32)
    tilt = lambda maps: float(np.degrees(np.arccos(np.clip(maps.normal[..., 2] * 2 - 1, -1, 1))).mean())
    analytic, auto = analytic_pbr(texture), estimate_pbr(texture, ExtractOptions())
    assert "compact normal" in auto.estimator
    assert tilt(analytic) > 8.0 and tilt(auto) < 0.5 * tilt(analytic)


def test_shipped_roughness_has_no_cell_steps_and_tiles():
    """The estimator draws each 4x4 cell of its roughness through a pixel shuffle: the map came out stepped at
    cell borders (twice the change inside a cell) and at the wrap-around. What `auto` hands on is smooth across
    cell borders and across the wrap, as the texture it came from is."""
    from inference.extraction import ExtractOptions
    from inference.pipeline import estimate_pbr
    from inference.tileability import periodic_smooth, wrap_seam_ratio
    rng = np.random.default_rng(2)
    texture = np.clip(periodic_smooth(0.35 + 0.25 * rng.random((256, 256, 3)).astype(np.float32))[0], 0, 1)
    r = estimate_pbr(texture.astype(np.float32), ExtractOptions()).roughness.astype(np.float64)
    d = np.abs(np.diff(np.concatenate([r, r[:, :1]], axis=1), axis=1))     # d[:, j]: column j to j + 1, wrapped
    cols = np.arange(d.shape[1])
    assert d[:, cols % 4 == 3].mean() < 1.3 * d[:, cols % 4 != 3].mean()
    assert wrap_seam_ratio(r[..., None]) < 2.0
