"""The compact models' training code on tiny configurations: exact resume, two-process DDP (gloo), circular
padding that makes texture outputs tile, weights that load only with their checksum, prompt cancellation."""

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
import torch

from conftest import ROOT, SYNTH_DATA

pytestmark = pytest.mark.slow          # renders, trains, or runs the CLI and the app: make test-fast leaves it out

TINY = {"block_out_channels": [32, 32, 32]}
TINY_PBR = {"widths": [16, 16, 16]}


@pytest.fixture(scope="module")
def pairs(tmp_path_factory):
    from inference.synth.builder import build
    folder = tmp_path_factory.mktemp("pairs")
    build(folder, pairs=8, kind="texture", split="test", workers=1, seed=0, data_root=SYNTH_DATA, pairs_per_shard=4,
          show_progress=False, contact_sheet=False)
    return folder


def _train(data, out, steps, kind="texture", resume=False, model=None, stop_at=None):
    from inference.compact.training import TrainConfig, train
    cfg = TrainConfig(kind=kind, steps=steps, batch_size=2, warmup_steps=1, log_every=1, checkpoint_every=2,
                      sample_every=0, model=model or (TINY_PBR if kind == "pbr" else TINY), threads=2)
    return train(cfg, data, out, resume=resume, print_fn=lambda m: None, stop_at=stop_at)


@pytest.mark.parametrize("kind", ["texture", "pbr"])
def test_resume_is_exact(pairs, tmp_path, kind):
    _train(pairs, tmp_path / "straight", 4, kind)
    _train(pairs, tmp_path / "resumed", 4, kind, stop_at=2)           # as if killed after step 2
    _train(pairs, tmp_path / "resumed", 4, kind, resume=True)
    from inference.compact.checkpoint import load_checkpoint
    a = load_checkpoint(tmp_path / "straight" / "checkpoint.safetensors")
    b = load_checkpoint(tmp_path / "resumed" / "checkpoint.safetensors")
    assert a["meta"]["step"] == b["meta"]["step"] == 4
    for key in a["model"]:
        torch.testing.assert_close(a["model"][key], b["model"][key], rtol=0, atol=0)
        torch.testing.assert_close(a["ema"][key], b["ema"][key], rtol=0, atol=0)
    losses = [json.loads(line)["loss"] for line in open(tmp_path / "resumed" / "log.jsonl")]
    assert len(losses) == 4 and all(np.isfinite(losses))
    with pytest.raises(ValueError, match="already holds a run"):
        _train(pairs, tmp_path / "straight", 4, kind)


def test_two_process_ddp_on_cpu(pairs, tmp_path):
    torchrun = shutil.which("torchrun", path=os.path.dirname(sys.executable))
    assert torchrun, "torchrun not installed beside the interpreter"
    cmd = [torchrun, "--standalone", "--nproc_per_node", "2", "-m", "app.cli", "train", "texture", "--data",
           str(pairs), "--out", str(tmp_path / "ddp"), "--steps", "2", "--batch-size", "4", "--log-every", "1",
           "--checkpoint-every", "2", "--sample-every", "0", "--model", json.dumps(TINY)]
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300,
                       env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert r.returncode == 0, r.stderr[-3000:]
    from inference.compact.checkpoint import load_checkpoint
    state = load_checkpoint(tmp_path / "ddp" / "checkpoint.safetensors")
    assert state["meta"]["step"] == 2
    card = json.loads((tmp_path / "ddp" / "model_card.json").read_text())
    assert card["processes"] == 2


def test_texture_denoiser_is_circular_and_print_is_not():
    from inference.compact.denoiser import ConditionalDenoiser, DenoiserConfig
    torch.manual_seed(0)
    for kind, circular in (("texture", True), ("print", False)):
        net = ConditionalDenoiser(DenoiserConfig(kind=kind, block_out_channels=(32, 32, 32))).eval()
        with torch.no_grad():
            for p in net.parameters():               # the condition weights start at zero: wake them up
                p.add_(torch.randn_like(p) * 0.02)
            z, c = torch.randn(1, 192, 32, 32), torch.randn(1, 192, 32, 32)
            t = torch.tensor([500])
            out = net(z, t, c)
            shifted = net(torch.roll(z, (4, 4), (2, 3)), t, torch.roll(c, (4, 4), (2, 3)))
        error = float((torch.roll(out, (4, 4), (2, 3)) - shifted).abs().max())
        assert (error < 1e-4) == circular, (kind, error)


def test_condition_share_computed_once_gives_the_per_step_output():
    """The sampler computes the condition's part of the first convolution once (condition_share.py): the
    denoiser's output with it equals the plain [z_t, c] pass for circular and zero padding, guided rows
    (a zero condition) included, and under bf16 autocast within bf16 rounding; the checkpoint keys are the
    plain convolution's, which is switched in place (nothing initialised again); a wrong input is
    refused, and a share set on one thread is not seen on another."""
    import threading
    from inference.compact.denoiser import ConditionalDenoiser, DenoiserConfig
    torch.manual_seed(0)
    for kind in ("texture", "print"):
        net = ConditionalDenoiser(DenoiserConfig(kind=kind, block_out_channels=(32, 32, 32))).eval()
        assert {"unet.conv_in.weight", "unet.conv_in.bias"} <= set(net.state_dict())
        assert net.unet.conv_in.padding_mode == ("circular" if kind == "texture" else "zeros")
        with torch.no_grad():
            for p in net.parameters():               # the condition weights start at zero: wake them up
                p.add_(torch.randn_like(p) * 0.02)
            z, c = torch.randn(2, 192, 32, 32), torch.randn(1, 192, 32, 32)
            c = torch.cat([c, torch.zeros_like(c)])  # conditional and unconditional rows
            t = torch.tensor([500, 500])
            plain = net(z, t, c)
            shared = net(z, t, c, share=net.condition_share(c))
            assert float((plain - shared).abs().max()) < 1e-5, kind
            assert not net.unet.conv_in._shares      # nothing left behind for the next call
            with pytest.raises(ValueError, match="input channels"):
                net.unet.conv_in(z)                  # z_t alone, outside sharing()
            with torch.autocast("cpu", dtype=torch.bfloat16):
                half = net(z, t, c, share=net.condition_share(c)).float()
            assert float((half - plain).abs().max()) < 0.05 * float(plain.abs().max()), kind
            seen = []
            with net.unet.conv_in.sharing(net.condition_share(c)):
                worker = threading.Thread(target=lambda: seen.append(net.unet.conv_in._shares.get(
                    threading.get_ident())))
                worker.start()
                worker.join()
            assert seen == [None]
    from inference.compact.condition_share import SplitInputConv
    conv = torch.nn.Conv2d(7, 4, 3, padding=1, padding_mode="circular")
    weight = conv.weight.detach().clone()
    assert SplitInputConv.adopt(conv, 3) is conv and torch.equal(conv.weight, weight)   # in place, no new init


