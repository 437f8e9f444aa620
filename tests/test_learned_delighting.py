"""Learned delighting: the synthetic pairs' albedo pass lines up with the crop, the network starts at the
identity, learns a shading field, ships with a verified checksum and plugs into the analytic backend; the
crop-frame scores rank a delit crop above the crop itself."""

import json

import numpy as np
import pytest
import torch

from conftest import SYNTH_DATA

pytestmark = pytest.mark.slow          # renders and trains: make test-fast leaves it out

TINY = {"widths": [16, 16, 16]}


@pytest.fixture(scope="module")
def passes_pairs(tmp_path_factory):
    from inference.synth.builder import build
    from inference.synth.pair_renderer import PairConfig
    folder = tmp_path_factory.mktemp("passes")
    build(folder, pairs=8, kind="texture", split="test", workers=1, seed=0, data_root=SYNTH_DATA, pairs_per_shard=4,
          show_progress=False, contact_sheet=False, config=PairConfig(crop_passes=("albedo", "tiles")))
    return folder


def test_albedo_pass_is_the_crops_own_base_colour(passes_pairs):
    """The pass has the crop's size, and the crop is the pass times a shading: their log-luminance difference
    is smoother than either (the pattern cancels pixel by pixel)."""
    from inference.delighting import luminance
    from inference.synth.shards import iter_pairs
    from common.image_io import srgb_to_linear
    for r in iter_pairs(passes_pairs):
        a = r.passes["albedo"]
        assert a.shape == r.x.shape
        log_x = np.log(luminance(srgb_to_linear(r.x)) + 1e-3)
        log_a = np.log(luminance(srgb_to_linear(a)) + 1e-3)
        shading = log_x - log_a

        def roughness(f):
            return float(np.mean(np.abs(np.diff(f, axis=1))))
        assert roughness(shading) < roughness(log_x) + 1e-6


def test_the_targets_maps_seen_through_the_tiles_pass_are_the_crops_own(passes_pairs):
    """The target's albedo resampled into the crop's frame by the tiles pass is the albedo pass, pixel for
    pixel (up to the texture filtering), and far closer to it than the target seen mirrored or shifted."""
    from inference.synth.flat_in_crop import flat_in_crop
    from inference.synth.shards import iter_pairs
    for r in iter_pairs(passes_pairs):
        seen, valid = flat_in_crop(r.target["albedo"], r.passes["tiles"])
        assert seen.shape == r.x.shape and valid.mean() > 0.98
        error = float(np.abs(seen - r.passes["albedo"])[valid].mean())
        mirrored, _ = flat_in_crop(r.target["albedo"][::-1].copy(), r.passes["tiles"])
        shifted, _ = flat_in_crop(np.roll(r.target["albedo"], 9, axis=1), r.passes["tiles"])
        fine_contrast = float(np.abs(np.diff(r.passes["albedo"], axis=1)).mean())
        assert error < 0.02
        if fine_contrast > 0.02:                            # a plain fabric looks alike any way round
            for other in (mirrored, shifted):
                assert error < 0.5 * float(np.abs(other - r.passes["albedo"])[valid].mean())


def test_tile_coordinates_undo_the_8_bit_rounding_and_wrap():
    """A smooth map onto the tile, folded, stored modulo one tile at 8 bits: the coordinates come back within
    a fifth of a code (rounding alone is a quarter of one on average), seamless over the tile's edges."""
    from inference.synth.flat_in_crop import tile_coordinates
    n = 128
    yy, xx = np.mgrid[0:n, 0:n] + 0.5
    u = 0.2 + xx / 120 + 0.01 * np.sin(yy / 15)
    v = 0.7 - yy / 110 + 0.004 * np.cos(xx / 9)
    tiles = np.dstack([np.round(np.mod(u, 1) * 255) / 255, np.round(np.mod(v, 1) * 255) / 255, np.zeros((n, n))])
    coords, valid = tile_coordinates(tiles)
    wrapped = lambda d: (d + 0.5) % 1.0 - 0.5
    inner = valid.copy()
    inner[:4], inner[-4:], inner[:, :4], inner[:, -4:] = False, False, False, False
    for c, truth in enumerate((u, v)):
        error = np.abs(wrapped(coords[..., c] - truth))[inner]
        assert error.mean() < 0.2 / 255
    raw = np.abs(wrapped(tiles[..., 0] - u))[inner].mean()
    assert raw > 0.2 / 255


