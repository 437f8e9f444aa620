"""How long the official backend takes per sample on this machine, and what the real model would take.

1. The tiny random pipeline of tests/test_official_backend.py, through OfficialBackend.flatten at 256x256,
   20 steps, 3 samples (loading excluded), with the 2-row batch (default) and the literal 3-row batch.
2. A projection for the released model: the SD 1.5 UNet architecture with 8 input channels and the SD VAE,
   randomly initialised (nothing downloaded), fp32, circular padding as for the texture model. One UNet
   forward on 32x32 latents (256x256 pixels) at batch 3 (one sample's 3-way CFG batch) and batch 2 (our
   2-row batch), one VAE encode and one decode of 256x256; then
       per crop = encode + steps * unet(rows x samples) + samples * decode,
   with the UNet's cost taken as linear in the batch (checked at batch 3 vs 2 in the table).

Run: PYTHONPATH=. .venv/bin/python tests/benchmarks/bench_official.py [--skip-real] [--bf16]
Machines here are noisy (shared cores): each number is the fastest of a few interleaved runs; check the
load average printed first, and treat the numbers as +-15% at best.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")
ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

import numpy as np  # noqa: E402
import torch  # noqa: E402


def timed_interleaved(fns: dict, rounds: int = 2) -> dict:
    """Fastest of ``rounds`` for each callable, run in turn after one warm-up each. On shared cores other
    processes only ever add time, so the minimum is the least disturbed estimate, and interleaving makes a
    burst of load hit all of them rather than skew one."""
    for fn in fns.values():
        fn()
    best = {k: float("inf") for k in fns}
    for _ in range(rounds):
        for k, fn in fns.items():
            t = time.perf_counter()
            fn()
            best[k] = min(best[k], time.perf_counter() - t)
    return best


def bench_tiny(steps: int, samples: int) -> list[tuple[str, float]]:
    from test_official_backend import _build_tiny_pipeline

    from inference.backends.official import OfficialBackend

    rows = []
    crop = np.random.default_rng(0).random((256, 256, 3), dtype=np.float32)
    with tempfile.TemporaryDirectory() as d:
        root = _build_tiny_pipeline(Path(d))
        fns = {}
        for three in (False, True):
            b = OfficialBackend(root, device="cpu", three_way_batch=three)
            b.load("texture")
            fns[3 if three else 2] = (lambda b=b: b.flatten(crop, kind="texture", samples=samples, seed=0, steps=steps,
                                                            guidance=1.5, progress=lambda *a: None, cancel=None))
        for n_rows, t in timed_interleaved(fns, rounds=2).items():
            rows.append((f"tiny pipeline, {steps} steps, {samples} samples, {n_rows}-row batch: per sample",
                         t / samples))
    return rows


def bench_real(steps: int, samples: int, bf16: bool, rounds: int = 2) -> list[tuple[str, float]]:
    from diffusers import AutoencoderKL, UNet2DConditionModel

    from inference.circular_padding import make_conv2d_circular

    t = time.perf_counter()
    torch.manual_seed(0)
    # UNet2DConditionModel's defaults are SD 1.5's blocks: (320, 640, 1280, 1280), 2 layers, 8 heads.
    unet = UNet2DConditionModel(sample_size=64, in_channels=8, out_channels=4, cross_attention_dim=768,
                                block_out_channels=(320, 640, 1280, 1280), layers_per_block=2,
                                attention_head_dim=8).eval()
    vae = AutoencoderKL(in_channels=3, out_channels=3, latent_channels=4, layers_per_block=2,
                        block_out_channels=(128, 256, 512, 512), down_block_types=("DownEncoderBlock2D",) * 4,
                        up_block_types=("UpDecoderBlock2D",) * 4, sample_size=512).eval()
    make_conv2d_circular(unet)
    make_conv2d_circular(vae)
    build = time.perf_counter() - t
    n_unet = sum(p.numel() for p in unet.parameters()) / 1e6
    n_vae = sum(p.numel() for p in vae.parameters()) / 1e6
    print(f"built SD1.5-sized UNet ({n_unet:.0f} M params) and VAE ({n_vae:.0f} M) in {build:.1f} s", flush=True)

    emb = torch.randn(1, 77, 768)
    t_step = torch.tensor(500)

    def unet_fwd(batch, autocast=False):
        x = torch.randn(batch, 8, 32, 32)
        e = emb.expand(batch, -1, -1)

        def run():
            with torch.inference_mode(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=autocast):
                unet(x, t_step, encoder_hidden_states=e)
        return run

    image = torch.rand(1, 3, 256, 256) * 2 - 1
    latent = torch.randn(1, 4, 32, 32)
    rows = []
    fns = {"u3": unet_fwd(3), "u2": unet_fwd(2), "enc": lambda: vae.encode(image), "dec": lambda: vae.decode(latent)}
    if bf16:
        fns["u2b"] = unet_fwd(2, autocast=True)
    with torch.inference_mode():
        best = timed_interleaved(fns, rounds=rounds)
    print("  " + ", ".join(f"{k} {v:.2f} s" for k, v in best.items()), flush=True)
    u3, u2, enc, dec, u2b = best["u3"], best["u2"], best["enc"], best["dec"], best.get("u2b")
    rows += [("SD1.5 UNet forward, 32x32 latent, batch 3 (3-way CFG, 1 sample)", u3),
             ("SD1.5 UNet forward, 32x32 latent, batch 2 (2-row CFG, 1 sample)", u2),
             ("SD VAE encode 256x256", enc),
             ("SD VAE decode 256x256", dec)]
    if u2b is not None:
        rows.append(("SD1.5 UNet forward, batch 2, bf16 autocast (not used by the backend)", u2b))
    for label, per_step in (("3-way", u3), ("2-row", u2)):
        per_sample = steps * per_step + dec
        per_crop = enc + samples * per_sample
        rows.append((f"projected, {label}: per sample ({steps} steps + decode)", per_sample))
        rows.append((f"projected, {label}: per crop ({samples} samples + encode)", per_crop))
    if u2b is not None:
        rows.append((f"projected, 2-row bf16: per crop ({samples} samples)", enc + samples * (steps * u2b + dec)))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--samples", type=int, default=3)
    ap.add_argument("--skip-real", action="store_true", help="only the tiny pipeline")
    ap.add_argument("--bf16", action="store_true", help="also time the real UNet under bf16 autocast")
    ap.add_argument("--rounds", type=int, default=2, help="timed rounds per real-size measurement (min is kept)")
    args = ap.parse_args()
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, load average {os.getloadavg()[0]:.2f}",
          flush=True)
    rows = bench_tiny(args.steps, args.samples)
    if not args.skip_real:
        rows += bench_real(args.steps, args.samples, args.bf16, args.rounds)
    width = max(len(r[0]) for r in rows)
    print()
    print(f"{'what':<{width}}  seconds")
    print("-" * (width + 10))
    for label, sec in rows:
        print(f"{label:<{width}}  {sec:8.2f}")


if __name__ == "__main__":
    main()