def _install(run, folder, kind):
    """As the product ships them: fp16 safetensors + model card with the sha256 (train --ship)."""
    from inference.compact.weights import NAMES
    from inference.compact.training import ship
    path = ship(run, folder, NAMES[kind])
    card = json.loads((folder / f"{NAMES[kind]}.json").read_text())
    assert card["stored_dtype"] == "float16" and path.stat().st_size < (run / "model.safetensors").stat().st_size


def test_compact_backend_loads_verified_weights(pairs, tmp_path):
    from inference.backends import compact
    from inference.extraction import CancelToken, Cancelled, ExtractionError, ExtractOptions
    _train(pairs, tmp_path / "tex", 2)
    _train(pairs, tmp_path / "pbr", 2, kind="pbr")
    models = tmp_path / "models"
    _install(tmp_path / "tex", models, "texture")
    _install(tmp_path / "pbr", models, "pbr")
    backend = compact.CompactBackend(models, device="cpu")
    crop = np.random.default_rng(0).random((300, 200, 3)).astype(np.float32)
    seen = []
    out, info = backend.flatten(crop, kind="texture", samples=2, seed=1, steps=3, guidance=1.5,
                                progress=lambda s, d, t: seen.append(d), cancel=CancelToken())
    assert len(out) == 2 and out[0].shape == (256, 256, 3) and seen == [0, 1, 2, 3]
    assert not np.allclose(out[0], out[1])
    token = CancelToken()
    with pytest.raises(Cancelled):
        backend.flatten(crop, kind="texture", samples=1, seed=1, steps=5, guidance=1.5,
                        progress=lambda s, d, t: token.cancel() if d == 1 else None, cancel=token)
    maps = compact.estimate_pbr_compact(out[0][:200, :248], ExtractOptions(backend="compact", checkpoint=str(models)))
    assert maps.albedo.shape == (200, 248, 3) and maps.roughness.shape == (200, 248)
    n = maps.normal * 2 - 1
    np.testing.assert_allclose(np.linalg.norm(n, axis=2), 1.0, atol=0.05)
    # the pipeline's PBR step: the compact estimator from the compact backend's folder, unless told otherwise
    from inference.pipeline import estimate_pbr
    texture = out[0]
    auto = estimate_pbr(texture, ExtractOptions(backend="compact", checkpoint=str(models)))
    alone = estimate_pbr(texture, ExtractOptions(backend="compact", checkpoint=str(models), pbr_estimator="compact"))
    analytic = estimate_pbr(texture, ExtractOptions(pbr_estimator="analytic"))
    assert alone.estimator == "compact" and auto.estimator == "auto: analytic, compact roughness"
    assert np.array_equal(auto.roughness, alone.roughness) and np.array_equal(auto.normal, analytic.normal)
    chosen = ExtractOptions(backend="compact", checkpoint=str(models), pbr_estimator="analytic")
    assert estimate_pbr(texture, chosen).estimator == "analytic"
    strong = compact.estimate_pbr_compact(texture, ExtractOptions(backend="compact", checkpoint=str(models),
                                                                  normal_strength=3.0))
    plain = compact.estimate_pbr_compact(texture, ExtractOptions(backend="compact", checkpoint=str(models)))
    tilt = lambda m: np.abs(m.normal[:, :, :2] - 0.5).mean()
    assert tilt(strong) > tilt(plain) or tilt(plain) < 1e-4
    # a tampered weights file is refused
    weights = models / "texture_normaliser.safetensors"
    data = bytearray(weights.read_bytes())
    data[-1] ^= 0xFF
    weights.write_bytes(bytes(data))
    compact._cache.clear()
    with pytest.raises(ExtractionError, match="checksum"):
        compact.CompactBackend(models, device="cpu").flatten(crop, kind="texture", samples=1, seed=0, steps=2,
                                                             guidance=1.5, progress=lambda *a: None,
                                                             cancel=CancelToken())
    pbr_weights = models / "pbr_estimator.safetensors"            # damaged PBR weights are not "missing"
    pbr_weights.write_bytes(pbr_weights.read_bytes()[:-1] + bytes([pbr_weights.read_bytes()[-1] ^ 0xFF]))
    with pytest.raises(ExtractionError, match="checksum"):
        estimate_pbr(texture, ExtractOptions(backend="compact", checkpoint=str(models)))
    with pytest.raises(ExtractionError, match="no compact print model"):
        compact.CompactBackend(models, device="cpu").flatten(crop, kind="print", samples=1, seed=0, steps=2,
                                                             guidance=1.5, progress=lambda *a: None,
                                                             cancel=CancelToken())


def test_residual_pbr_estimator_starts_at_the_flat_texture():
    """albedo_residual: before training, albedo is the input, normals are flat and the maps still tile."""
    import torch
    from inference.compact.pbr_net import PBRConfig, PBREstimator
    net = PBREstimator(PBRConfig(albedo_residual=True)).eval()
    x = torch.rand(1, 3, 32, 32)
    with torch.no_grad():
        out = net(x)
    assert torch.allclose(out["albedo"], x, atol=1e-6)
    assert torch.allclose(out["normal"][:, 2], torch.ones(1, 32, 32), atol=1e-3)
    assert torch.allclose(out["normal"][:, :2], torch.full((1, 2, 32, 32), 0.5), atol=1e-3)