def test_a_crop_pass_must_be_known():
    from inference.synth.pair_renderer import PairConfig, PairRenderer
    with pytest.raises(ValueError, match="unknown crop pass 'uv'"):
        PairRenderer(None, None, PairConfig(crop_passes=("uv",)))


def test_network_starts_at_the_identity_and_keeps_the_mean_colour():
    from inference.compact.delight_net import DelightConfig, DelightNet
    from inference.compact.learned_delighting import delight_with
    model = DelightNet(DelightConfig(**TINY)).eval()
    crop = np.random.default_rng(0).uniform(0.2, 0.8, (70, 90, 3)).astype(np.float32)   # not a multiple
    out = delight_with(model, crop)
    assert out.shape == crop.shape
    assert np.abs(out - crop).max() < 1e-3


def test_the_runtimes_numpy_pass_is_the_networks(tmp_path):
    """The installed network runs in numpy (no torch at run time): on a crop of a size that needs padding, its
    shading field is torch's."""
    from inference.compact.delight_net import DelightConfig, DelightNet
    from inference.compact.delight_numpy import NumpyDelightNet
    from inference.compact.learned_delighting import log_shading_with
    torch.manual_seed(0)
    config = DelightConfig(**TINY)
    model = DelightNet(config).eval()
    with torch.no_grad():
        for p in model.head[-1].parameters():
            p.normal_(0, 0.05)                              # off the identity start
    state = {k: v.detach().numpy() for k, v in model.state_dict().items()}
    twin = NumpyDelightNet(config, state)
    crop = np.random.default_rng(2).uniform(0.05, 0.95, (70, 90, 3)).astype(np.float32)
    ours, theirs = log_shading_with(twin, crop), log_shading_with(model, crop)
    assert theirs.std() > 1e-3
    assert np.abs(ours - theirs).max() < 1e-4


def test_loss_falls_on_shaded_crops():
    """A few steps on crops that are a pattern times a smooth shading: the loss falls and the predicted field
    correlates with the true one."""
    from inference.compact.delight_net import DelightConfig, DelightNet, delight_loss, shading_target
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    n, s = 8, 64
    yy, xx = np.mgrid[0:s, 0:s] / s
    albedo = np.stack([np.full((s, s, 3), rng.uniform(0.3, 0.7)) * (1 + 0.2 * np.sign(np.sin(xx * 40 + k)))[..., None]
                       for k in range(n)]).clip(0, 1)
    shade = np.stack([np.exp(0.8 * np.sin(2 * np.pi * (xx * rng.uniform(0.5, 1.5) + yy * rng.uniform(-1, 1))))
                      for _ in range(n)])[..., None]
    lin = (albedo ** 2.2) * shade
    crop = np.clip(lin, 0, 1) ** (1 / 2.2)
    to_t = lambda a: torch.from_numpy(a.transpose(0, 3, 1, 2).astype(np.float32))
    x, a = to_t(crop), to_t(albedo)
    model = DelightNet(DelightConfig(**TINY))
    opt = torch.optim.AdamW(model.parameters(), 3e-3)
    losses = []
    for _ in range(40):
        loss = delight_loss(model, x, a)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < 0.6 * losses[0]
    with torch.no_grad():
        pred, truth = model(x).numpy().ravel(), shading_target(x, a).numpy().ravel()
    assert np.corrcoef(pred, truth)[0, 1] > 0.7


def test_trains_ships_and_runs_in_the_analytic_backend(passes_pairs, tmp_path):
    from inference.compact.training import TrainConfig, ship, train
    from inference.evaluation.delighting_scores import evaluate_delighting
    from inference.extraction import ExtractOptions
    from inference.pipeline import get_backend
    cfg = TrainConfig(kind="delight", steps=4, batch_size=2, warmup_steps=1, log_every=1, checkpoint_every=2,
                      sample_every=2, model=TINY, threads=2)
    train(cfg, passes_pairs, tmp_path / "run", print_fn=lambda m: None)
    assert (tmp_path / "run" / "samples" / "step_000004.png").is_file()
    models = tmp_path / "models"
    ship(tmp_path / "run", models, "delighting_net")
    card = json.loads((models / "delighting_net.json").read_text())
    assert card["kind"] == "delight" and card["stored_dtype"] == "float16"

    backend = get_backend(ExtractOptions(delighting="learned", checkpoint=str(models)))
    crop = np.random.default_rng(1).uniform(0, 1, (96, 96, 3)).astype(np.float32)
    from inference.extraction import CancelToken, no_progress
    _, details = backend.flatten(crop, kind="texture", samples=1, seed=0, steps=1, guidance=1.0,
                                 progress=no_progress, cancel=CancelToken())
    assert details["delighting"] == "learned"

    report = evaluate_delighting(passes_pairs, ("none", "analytic", "learned"), models_dir=models)
    assert report.pairs == 8 and set(report.means) == {"none", "analytic", "learned"}
    assert all(np.isfinite(v) for m in report.means.values() for v in m.values())
    assert report.means["none"]["shading_rms"] > 0.05           # the crops are shaded


