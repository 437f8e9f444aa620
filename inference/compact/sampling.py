"""Sampling the compact normaliser: DDIM, classifier-free guidance on the image condition, and the released
recipe's latent-inversion start (the crop's encoding, standardised per image, noised to the first timestep).

A model trained on the residual-shift process (residual_shift.py) is sampled on that process instead: from
its base plus noise, through the steps it was trained on, guidance applied to its z0 estimates."""

from __future__ import annotations

import numpy as np
import torch

from ..extraction import CancelToken, ProgressFn, no_progress
from .denoiser import ConditionalDenoiser, encode, make_scheduler
from .low_band import cell_means


@torch.inference_mode()
def sample(model: ConditionalDenoiser, crop: np.ndarray, *, samples: int = 3, steps: int = 20,
           guidance: float = 1.5, seed: int = 0, progress: ProgressFn = no_progress,
           cancel: CancelToken | None = None, autocast: bool = False,
           analytic: np.ndarray | None = None) -> list[np.ndarray]:
    """crop: size x size x 3 sRGB float in [0, 1] at the model's image size. Returns `samples` images.
    analytic: a residual-on-analytic model's base for this crop, if the caller has it (analytic_base.py);
    computed here otherwise."""
    cfg = model.config
    if cfg.process == "residual_shift":
        return _sample_residual_shift(model, crop, samples=samples, steps=steps, guidance=guidance, seed=seed,
                                      progress=progress, cancel=cancel, autocast=autocast, analytic=analytic)
    device = next(model.parameters()).device
    scheduler = make_scheduler(cfg)
    scheduler.set_timesteps(steps)
    timesteps = scheduler.timesteps
    generator = torch.Generator().manual_seed(int(seed))

    # 1. Condition: the crop's encoding, the same for every sample; zeros for the unconditional rows.
    guided = guidance != 1.0
    cond, base_from = _condition(model, crop, samples, guided, analytic)
    c = base_from[:samples]                                                    # (n, C, g, g)

    # 2. Initial latent by inversion: standardise the crop's encoding, noise it to the first timestep.
    z = c[:, :cfg.cell_channels]                                               # the crop's own encoding
    z = cell_means(z) if cfg.space == "low_band" else z
    z = (z - z.mean(dim=(1, 2, 3), keepdim=True)) / z.std(dim=(1, 2, 3), keepdim=True).clamp_min(1e-6)
    noise = torch.randn(z.shape, generator=generator).to(device)
    zt = scheduler.add_noise(z, noise, timesteps[:1].repeat(samples))
    share = model.condition_share(cond)                      # the same at every step (condition_share.py)

    # 3. Denoising loop: the model's z0 estimate from the conditional and unconditional
    #    rows, guided: out = uncond + guidance * (cond - uncond).
    progress("flatten", 0, steps)
    for i, t in enumerate(timesteps):
        if cancel is not None:
            cancel.raise_if_cancelled()
        rows = torch.cat([zt, zt]) if guided else zt
        tt = t.repeat(rows.shape[0]).to(device)
        with torch.autocast(device.type, dtype=torch.bfloat16, enabled=autocast):
            out = model(rows, tt, cond, base_from=base_from, share=share).float()
        if guided:
            out_cond, out_uncond = out.chunk(2)
            out = out_uncond + guidance * (out_cond - out_uncond)
        zt = scheduler.step(out, t, zt, generator=generator).prev_sample
        progress("flatten", i + 1, steps)

    # 4. Decode: pixel shuffle back to the image (the low band: onto the analytic base's high band).
    images = model.to_images(zt, c).cpu().numpy().transpose(0, 2, 3, 1)
    return [np.ascontiguousarray(im, dtype=np.float32) for im in images]


def _condition(model: ConditionalDenoiser, crop: np.ndarray, samples: int, guided: bool,
               analytic: np.ndarray | None = None):
    """(condition rows, base rows): the crop's encoding (and a residual-on-analytic model's analytic base
    after it) for every sample, then zeros for the unconditional rows when guided; a residual model's base
    always comes from the crop."""
    device = next(model.parameters()).device
    cfg = model.config

    def encoded(image: np.ndarray) -> torch.Tensor:
        t = torch.from_numpy(np.ascontiguousarray(image.transpose(2, 0, 1)))[None].float().to(device)
        return encode(t, cfg.patch)

    base = None
    if cfg.residual == "analytic":
        from .analytic_base import analytic_base
        base = encoded(analytic_base(crop, cfg.kind, cfg.image_size, cfg.base_extent) if analytic is None else analytic)
    c = model.condition(encoded(crop), base).repeat(samples, 1, 1, 1)
    if not guided:
        return c, c
    return torch.cat([c, torch.zeros_like(c)]), torch.cat([c, c])


def _sample_residual_shift(model: ConditionalDenoiser, crop: np.ndarray, *, samples: int, steps: int,
                           guidance: float, seed: int, progress: ProgressFn, cancel: CancelToken | None,
                           autocast: bool, analytic: np.ndarray | None = None) -> list[np.ndarray]:
    """The residual-shift process (residual_shift.py) from its end, the analytic base plus noise, back to z0 in `steps` of its steps, with guidance on the z0 estimates."""
    cfg = model.config
    device = next(model.parameters()).device
    schedule = make_scheduler(cfg)
    timesteps = schedule.timesteps(steps)
    generator = torch.Generator().manual_seed(int(seed))
    guided = guidance != 1.0
    cond, base_from = _condition(model, crop, samples, guided, analytic)
    base = model.base(base_from[:samples])
    zt = schedule.start(base, torch.randn(base.shape, generator=generator).to(device))
    share = model.condition_share(cond)                      # the same at every step (condition_share.py)

    progress("flatten", 0, len(timesteps))
    for i, t in enumerate(timesteps):
        if cancel is not None:
            cancel.raise_if_cancelled()
        tt = torch.full((samples,), t, dtype=torch.long)
        zin, embed = schedule.model_input(zt, tt)
        rows, embed = (torch.cat([zin, zin]), torch.cat([embed, embed])) if guided else (zin, embed)
        with torch.autocast(device.type, dtype=torch.bfloat16, enabled=autocast):
            z0_hat = model(rows, embed, cond, base_from=base_from, share=share).float()
        if guided:
            z_cond, z_uncond = z0_hat.chunk(2)
            z0_hat = z_uncond + guidance * (z_cond - z_uncond)
        zt = schedule.step(z0_hat, zt, t, timesteps[i + 1] if i + 1 < len(timesteps) else None, generator)
        progress("flatten", i + 1, len(timesteps))

    images = model.to_images(zt, base_from[:samples]).cpu().numpy().transpose(0, 2, 3, 1)
    return [np.ascontiguousarray(im, dtype=np.float32) for im in images]