def test_residual_pbr_estimator_on_the_analytic_albedo_starts_there():
    """albedo_base='analytic': before training, albedo is inference.pbr_analytic's albedo (the torch twin
    agrees with the numpy original)."""
    import torch
    from inference.compact.pbr_net import PBRConfig, PBREstimator
    from inference.pbr_analytic import estimate_pbr
    x = np.random.default_rng(1).random((64, 64, 3)).astype(np.float32)
    net = PBREstimator(PBRConfig(albedo_residual=True, albedo_base="analytic")).eval()
    with torch.no_grad():
        out = net(torch.from_numpy(x.transpose(2, 0, 1))[None])
    albedo = out["albedo"][0].numpy().transpose(1, 2, 0)
    assert np.abs(albedo - estimate_pbr(x).albedo).max() < 1e-4
    with pytest.raises(ValueError, match="albedo_base"):
        PBREstimator(PBRConfig(albedo_residual=True, albedo_base="photo"))


def test_only_z0_prediction_and_the_analytic_residual_are_offered():
    from inference.compact.denoiser import ConditionalDenoiser, DenoiserConfig
    with pytest.raises(ValueError, match="prediction_type"):
        ConditionalDenoiser(DenoiserConfig(image_size=64, block_out_channels=(32, 32, 32), prediction_type="epsilon"))
    with pytest.raises(ValueError, match="residual"):
        ConditionalDenoiser(DenoiserConfig(image_size=64, block_out_channels=(32, 32, 32), residual="periodic"))


def test_aligned_targets_follow_the_crops_phase():
    """align_targets: the flat target is rolled to where the crop's pattern sits, flips applied to both."""
    from inference.compact.training import make_batch
    rng = np.random.default_rng(4)
    x0 = rng.random((64, 64, 3)).astype(np.float32)
    x = np.roll(x0, (13, -22), axis=(0, 1))
    batch = make_batch("texture", [{"x": x, "x0": x0}], np.random.default_rng(0), align_targets=True)
    assert torch.allclose(batch["target"], batch["x"])
    plain = make_batch("texture", [{"x": x, "x0": x0}], np.random.default_rng(0))
    assert not torch.allclose(plain["target"], plain["x"])


def test_residual_shift_process_marginals_and_sampler():
    """process='residual_shift': the forward process ends at the base plus κ-noise and starts at z0; the
    skip-step posterior with the true z0 reproduces the forward marginal's mean and spread; an untrained
    residual model samples its base exactly (guided or not, any step count), and training runs."""
    from inference.compact.denoiser import ConditionalDenoiser, DenoiserConfig, decode, encode, make_scheduler
    from inference.compact.sampling import sample
    from inference.compact.analytic_base import analytic_base
    cfg = DenoiserConfig(image_size=64, block_out_channels=(32, 32, 32), residual="analytic",
                         process="residual_shift", shift_kappa=0.5, shift_steps=20)
    schedule = make_scheduler(cfg)
    assert schedule.etas[0] < 0.01 and abs(float(schedule.etas[-1]) - 0.99) < 1e-5
    assert bool((schedule.etas[1:] > schedule.etas[:-1]).all())
    g = torch.Generator().manual_seed(0)
    z0, base = torch.zeros(4000, 1, 1, 1), torch.ones(4000, 1, 1, 1)
    t_last = torch.full((4000,), 19)
    zT = schedule.add_noise(z0, base, torch.randn(z0.shape, generator=g), t_last)
    assert abs(float(zT.mean()) - 0.99) < 0.03 and abs(float(zT.std()) - 0.5 * 0.99 ** 0.5) < 0.02
    # one exact posterior step from t=19 to s=7, given the true z0, is distributed as the forward marginal at 7
    zs = schedule.step(z0, zT, 19, 7, g)
    eta7 = float(schedule.etas[7])
    assert abs(float(zs.mean()) - eta7) < 0.03 and abs(float(zs.std()) - 0.5 * eta7 ** 0.5) < 0.02
    assert schedule.step(z0, zT, 0, None) is z0
    assert schedule.timesteps(20) == list(range(19, -1, -1)) and schedule.timesteps(5)[::4] == [19, 0]

    rng = np.random.default_rng(3)
    crop = rng.random((64, 64, 3)).astype(np.float32)
    model = ConditionalDenoiser(cfg).eval()
    b = analytic_base(crop, "texture", 64)
    for guidance, steps in ((1.5, 20), (1.0, 7)):
        out = sample(model, crop, samples=2, steps=steps, guidance=guidance, seed=1)
        assert len(out) == 2 and np.abs(out[0] - b).max() < 1e-4
    with pytest.raises(ValueError, match="residual"):
        ConditionalDenoiser(DenoiserConfig(image_size=64, block_out_channels=(32, 32, 32),
                                           process="residual_shift"))


def test_residual_shift_training_runs_and_resumes(pairs, tmp_path):
    model = {**TINY, "residual": "analytic", "process": "residual_shift", "shift_steps": 8}
    _train(pairs, tmp_path / "rs", 3, model=model)
    losses = [json.loads(line)["loss"] for line in open(tmp_path / "rs" / "log.jsonl")]
    assert len(losses) == 3 and all(np.isfinite(losses))
    _train(pairs, tmp_path / "rs", 4, model=model, resume=True)
    card = json.loads((tmp_path / "rs" / "model_card.json").read_text())
    assert card["steps"] == 4 and card["model"]["process"] == "residual_shift"