def _train_delight(data, out, steps, resume=False, stop_at=None):
    from inference.compact.training import TrainConfig, train
    cfg = TrainConfig(kind="delight", steps=steps, batch_size=2, warmup_steps=1, log_every=1, checkpoint_every=2,
                      sample_every=0, model=TINY, threads=2)
    return train(cfg, data, out, resume=resume, print_fn=lambda m: None, stop_at=stop_at)


def test_delight_training_resumes_exactly(passes_pairs, tmp_path):
    """Killed after step 2 and resumed, the run ends with the weights of a run that was never stopped."""
    from inference.compact.checkpoint import load_checkpoint
    _train_delight(passes_pairs, tmp_path / "straight", 4)
    _train_delight(passes_pairs, tmp_path / "resumed", 4, stop_at=2)
    _train_delight(passes_pairs, tmp_path / "resumed", 4, resume=True)
    a = load_checkpoint(tmp_path / "straight" / "checkpoint.safetensors")
    b = load_checkpoint(tmp_path / "resumed" / "checkpoint.safetensors")
    assert a["meta"]["step"] == b["meta"]["step"] == 4
    for key in a["model"]:
        torch.testing.assert_close(a["model"][key], b["model"][key], rtol=0, atol=0)
        torch.testing.assert_close(a["ema"][key], b["ema"][key], rtol=0, atol=0)


def test_delight_training_runs_unchanged_with_torchrun(passes_pairs, tmp_path):
    """The README's `train delight` command under torchrun with two CPU processes."""
    import os
    import shutil
    import subprocess
    import sys
    from conftest import ROOT
    from inference.compact.checkpoint import load_checkpoint
    torchrun = shutil.which("torchrun", path=os.path.dirname(sys.executable))
    assert torchrun, "torchrun not installed beside the interpreter"
    cmd = [torchrun, "--standalone", "--nproc_per_node", "2", "-m", "app.cli", "train", "delight", "--data",
           str(passes_pairs), "--out", str(tmp_path / "ddp"), "--steps", "2", "--batch-size", "2", "--log-every", "1",
           "--checkpoint-every", "2", "--sample-every", "0", "--model", json.dumps(TINY)]
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300,
                       env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert r.returncode == 0, r.stderr[-3000:]
    assert load_checkpoint(tmp_path / "ddp" / "checkpoint.safetensors")["meta"]["step"] == 2
    assert json.loads((tmp_path / "ddp" / "model_card.json").read_text())["processes"] == 2


def test_crop_frame_scores_rank_the_truth_first(passes_pairs):
    """The albedo pass itself scores 0 shading and 0 error; the crop keeps its shading; a blur loses detail."""
    import cv2
    from inference.evaluation.delighting_scores import detail_log_ratio, gain_matched_mse, shading_rms
    from inference.synth.shards import iter_pairs
    r = next(iter(iter_pairs(passes_pairs)))
    truth = r.passes["albedo"]
    assert shading_rms(truth, truth) < 1e-6 and gain_matched_mse(truth, truth) < 1e-6
    assert shading_rms(r.x, truth) > 0.02
    assert gain_matched_mse(np.clip(truth * 0.5, 0, 1), truth) < 1e-4          # exposure is free
    assert detail_log_ratio(cv2.GaussianBlur(truth, (0, 0), 3), truth) < -1


def test_learned_delighting_without_a_model_says_so(tmp_path):
    from inference.extraction import ExtractionError, ExtractOptions
    from inference.pipeline import get_backend
    with pytest.raises(ExtractionError, match="no delighting model in"):
        get_backend(ExtractOptions(delighting="learned", checkpoint=str(tmp_path)))
    assert get_backend(ExtractOptions(delighting="auto", checkpoint=str(tmp_path))).delighting == "analytic"
    with pytest.raises(ExtractionError, match="unknown delighting"):
        ExtractOptions(delighting="magic")
