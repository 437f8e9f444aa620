"""OfficialBackend on a tiny randomly initialised pipeline of the released classes, saved in the
InstructPix2Pix layout; nothing is downloaded. Also the circular-padding helper it relies on."""

import json
import shutil

import numpy as np
import pytest

import diffusers  # noqa: E402
import torch  # noqa: E402
import transformers  # noqa: E402

from inference.backends.official import OfficialBackend, find_pipeline_folder  # noqa: E402
from inference.circular_padding import count_conv2d, make_conv2d_circular, manual_zero_pads  # noqa: E402
from inference.extraction import CancelToken, Cancelled, ExtractionError  # noqa: E402

pytestmark = pytest.mark.slow          # renders, trains, or runs the CLI and the app: make test-fast leaves it out

SCHEDULER = dict(num_train_timesteps=1000, beta_start=0.00085, beta_end=0.012, beta_schedule="scaled_linear",
                 steps_offset=1, prediction_type="epsilon")


def _tiny_tokenizer(folder):
    """A CLIP BPE tokenizer from a vocab.json / merges.txt written here (special tokens + a few letters)."""
    folder.mkdir(parents=True, exist_ok=True)
    vocab = {"<|startoftext|>": 0, "<|endoftext|>": 1}
    for c in "abcdefghijklmnopqrstuvwxyz":
        vocab[c] = len(vocab)
        vocab[c + "</w>"] = len(vocab)
    vocab["fa"] = len(vocab)
    vocab["fab</w>"] = len(vocab)
    (folder / "vocab.json").write_text(json.dumps(vocab))
    (folder / "merges.txt").write_text("#version: 0.2\nf a\nfa b</w>\n")
    tok = transformers.CLIPTokenizer.from_pretrained(folder, local_files_only=True, model_max_length=77)
    return tok, len(vocab)


def _build_tiny_pipeline(root):
    from diffusers import (AutoencoderKL, EulerAncestralDiscreteScheduler, StableDiffusionInstructPix2PixPipeline,
                           UNet2DConditionModel)
    from transformers import CLIPTextConfig, CLIPTextModel

    torch.manual_seed(0)
    # One downsampling in the UNet (latent shifts by 2 commute with it), four VAE blocks (x8, as SD).
    unet = UNet2DConditionModel(
        sample_size=32, in_channels=8, out_channels=4, layers_per_block=1, block_out_channels=(32, 64),
        down_block_types=("DownBlock2D", "CrossAttnDownBlock2D"), up_block_types=("CrossAttnUpBlock2D", "UpBlock2D"),
        cross_attention_dim=32, attention_head_dim=8, norm_num_groups=8)
    vae = AutoencoderKL(
        in_channels=3, out_channels=3, latent_channels=4, layers_per_block=1, block_out_channels=(8, 16, 16, 16),
        down_block_types=("DownEncoderBlock2D",) * 4, up_block_types=("UpDecoderBlock2D",) * 4,
        norm_num_groups=8, sample_size=256)
    tok, n_vocab = _tiny_tokenizer(root / "_tokenizer_src")
    text = CLIPTextModel(CLIPTextConfig(vocab_size=n_vocab, hidden_size=32, intermediate_size=37,
                                        num_hidden_layers=2, num_attention_heads=4, max_position_embeddings=77,
                                        bos_token_id=0, eos_token_id=1, pad_token_id=1))
    scheduler = EulerAncestralDiscreteScheduler(**SCHEDULER)
    pipe = StableDiffusionInstructPix2PixPipeline(vae=vae, text_encoder=text, tokenizer=tok, unet=unet,
                                                  scheduler=scheduler, safety_checker=None, feature_extractor=None,
                                                  requires_safety_checker=False)
    pipe.save_pretrained(root / "fabric-diffusion-texture")
    shutil.copytree(root / "fabric-diffusion-texture", root / "fabric-diffusion-print")
    return root


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory):
    return _build_tiny_pipeline(tmp_path_factory.mktemp("fd_ckpt"))


@pytest.fixture(scope="module")
def backend(ckpt):
    return OfficialBackend(ckpt, device="cpu")


def _crop(h=256, w=256, seed=0):
    return np.random.default_rng(seed).random((h, w, 3), dtype=np.float32)


def _run(backend, crop, **kw):
    args = dict(kind="texture", samples=2, seed=0, steps=3, guidance=1.5,
                progress=lambda *a: None, cancel=CancelToken())
    args.update(kw)
    return backend.flatten(crop, **args)


# ------------------------------------------------------------------------------------------ outputs & seeds