def test_albedo_gain_starts_at_the_analytic_albedo_and_only_the_gain_moves_the_mean(pairs, tmp_path):
    """albedo_gain: untrained, albedo is the analytic albedo; the local correction is zero-mean, so the mean
    linear colour moves only with the per-channel gain; a fine-tune from a run without the gain head starts."""
    from inference.compact.albedo_prior import analytic_albedo, srgb_to_linear
    from inference.compact.pbr_net import PBRConfig, PBREstimator
    cfg = PBRConfig(widths=(16, 16, 16), albedo_residual=True, albedo_base="analytic", albedo_gain=True)
    net = PBREstimator(cfg).eval()
    x = torch.rand(2, 3, 32, 32)
    with torch.no_grad():
        assert torch.allclose(net(x)["albedo"], analytic_albedo(x), atol=1e-5)
        torch.nn.init.normal_(net.head[-1].weight, std=0.05)      # a local correction, gain still 1
        local = net(x)["albedo"]
    base = analytic_albedo(x)
    assert not torch.allclose(local, base, atol=1e-3)
    assert (local.mean(dim=(2, 3)) - base.mean(dim=(2, 3))).abs().max() < 0.02
    with torch.no_grad():
        net.gain.bias.fill_(0.5)                                 # gain e^0.5 in linear light
        torch.nn.init.zeros_(net.head[-1].weight)
        brighter = net(x)["albedo"]
    ratio = srgb_to_linear(brighter).mean() / srgb_to_linear(base).mean()
    assert 1.45 < float(ratio) < 1.66                                # e^0.5 = 1.65, less what clipping at 1 takes
    with pytest.raises(ValueError, match="albedo_residual"):
        PBREstimator(PBRConfig(albedo_gain=True))
    plain = {"widths": [16, 16, 16], "albedo_residual": True, "albedo_base": "analytic"}
    _train(pairs, tmp_path / "plain", 2, kind="pbr", model=plain)
    from inference.compact.training import TrainConfig, train
    cfg2 = TrainConfig(kind="pbr", steps=2, batch_size=2, warmup_steps=1, log_every=1, checkpoint_every=2,
                       sample_every=0, model={**plain, "albedo_gain": True}, threads=2,
                       init_from=str(tmp_path / "plain"))
    train(cfg2, pairs, tmp_path / "gain", print_fn=lambda m: None)
    assert (tmp_path / "gain" / "model.safetensors").is_file()


def test_the_analytic_base_takes_the_photos_exposure():
    """A model on the analytic result gets the base the analytic backend would give in that photo: the crop's
    photo_white (read from the garment by the pipeline) puts it in the flat light as it puts the analytic
    texture; without one, the backend's own (what the training bases use)."""
    from inference.backends.analytic import AnalyticBackend
    from inference.compact.analytic_base import analytic_base_and_details
    rng = np.random.default_rng(4)
    crop = (0.15 + 0.2 * rng.random((64, 64, 3))).astype(np.float32)
    default, _ = analytic_base_and_details(crop, "texture", 64)
    dark, _ = analytic_base_and_details(crop, "texture", 64, photo_white=0.4)
    alone = AnalyticBackend().flatten(crop, kind="texture", samples=1, seed=0, photo_white=0.4)[0][0]
    assert dark.mean() > default.mean() * 1.3
    assert abs(float(dark.mean()) - float(np.clip(alone, 0, 1).mean())) < 0.01   # the same tile, resized


def test_normal_on_the_analytic_base_starts_there_in_torch_and_numpy():
    """normal_base='analytic': untrained, the normal map is inference.pbr_analytic's, in the torch network and in
    the runtime's numpy twin; a per-pixel log-gain scales its tilt; no base is an error, an unknown base refused."""
    from inference.compact.pbr_net import PBRConfig, PBREstimator
    from inference.compact.pbr_numpy import NumpyPBREstimator
    from inference.pbr_analytic import estimate_pbr
    rng = np.random.default_rng(2)
    x = (0.4 + 0.2 * rng.random((64, 64, 3))).astype(np.float32)
    base = estimate_pbr(x).normal
    cfg = PBRConfig(widths=(16, 16, 16), albedo_residual=True, albedo_base="analytic", normal_base="analytic")
    net = PBREstimator(cfg).eval()
    t = torch.from_numpy(x.transpose(2, 0, 1))[None]
    b = torch.from_numpy(base.transpose(2, 0, 1))[None]
    with torch.no_grad():
        normal = net(t, b)["normal"][0].numpy().transpose(1, 2, 0)
    assert np.abs(normal - base).max() < 1e-5
    numpy_net = NumpyPBREstimator(cfg, {k: v.numpy() for k, v in net.state_dict().items()})
    assert np.abs(numpy_net(x)["normal"] - base).max() < 1e-5
    with torch.no_grad():                                # log-gain -4 on every pixel: the tilt nearly gone
        net.head[-1].bias[5 * 16:6 * 16].fill_(-4.0)
        flatter = net(t, b)["normal"][0].numpy()
        net.head[-1].bias[5 * 16:6 * 16].zero_()
    tilt = lambda n: float(np.abs(n[..., :2] - 0.5).mean()) if n.shape[-1] == 3 else float(np.abs(n[:2] - 0.5).mean())
    assert tilt(base) > 0.01 and tilt(flatter) < 0.03 * tilt(base)
    with pytest.raises(ValueError, match="base_normal"):
        net(t)
    with pytest.raises(ValueError, match="normal_base"):
        PBREstimator(PBRConfig(normal_base="height"))


def test_normal_loss_ranks_relief_above_a_flat_map():
    """normal_angle_tilt_loss: zero for the truth itself; a flat map, which MSE ranks above the truth's relief
    at three times its scale, ranks below it; mirrored flips keep the base normal consistent with the truth."""
    from inference.compact.training import _flip_maps, normal_angle_tilt_loss
    rng = np.random.default_rng(5)
    slope = 0.6 * np.stack([np.sin(np.arange(32) / 2.0)[None, :].repeat(32, 0), np.zeros((32, 32))], axis=2)
    n = np.concatenate([slope, np.ones((32, 32, 1))], axis=2)
    truth = (n / np.linalg.norm(n, axis=2, keepdims=True) * 0.5 + 0.5).astype(np.float32)
    tripled = np.concatenate([3.0 * slope, np.ones((32, 32, 1))], axis=2)     # the relief at 3x its scale
    tripled = (tripled / np.linalg.norm(tripled, axis=2, keepdims=True) * 0.5 + 0.5).astype(np.float32)
    flat = np.tile(np.array([0.5, 0.5, 1.0], np.float32), (32, 32, 1))
    as_t = lambda a: torch.from_numpy(a.transpose(2, 0, 1).copy())[None]
    same = float(normal_angle_tilt_loss(as_t(truth), as_t(truth)))
    flat_loss = float(normal_angle_tilt_loss(as_t(flat), as_t(truth)))
    tripled_loss = float(normal_angle_tilt_loss(as_t(tripled), as_t(truth)))
    assert same < 1e-3
    assert float(((as_t(flat) - as_t(truth)) ** 2).mean()) < float(((as_t(tripled) - as_t(truth)) ** 2).mean())
    assert flat_loss > tripled_loss > same
    flipped = _flip_maps({"normal": truth, "base_normal": truth, "x0": rng.random((32, 32, 3))}, True, False)
    assert np.allclose(flipped["normal"], flipped["base_normal"])
    assert np.allclose(flipped["normal"][:, :, 0], 1 - truth[:, ::-1, 0])