def test_outputs_shapes_ranges_and_seeds(backend, ckpt):
    out, det = _run(backend, _crop(64, 48))          # any size in, 256x256 out (aspect ratio ignored)
    assert len(out) == 2
    for o in out:
        assert o.shape == (256, 256, 3) and o.dtype == np.float32
        assert np.isfinite(o).all() and o.min() >= 0.0 and o.max() <= 1.0
    assert det["confidence"] is None and det["device"] == "cpu" and det["model"].endswith("fabric-diffusion-texture")
    assert det["scheduler"] == "EulerAncestralDiscreteScheduler" and det["steps"] == 3
    assert det["init"] == "latent-inversion" and det["init_noise"] == "shared" and det["guidance_rows"] == 2
    assert len(det["seam_ratio"]) == 2
    assert not np.array_equal(out[0], out[1])        # ancestral noise separates samples sharing one init

    again, _ = _run(backend, _crop(64, 48))
    other, _ = _run(backend, _crop(64, 48), seed=1)
    for a, b in zip(out, again):
        np.testing.assert_array_equal(a, b)
    assert all(np.abs(a - b).max() > 1e-3 for a, b in zip(out, other))


def test_print_kind_uses_noise_init_and_no_circular_padding(backend):
    out, det = _run(backend, _crop(), kind="print")
    assert len(out) == 2 and out[0].shape == (256, 256, 3)
    assert det["init"] == "noise" and det["circular_convs"] == 0
    assert det["model"].endswith("fabric-diffusion-print")
    m = backend.load("print")
    assert count_conv2d(m.pipe.unet)[0] == 0 and count_conv2d(m.pipe.vae)[0] == 0
    assert manual_zero_pads(m.pipe.vae) > 0          # untouched diffusers VAE encoder


def test_texture_kind_is_circular_everywhere(ckpt, backend):
    """As released: every Conv2d circular; the encoder's hand-made Downsample2D zero pad stays unless
    fix_downsample_pad is asked for."""
    m = backend.load("texture")
    for net in (m.pipe.unet, m.pipe.vae):
        circular, total = count_conv2d(net)
        assert total > 0 and circular == total
    assert manual_zero_pads(m.pipe.vae) > 0
    assert m.circular_convs == count_conv2d(m.pipe.unet)[1] + count_conv2d(m.pipe.vae)[1]
    fixed = OfficialBackend(ckpt, device="cpu", fix_downsample_pad=True).load("texture")
    assert manual_zero_pads(fixed.pipe.vae) == 0


def test_pipelines_are_cached(backend):
    a = backend.load("texture")
    n = len(backend._cache)
    assert backend.load("texture") is a and len(backend._cache) == n
    assert backend.load("print") is not a


def test_three_way_batch_matches_two_way(ckpt, backend):
    two, _ = _run(backend, _crop(), seed=3)
    three_backend = OfficialBackend(ckpt, device="cpu", three_way_batch=True)
    three, det = _run(three_backend, _crop(), seed=3)
    assert det["guidance_rows"] == 3
    for a, b in zip(two, three):
        np.testing.assert_allclose(a, b, atol=2e-4)