def test_a_relief_fine_tune_starts_from_weights_with_a_flat_normal_head(pairs, tmp_path):
    """--init-from a PBR run without normal_base: the normal outputs are zeroed, so training starts at the
    analytic normal map, and the normal_base model trains on the analytic normals of its targets."""
    plain = {"widths": [16, 16, 16], "albedo_residual": True, "albedo_base": "analytic"}
    _train(pairs, tmp_path / "plain", 2, kind="pbr", model=plain)
    from inference.compact.training import TrainConfig, train
    from inference.compact.weights import load_state_dict
    cfg = TrainConfig(kind="pbr", steps=2, batch_size=2, warmup_steps=1, log_every=1, checkpoint_every=2,
                      sample_every=0, model={**plain, "normal_base": "analytic"}, threads=2, lr=0.0,
                      init_from=str(tmp_path / "plain" / "model.safetensors"))
    train(cfg, pairs, tmp_path / "relief", print_fn=lambda m: None)
    head = load_state_dict(tmp_path / "relief" / "model.safetensors")["head.2.weight"]
    assert float(head[3 * 16:6 * 16].abs().max()) == 0.0 and float(head[:3 * 16].abs().max()) > 0.0
    losses = [json.loads(line)["loss"] for line in open(tmp_path / "relief" / "log.jsonl")]
    assert len(losses) == 2 and all(np.isfinite(losses))
    # `auto` takes such an estimator's normal map, and a height map that integrates it
    from inference.backends import compact
    from inference.extraction import COMPACT_RELIEF, ExtractOptions
    from inference.pbr_analytic import normals_from_height, slope_scale_for
    from inference.pipeline import estimate_pbr
    texture = np.random.default_rng(7).random((64, 64, 3)).astype(np.float32)
    options = ExtractOptions(backend="compact", checkpoint=str(tmp_path / "relief"))
    alone = compact.estimate_pbr_compact(texture, options)
    auto = estimate_pbr(texture, options)
    assert alone.estimator == COMPACT_RELIEF and "compact normal" in auto.estimator
    assert np.array_equal(auto.normal, alone.normal) and np.array_equal(auto.roughness, alone.roughness)
    again = normals_from_height(auto.height, slope_scale_for(texture.shape))
    assert np.abs(again - auto.normal).mean() < 0.005           # all but where the height clips at 0 or 1


def test_pbr_estimator_choice_without_installed_weights(tmp_path, monkeypatch):
    """'auto' takes every map from the analytic estimator when no compact weights are installed; 'compact' says
    what is missing; an unknown name is refused."""
    from inference.backends import compact
    from inference.extraction import ExtractionError, ExtractOptions
    from inference.pipeline import estimate_pbr
    monkeypatch.setattr(compact, "MODELS_DIR", tmp_path / "no_models")
    compact._cache.clear()
    texture = np.random.default_rng(0).random((64, 64, 3)).astype(np.float32)
    assert estimate_pbr(texture, ExtractOptions()).estimator == "auto: analytic"
    with pytest.raises(ExtractionError, match="weights are not installed"):
        estimate_pbr(texture, ExtractOptions(pbr_estimator="compact"))
    with pytest.raises(ExtractionError, match="unknown PBR estimator"):
        ExtractOptions(pbr_estimator="matfusion")


def _disk_crop(size=64):
    """A red disk on a green-grey fabric with a light gradient: a print crop the analytic backend separates."""
    yy, xx = np.mgrid[0:size, 0:size] / size
    crop = np.empty((size, size, 3), np.float32)
    crop[:] = (0.45, 0.55, 0.40)
    crop *= (0.8 + 0.3 * xx)[:, :, None]
    crop[(yy - 0.5) ** 2 + (xx - 0.5) ** 2 < 0.09] = (0.85, 0.1, 0.1)
    return np.clip(crop, 0, 1)


@pytest.mark.parametrize("process", ["ddpm", "residual_shift"])
def test_analytic_residual_print_model_starts_at_the_analytic_print(process):
    """residual='analytic': the network sees the crop and the analytic result (its input weights for both
    start at zero) and an untrained model samples exactly the analytic backend's print on black, guided or
    not; without the base it refuses."""
    from inference.backends.analytic import AnalyticBackend
    from inference.compact.analytic_base import analytic_base
    from inference.compact.denoiser import ConditionalDenoiser, DenoiserConfig, encode
    from inference.compact.sampling import sample
    cfg = DenoiserConfig(kind="print", image_size=64, block_out_channels=(32, 32, 32), residual="analytic",
                         process=process)
    model = ConditionalDenoiser(cfg).eval()
    assert model.unet.conv_in.weight.shape[1] == 3 * cfg.channels
    assert float(model.unet.conv_in.weight[:, cfg.channels:].detach().abs().max()) == 0.0
    big = _disk_crop(128)                     # at the analytic backend's own output size: its result as it is
    assert np.array_equal(analytic_base(big, "print", 128),
                          AnalyticBackend().flatten(big, kind="print", samples=1, seed=0)[0][0])
    crop = _disk_crop()
    expected = analytic_base(crop, "print", 64)
    assert expected[32, 32, 0] > 0.5 and expected[2, 2].max() < 0.05        # the disk kept, the fabric black
    for guidance in (1.0, 1.5):
        out = sample(model, crop, samples=2, steps=5, guidance=guidance, seed=2)
        if process == "residual_shift":                 # its last step returns the z0 estimate itself
            assert np.abs(out[1] - expected).max() < 1e-4
        else:                                           # DDIM's last step keeps √(1 − ᾱ_0) of its noise
            assert np.abs(out[1] - expected).mean() < 0.01
    with pytest.raises(ValueError, match="analytic base"):
        model.condition(encode(torch.from_numpy(crop.transpose(2, 0, 1))[None], cfg.patch))