def test_initial_latent_is_the_noised_standardised_crop_latent(backend):
    """First UNet input: scale_model_input(add_noise((z - mean) / std, eps, t0)) and [z, 0] conditioning."""
    from inference.backends.official import _prepare_image

    m = backend.load("texture")
    image = _prepare_image(_crop())
    eps = torch.randn((1, 4, 32, 32), generator=torch.Generator().manual_seed(5))
    seen = []
    hook = m.pipe.unet.register_forward_pre_hook(lambda mod, args: seen.append(args[0].clone()))
    try:
        backend.sample(m, image, samples=1, seed=0, steps=2, guidance=1.5, init_noise=eps)
    finally:
        hook.remove()
    with torch.inference_mode():
        z = m.pipe.vae.encode(image).latent_dist.mode()
    z_std = (z - z.mean()) / z.std()
    sched = type(m.pipe.scheduler).from_config(m.pipe.scheduler.config)
    sched.set_timesteps(2)
    t0 = sched.timesteps[:1]
    expected = sched.scale_model_input(sched.add_noise(z_std, eps, t0), t0[0])
    first = seen[0]
    assert first.shape == (2, 8, 32, 32)            # [cond row, uncond row] x (noisy latent ++ image latent)
    torch.testing.assert_close(first[0, :4], expected[0], atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(first[1, :4], expected[0], atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(first[0, 4:], z[0], atol=1e-5, rtol=1e-5)
    assert torch.count_nonzero(first[1, 4:]) == 0


# ------------------------------------------------------------------------------------------ tileability

def test_downsample2d_pad_becomes_circular():
    import torch.nn.functional as F
    from diffusers.models.downsampling import Downsample2D

    torch.manual_seed(0)
    ds = Downsample2D(4, use_conv=True, out_channels=4, padding=0)
    x = torch.randn(1, 4, 16, 16)
    assert make_conv2d_circular(ds) == 1 and make_conv2d_circular(ds) == 0
    with torch.no_grad():
        want = F.conv2d(F.pad(x, (0, 1, 0, 1), mode="circular"), ds.conv.weight, ds.conv.bias, stride=2)
        got = ds(x)
        torch.testing.assert_close(got, want)
        # equivariant to even shifts, which the zero-padded original is not
        torch.testing.assert_close(ds(torch.roll(x, (2, 4), (2, 3))), torch.roll(got, (1, 2), (2, 3)))


def _shift_error(f, x, shift_in, shift_out):
    with torch.no_grad():
        a = f(torch.roll(x, (shift_in, -shift_in), (2, 3)))
        b = torch.roll(f(x), (shift_out, -shift_out), (2, 3))
    return float((a - b).abs().max() / b.abs().max())


def test_texture_networks_are_shift_equivariant(backend, ckpt):
    """The decoder and UNet (what makes the output tile) are circular as released; the encoder is only
    with fix_downsample_pad."""
    from diffusers import AutoencoderKL

    released = backend.load("texture")
    m = OfficialBackend(ckpt, device="cpu", fix_downsample_pad=True).load("texture")
    p = backend.load("print")
    torch.manual_seed(1)
    x = torch.rand(1, 3, 256, 256) * 2 - 1
    z = torch.randn(1, 4, 32, 32)
    emb = m.empty_embeds
    t = torch.tensor(500)

    def enc(net):
        return lambda v: net.encode(v).latent_dist.mode()

    def dec(net):
        return lambda v: net.decode(v).sample

    def unet(net):
        return lambda v: net(torch.cat([v, v], 1), t, encoder_hidden_states=emb).sample

    # encoder: 8 px -> 1 latent px; decoder: 1 latent px -> 8 px; UNet (one downsampling): 2 -> 2
    assert _shift_error(enc(m.pipe.vae), x, 16, 2) < 1e-4
    assert _shift_error(dec(m.pipe.vae), z, 1, 8) < 1e-4
    assert _shift_error(unet(m.pipe.unet), z, 2, 2) < 1e-4
    assert _shift_error(dec(released.pipe.vae), z, 1, 8) < 1e-4
    assert _shift_error(unet(released.pipe.unet), z, 2, 2) < 1e-4
    # seamless tiling, stated directly: the net on a 2x2 tiling of its input gives the 2x2 tiling of its output
    with torch.no_grad():
        tiled = m.pipe.vae.decode(z.repeat(1, 1, 2, 2)).sample
        torch.testing.assert_close(tiled, m.pipe.vae.decode(z).sample.repeat(1, 1, 2, 2), atol=1e-4, rtol=1e-4)
        zz = z.repeat(1, 1, 2, 2)
        torch.testing.assert_close(unet(m.pipe.unet)(zz), unet(m.pipe.unet)(z).repeat(1, 1, 2, 2),
                                   atol=1e-4, rtol=1e-4)
    # the same checks fail without circular padding (print model), so they test something
    assert _shift_error(enc(p.pipe.vae), x, 16, 2) > 1e-2
    assert _shift_error(dec(p.pipe.vae), z, 1, 8) > 1e-2
    assert _shift_error(unet(p.pipe.unet), z, 2, 2) > 1e-2
    # and the plain padding_mode switch (as released) leaves the encoder's zero pads: not equivariant
    plain = AutoencoderKL.from_pretrained(ckpt / "fabric-diffusion-texture", subfolder="vae", local_files_only=True)
    make_conv2d_circular(plain, fix_downsample_pad=False)
    assert manual_zero_pads(plain) > 0
    assert _shift_error(enc(plain), x, 16, 2) > 1e-3


def test_whole_texture_recipe_commutes_with_circular_shifts(ckpt):
    """With a deterministic scheduler and the noise shifted too, shifting the crop by 16 px (two latent px)
    shifts every output by exactly 16 px: the output lives on a torus, i.e. it tiles."""
    from diffusers import DDIMScheduler
    from inference.backends.official import _prepare_image

    b = OfficialBackend(ckpt, device="cpu", fix_downsample_pad=True)   # exact only with a circular encoder
    m = b.load("texture")
    m.pipe.scheduler = DDIMScheduler(**SCHEDULER, clip_sample=False, set_alpha_to_one=False)
    image = _prepare_image(_crop(seed=4))
    eps = torch.randn((2, 4, 32, 32), generator=torch.Generator().manual_seed(2))
    kw = dict(samples=2, seed=0, steps=2, guidance=1.5)
    out, info = b.sample(m, image, init_noise=eps, **kw)
    rolled, _ = b.sample(m, torch.roll(image, (16, -32), (2, 3)), init_noise=torch.roll(eps, (2, -4), (2, 3)), **kw)
    assert info["scheduler"] == "DDIMScheduler"
    np.testing.assert_allclose(rolled, np.roll(out, (16, -32), (2, 3)), atol=2e-4)
    assert np.abs(out[0] - out[1]).max() > 1e-3     # and different noise still gives different samples


# ------------------------------------------------------------------------------------------ folders & errors

def test_folder_resolution(ckpt, tmp_path):
    tex, prn = ckpt / "fabric-diffusion-texture", ckpt / "fabric-diffusion-print"
    assert find_pipeline_folder(ckpt, "texture") == tex
    assert find_pipeline_folder(ckpt, "print") == prn
    assert find_pipeline_folder(tex, "texture") == tex          # the pipeline folder itself
    assert find_pipeline_folder(tex, "print") == prn            # the texture folder given: print beside it
    logo = tmp_path / "fabric-diffusion-logo"                   # the print repository's other name
    logo.mkdir()
    assert find_pipeline_folder(tmp_path, "print") == logo


def _error(backend_root, kind="texture"):
    with pytest.raises(ExtractionError) as e:
        _run(OfficialBackend(backend_root, device="cpu"), _crop(32, 32), kind=kind)
    return str(e.value)


def test_missing_folder_error(tmp_path):
    msg = _error(tmp_path / "nope")
    assert "not found" in msg and "nope" in msg and "model_index.json" in msg
    assert "needs a checkpoint folder" in _error(None)


def test_folder_without_unet_error(ckpt, tmp_path):
    broken = tmp_path / "fabric-diffusion-texture"
    shutil.copytree(ckpt / "fabric-diffusion-texture", broken)
    shutil.rmtree(broken / "unet")
    (broken / "vae" / "diffusion_pytorch_model.safetensors").unlink()
    for root in (broken, tmp_path):                             # the folder itself, or its parent
        msg = _error(root)
        assert "missing unet/" in msg and "vae/ weights" in msg and str(broken) in msg
        assert "text_encoder/" not in msg.split("Expected")[0]   # only what is missing is listed


def test_junk_folder_error(tmp_path):
    (tmp_path / "notes.txt").write_text("hello")
    (tmp_path / "weights").mkdir()
    msg = _error(tmp_path)
    assert "no texture model" in msg and "fabric-diffusion-texture" in msg and "notes.txt" in msg
    assert "fabric-diffusion-print" in _error(tmp_path, kind="print")
    (tmp_path / "notes.txt").unlink()
    junk = tmp_path / "weights"
    (junk / "model_index.json").write_text("{not json")
    msg = _error(junk)
    assert "readable model_index.json" in msg and "unet/" in msg


def test_corrupt_weights_error(ckpt, tmp_path):
    broken = tmp_path / "fabric-diffusion-texture"
    shutil.copytree(ckpt / "fabric-diffusion-texture", broken)
    (broken / "unet" / "diffusion_pytorch_model.safetensors").write_bytes(b"junk" * 10)
    msg = _error(broken)
    assert "could not load the texture model" in msg and str(broken) in msg


# ------------------------------------------------------------------------------------------ cancel & progress

def test_progress_and_cancel_after_first_step(backend):
    seen = []
    _run(backend, _crop(), steps=3, progress=lambda s, d, t: seen.append((s, d, t)))
    assert seen == [("flatten", i, 3) for i in range(4)]

    token = CancelToken()
    seen.clear()

    def progress(stage, done, total):
        seen.append(done)
        if done == 1:
            token.cancel()

    with pytest.raises(Cancelled):
        _run(backend, _crop(), steps=20, progress=progress, cancel=token)
    assert seen == [0, 1]

    token = CancelToken()
    token.cancel()
    with pytest.raises(Cancelled):
        _run(backend, _crop(), cancel=token)


def test_pickled_pipeline_weights_are_never_loaded(ckpt, tmp_path):
    """A pipeline folder whose UNet weights are a .bin pickle (the planted payload would create a file when
    unpickled) is refused with a message, and nothing runs."""
    import os

    class Payload:
        def __reduce__(self):
            return (os.system, (f"touch {tmp_path / 'ran'}",))

    folder = tmp_path / "fabric-diffusion-texture"
    shutil.copytree(ckpt / "fabric-diffusion-texture", folder)
    for w in (folder / "unet").glob("diffusion_pytorch_model*.safetensors"):
        w.unlink()
    torch.save({"w": Payload()}, folder / "unet" / "diffusion_pytorch_model.bin")
    with pytest.raises(ExtractionError, match="pickles are never loaded"):
        OfficialBackend(checkpoint=folder).flatten(np.zeros((64, 64, 3), np.float32), kind="texture", samples=1,
                                                   seed=0, steps=1, guidance=1.0, progress=lambda *a: None,
                                                   cancel=CancelToken())
    assert not (tmp_path / "ran").exists()