def test_analytic_residual_texture_training_aligns_targets_to_the_base(pairs, tmp_path):
    """Training on the analytic base: each pair's base is computed once (cached by pair key), flipped with
    its crop, the target rolled to the base's phase; the run trains and resumes."""
    from inference.compact.analytic_base import BaseCache, analytic_base
    from inference.compact.training import make_batch
    from inference.synth.shards import iter_pairs
    from inference.tileability import align_cyclic
    records = list(iter_pairs(pairs, limit=2))
    units = [{"x": r.x, **r.target, "meta": r.meta, "key": r.key} for r in records]
    cache = BaseCache("texture", 256)
    batch = make_batch("texture", units, np.random.default_rng(0), align_targets=True, base_cache=cache)
    again = make_batch("texture", units, np.random.default_rng(0), align_targets=True, base_cache=cache)
    assert len(cache) == 2 and torch.equal(batch["base"], again["base"])
    rng = np.random.default_rng(0)
    flips = [(bool(rng.random() < 0.5), bool(rng.random() < 0.5)) for _ in units]
    for i, (u, (fx, fy)) in enumerate(zip(units, flips)):
        base = analytic_base(u["x"], "texture", 256)
        x0 = u["x0"]
        base, x0 = (base[:, ::-1], x0[:, ::-1]) if fx else (base, x0)
        base, x0 = (base[::-1], x0[::-1]) if fy else (base, x0)
        got = batch["base"][i].numpy().transpose(1, 2, 0)
        assert np.abs(got - base).max() < 2e-3                              # float16 cache
        want = align_cyclic(np.ascontiguousarray(x0), np.ascontiguousarray(got))
        assert np.abs(batch["target"][i].numpy().transpose(1, 2, 0) - want).max() < 1e-6
    model = {**TINY, "residual": "analytic", "process": "residual_shift", "shift_steps": 8}
    _train(pairs, tmp_path / "an", 2, model=model)
    _train(pairs, tmp_path / "an", 3, model=model, resume=True)
    card = json.loads((tmp_path / "an" / "model_card.json").read_text())
    assert card["steps"] == 3 and card["model"]["residual"] == "analytic"
    # the backend hands on the analytic tile's extent in the crop, which the tile-size estimate needs
    from inference.backends.analytic import AnalyticBackend
    from inference.backends.compact import CompactBackend
    from inference.extraction import CancelToken
    crop = records[0].x
    _, analytic = AnalyticBackend().flatten(crop, kind="texture", samples=1, seed=0)
    out, details = CompactBackend(tmp_path / "an").flatten(crop, kind="texture", samples=1, seed=0, steps=2,
                                                         guidance=1.0, progress=lambda *a: None,
                                                         cancel=CancelToken())
    assert out[0].shape == (256, 256, 3) and details["base"] == "analytic"
    assert details["tile_fraction"] == pytest.approx(tuple(analytic["tile_fraction"]), abs=1e-6)


def test_print_targets_warped_into_the_crops_frame_overlap_the_print_in_the_crop(tmp_path):
    """synth records each print pair's first-order map from target to crop pixels; --align-targets warps
    the print on black with it, so the target covers the pixels where the crop shows the print (measured
    against the analytic backend's mask of the crop) far better than the upright, frame-filling target."""
    from inference.compact.analytic_base import analytic_base
    from inference.compact.training import make_batch
    from inference.print_registration import print_in_crop_frame
    from inference.synth.builder import build
    from inference.synth.shards import iter_pairs
    build(tmp_path, pairs=4, kind="print", split="test", workers=1, seed=0, data_root=SYNTH_DATA, pairs_per_shard=4,
          show_progress=False, contact_sheet=False)
    units = [{"x": r.x, **r.target, "meta": r.meta, "key": r.key} for r in iter_pairs(tmp_path)]
    iou = lambda a, b: (a & b).sum() / max(1, (a | b).sum())
    gains = []
    for u in units:
        seen = analytic_base(u["x"], "print", 256).max(axis=2) > 0.12
        warped = print_in_crop_frame(u["print_on_black"], u["meta"], (256, 256)).max(axis=2) > 0.12
        upright = u["print_on_black"].max(axis=2) > 0.12
        gains.append(iou(warped, seen) - iou(upright, seen))
    assert np.mean(gains) > 0.1 and min(gains) > -0.05
    batch = make_batch("print", units, np.random.default_rng(0), align_targets=True)
    assert batch["target"].shape == (4, 3, 256, 256)
    # the sample sheet of such a run shows the target it trains on, not the upright one
    from inference.compact.training import print_target
    assert np.array_equal(print_target(units[1], align_targets=True),
                          print_in_crop_frame(units[1]["print_on_black"], units[1]["meta"], (256, 256)))
    assert print_target(units[1]) is units[1]["print_on_black"]
    del units[0]["meta"]["print_affine_target_to_crop"]
    with pytest.raises(ValueError, match="target-to-crop map"):
        make_batch("print", units[:1], np.random.default_rng(0), align_targets=True)


def test_low_band_space_keeps_the_bases_detail_and_wraps(pairs, tmp_path):
    """space='low_band': the diffusion runs on each 8x8 cell's mean colour; the output is the analytic base's
    high band plus the sampled low band, upsampled periodically for textures (shifting the cells by one
    shifts the image by 8 px), so its mean colour is the low band's; with a cutoff only the smooth part of
    the correction is applied; an untrained model samples the base itself, guided or not; it needs the
    analytic residual; it trains (on smoothed targets), and the backend serves it."""
    from inference.compact.analytic_base import analytic_base
    from inference.compact.denoiser import ConditionalDenoiser, DenoiserConfig, encode
    from inference.compact.low_band import cell_means, merge, smooth, upsample
    from inference.compact.sampling import sample
    from inference.synth.shards import iter_pairs
    g = torch.Generator().manual_seed(0)
    low = torch.rand(1, 3, 8, 8, generator=g)
    assert torch.allclose(upsample(low.roll(1, dims=3), 8, wrap=True), upsample(low, 8, wrap=True).roll(8, dims=3),
                          atol=1e-6)
    assert not torch.allclose(upsample(low.roll(1, dims=3), 8, wrap=False),
                              upsample(low, 8, wrap=False).roll(8, dims=3), atol=1e-3)
    base_image, target_image = torch.rand(2, 3, 64, 64, generator=g).chunk(2)
    base, target = encode(base_image, 8), encode(target_image, 8)
    merged = merge(cell_means(target), base, 8, wrap=True)
    assert torch.allclose(merged.mean(dim=(2, 3)), (target_image * 2 - 1).mean(dim=(2, 3)), atol=1e-5)
    assert torch.allclose(merge(cell_means(base), base, 8, wrap=True), base_image * 2 - 1, atol=1e-6)
    with pytest.raises(ValueError, match="residual 'analytic'"):
        ConditionalDenoiser(DenoiserConfig(space="low_band", residual="none"))
    # the cutoff keeps only the smooth part of the correction: a projection (twice = once) that leaves the
    # base's own pattern in place and passes a smooth colour change through
    field = torch.randn(2, 3, 32, 32, generator=g)
    assert torch.allclose(smooth(smooth(field, 2), 2), smooth(field, 2), atol=1e-5)
    assert float(smooth(field, 2).std()) < 0.3 * float(field.std())
    ramp = torch.cos(torch.arange(32) * 2 * np.pi / 32).view(1, 1, 1, 32).expand(1, 3, 32, 32)
    assert torch.allclose(smooth(ramp, 2), ramp, atol=1e-5)
    pattern = torch.cos(torch.arange(32) * 2 * np.pi * 6 / 32).view(1, 1, 1, 32).expand(1, 3, 32, 32)
    big = encode(torch.rand(1, 3, 256, 256, generator=g), 8)
    assert torch.allclose(merge(cell_means(big) + pattern + 0.2, big, 8, wrap=True, cutoff=2),
                          merge(cell_means(big) + 0.2, big, 8, wrap=True), atol=1e-5)
    with pytest.raises(ValueError, match="low_band_cutoff"):
        ConditionalDenoiser(DenoiserConfig(kind="print", space="low_band", residual="analytic", low_band_cutoff=2))

    crop = next(iter_pairs(pairs, limit=1)).x
    cfg = DenoiserConfig(kind="texture", block_out_channels=(32, 32, 32), residual="analytic",
                         process="residual_shift", space="low_band", shift_steps=8)
    model = ConditionalDenoiser(cfg).eval()
    assert model.unet.conv_in.weight.shape[1] == 3 + 2 * 192 and model.unet.conv_out.weight.shape[0] == 3
    expected = analytic_base(crop, "texture", 256)
    for guidance in (1.0, 1.5):
        out = sample(model, crop, samples=2, steps=8, guidance=guidance, seed=1)
        assert np.abs(out[1] - expected).max() < 1e-4
    _train(pairs, tmp_path / "lb", 2, model={**TINY, "residual": "analytic", "process": "residual_shift",
                                             "space": "low_band", "shift_steps": 8, "low_band_cutoff": 2})
    from inference.backends.compact import CompactBackend
    from inference.extraction import CancelToken
    out, details = CompactBackend(tmp_path / "lb").flatten(crop, kind="texture", samples=1, seed=0, steps=8,
                                                         guidance=1.0, progress=lambda *a: None,
                                                         cancel=CancelToken())
    assert out[0].shape == (256, 256, 3) and details["base"] == "analytic"


def test_base_at_the_crops_extent_repeats_the_analytic_tile(pairs, tmp_path):
    """base_extent='crop': the analytic tile repeated the whole number of times closest to the crop's extent
    (a tile of half the crop twice, of a quarter four times, never zero times), so the base shows the
    pattern at the crop's scale; it still tiles, its tile_fraction is the repeated tile's, an untrained
    model samples it exactly, the model refuses it where there is no analytic texture tile, and the backend
    serves it and reports the extent."""
    from inference.compact.analytic_base import analytic_base, analytic_base_and_details, repeats_to_cover
    from inference.compact.denoiser import ConditionalDenoiser, DenoiserConfig
    from inference.compact.sampling import sample
    from inference.evaluation.metrics import seam_ratio
    from inference.synth.shards import iter_pairs
    assert repeats_to_cover((0.5, 0.26)) == (2, 4)
    assert repeats_to_cover((0.74, 1.3)) == (1, 1) and repeats_to_cover((0.3, 0.9)) == (3, 1)
    crops = [r.x for r in iter_pairs(pairs, limit=4)]
    repeated = 0
    for crop in crops:
        tile, details = analytic_base_and_details(crop, "texture", 256)
        base, extent = analytic_base_and_details(crop, "texture", 256, "crop")
        nx, ny = extent["repeats"]
        assert (nx, ny) == repeats_to_cover(details["tile_fraction"])
        assert np.allclose(extent["tile_fraction"], [nx * details["tile_fraction"][0],
                                                     ny * details["tile_fraction"][1]])
        assert base.shape == (256, 256, 3) and seam_ratio(base) < 1.5
        if (nx, ny) == (1, 1):
            assert np.abs(base - tile).max() < 1e-5
        else:
            repeated += 1      # one period of the base is the tile at 1/n of the size
            assert not np.allclose(base, tile, atol=1e-2)
            assert np.abs(np.roll(base, (256 // ny, 256 // nx), axis=(0, 1)) - base).mean() < 0.03
    assert repeated >= 1
    with pytest.raises(ValueError, match="extent"):
        analytic_base(crops[0], "texture", 256, "garment")
    with pytest.raises(ValueError, match="base_extent"):
        ConditionalDenoiser(DenoiserConfig(kind="print", residual="analytic", base_extent="crop"))
    with pytest.raises(ValueError, match="base_extent"):
        ConditionalDenoiser(DenoiserConfig(residual="none", base_extent="crop"))
    crop = crops[0]
    cfg = DenoiserConfig(kind="texture", block_out_channels=(32, 32, 32), residual="analytic",
                         process="residual_shift", space="low_band", shift_steps=8, base_extent="crop")
    out = sample(ConditionalDenoiser(cfg).eval(), crop, samples=1, steps=8, guidance=1.0, seed=1)
    assert np.abs(out[0] - analytic_base(crop, "texture", 256, "crop")).max() < 1e-4
    _train(pairs, tmp_path / "extent", 2, model={**TINY, "residual": "analytic", "process": "residual_shift",
                                                 "space": "low_band", "shift_steps": 8, "base_extent": "crop"})
    from inference.backends.compact import CompactBackend
    from inference.extraction import CancelToken
    out, details = CompactBackend(tmp_path / "extent").flatten(crop, kind="texture", samples=1, seed=0, steps=8,
                                                             guidance=1.0, progress=lambda *a: None,
                                                             cancel=CancelToken())
    expected = analytic_base_and_details(crop, "texture", 256, "crop")[1]["tile_fraction"]
    assert out[0].shape == (256, 256, 3) and np.allclose(details["tile_fraction"], expected)


def test_sample_sheets_are_drawn_at_the_configured_guidance(pairs, tmp_path, monkeypatch):
    """sample_guidance (train --sample-guidance) reaches the sheets' sampler, and the sheet is written."""
    from inference.compact import sampling
    from inference.compact.training import TrainConfig, train
    seen = []
    real = sampling.sample

    def recording(*args, **kwargs):
        seen.append(kwargs["guidance"])
        return real(*args, **{**kwargs, "steps": 2})
    monkeypatch.setattr(sampling, "sample", recording)
    cfg = TrainConfig(kind="texture", steps=1, batch_size=2, warmup_steps=1, log_every=1, checkpoint_every=1,
                      sample_every=1, sample_guidance=1.0, model=TINY, threads=2)
    train(cfg, pairs, tmp_path / "run", print_fn=lambda m: None)
    assert seen and set(seen) == {1.0}
    assert (tmp_path / "run" / "samples" / "step_000001.png").is_file()


def test_bf16_autocast_only_where_the_cpu_computes_bf16_natively(pairs, tmp_path):
    """On a CPU without AVX512-BF16 or AMX, bf16 is emulated and slower than fp32: training and the card say so."""
    from inference.compact.precision import bf16_is_native
    flags = set()
    for line in open("/proc/cpuinfo"):
        if line.startswith("flags"):
            flags = set(line.split(":", 1)[1].split())
            break
    native = "avx512_bf16" in flags or "amx_tile" in flags or "amx_bf16" in flags
    assert bf16_is_native("cpu") == native
    assert bf16_is_native("meta") is False
    _train(pairs, tmp_path / "run", 1)
    card = json.loads((tmp_path / "run" / "model_card.json").read_text())
    assert card["precision"] == ("bf16 autocast" if native else "fp32")


def test_analytic_bases_are_kept_beside_the_shards_for_the_next_run(pairs, tmp_path, monkeypatch):
    """A second run on the same pairs reads the first run's bases instead of computing them again."""
    from inference.compact import analytic_base as ab
    from inference.synth.shards import iter_pairs
    data = tmp_path / "data"
    shutil.copytree(pairs, data, ignore=shutil.ignore_patterns("analytic_bases"))   # other tests' bases
    model = {**TINY, "residual": "analytic", "process": "residual_shift", "shift_steps": 8}
    _train(data, tmp_path / "first", 2, model=model)
    folder = ab.cache_folder(data, "texture", 256, "tile")
    files = sorted(folder.glob("*.npy"))
    assert len(files) == 4 and not list(folder.glob(".*"))             # 2 steps of 2 pairs, no temporaries
    crops = {r.key.replace("/", "__"): r.x for r in iter_pairs(data)}
    for f in files[:2]:
        stored = np.load(f)
        assert stored.dtype == np.float16
        assert np.abs(stored.astype(np.float32) - ab.analytic_base(crops[f.stem], "texture", 256)).max() < 2e-3

    def refuse(*args, **kwargs):
        raise AssertionError("the base was computed again")
    monkeypatch.setattr(ab, "analytic_base", refuse)
    _train(data, tmp_path / "second", 2, model=model)                 # the same seed: the same four pairs
    cache = ab.BaseCache("texture", 256, "tile", folder)
    key = files[0].stem.replace("__", "/")
    assert cache(key, crops[files[0].stem]).shape == (256, 256, 3) and cache.read == 1 and cache.computed == 0
    with pytest.raises(AssertionError, match="computed again"):       # another extent has no bases yet
        ab.BaseCache("texture", 256, "crop", ab.cache_folder(data, "texture", 256, "crop"))(key, crops[files[0].stem])


def test_a_fine_tune_of_shipped_weights_keeps_their_lineage(tmp_path):
    """A run fine-tuned from shipped weights (NAME.safetensors beside NAME.json) lists the runs behind them."""
    from inference.compact.training import _lineage
    models = tmp_path / "models"
    models.mkdir()
    (models / "pbr_estimator.safetensors").write_bytes(b"")
    earlier = [{"run": "a", "steps": 10, "wall_time_s": 5.0}, {"run": "b", "steps": 20, "wall_time_s": 7.0}]
    (models / "pbr_estimator.json").write_text(json.dumps({"kind": "pbr", "lineage": earlier}))
    run = tmp_path / "run"
    run.mkdir()
    (run / "model_card.json").write_text(json.dumps({"kind": "pbr", "steps": 30, "wall_time_s": 9.0, "train": {
        "init_from": str(models / "pbr_estimator.safetensors")}}))
    chain = _lineage(run)
    assert [r["run"] for r in chain] == [str(run), "a", "b"]
    assert sum(r["steps"] for r in chain) == 60
