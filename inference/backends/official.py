"""The released FabricDiffusion models (texture and print), run with the released inference recipe.

The weights are Stable Diffusion 1.5 InstructPix2Pix-style diffusers pipelines (model_index.json, unet/,
vae/, text_encoder/, tokenizer/, scheduler/). ``checkpoint`` is either such a pipeline folder (used for
whichever kind is asked, unless its name is the other kind's: then the folder beside it is used) or a
parent holding ``fabric-diffusion-texture/`` and ``fabric-diffusion-print/`` (the print repository is
also published as ``fabric-diffusion-logo``, so that name is accepted too; a Hugging Face cache folder,
``models--<owner>--<name>/snapshots/<rev>/``, is found as well). Nothing is downloaded: every load is
``local_files_only``.

The recipe, as released, and how it is done here:

* Tileability: ``padding_mode='circular'`` on every Conv2d of the UNet and the VAE, texture model only
  (inference.circular_padding). The VAE encoder's Downsample2D pads right/bottom with zeros by hand before
  a padding-0 conv, which setting padding_mode does not reach; the release leaves it, and so does the
  default here (exactly the released recipe). ``fix_downsample_pad=True`` makes it circular too (it only
  touches the conditioning latent near the right/bottom edges).
* Input: the crop is quantised to 8 bits (the released code reads 8-bit files) and resized to 256x256 with
  PIL's bicubic filter, aspect ratio ignored; scaled to [-1, 1] as the pipeline's image processor does.
* Conditioning: the crop's VAE latent (the posterior's mode, unscaled, as InstructPix2Pix does) is
  concatenated to the noisy latent (8 UNet input channels). The text prompt is empty.
* Guidance: InstructPix2Pix runs a 3-way batch per step, (text, image), (no text, image), (no text, no
  image), and combines ``uncond + g_text * (text - image) + g_image * (image - uncond)``. The released call
  uses ``guidance_scale=7`` with an empty prompt, so the "text" and "no text" rows get the same empty-prompt
  embedding and the same image latent: identical inputs, so ``text - image`` is zero (up to the rounding
  of batched kernels, which the 7x would only amplify). By default we evaluate the two distinct rows only,
  ``uncond + g_image * (image - uncond)``, one third less UNet work; ``three_way_batch=True`` runs the
  literal 3-way batch and formula (the tests check both agree). The pipeline's switch is kept: guidance
  is on when ``text_guidance > 1 and image_guidance >= 1``, else one conditional pass.
* Sampling: the folder's own scheduler, from its scheduler_config.json (the original InstructPix2Pix
  release ships EulerAncestralDiscreteScheduler; the released FabricDiffusion folders could not be
  inspected offline, so nothing here assumes one), ``steps`` steps (20), image guidance ``guidance`` (1.5).
  A fresh scheduler is built from that config for every call (schedulers keep a step index), so cached
  pipelines can be shared.
* Initialisation, texture model ("latent inversion"): the crop's latent z, standardised per image
  ((z - mean) / std over C, H, W), noised to the first timestep with ``scheduler.add_noise`` and used as the
  initial latent. It is *not* multiplied by ``scheduler.init_noise_sigma``: add_noise already returns a
  sample at the first timestep's noise level in the scheduler's own parametrisation (z + sigma * eps for
  the Euler schedulers, sqrt(a) z + sqrt(1 - a) eps for DDIM/DDPM). The released code divides by
  init_noise_sigma before handing the latent to the pipeline, which multiplies it back: net factor one.
  As released, one noise draw is shared by all samples (the latent is tiled), so the samples differ
  through the scheduler's per-step noise; if the folder's scheduler is deterministic (DDIM, PNDM, ...)
  that would give identical samples, so then each sample gets its own draw (reported in the details).
* Initialisation, print model: pure noise times ``init_noise_sigma`` (the released print path does not
  use the inversion init), one draw per sample.
* Seeds: one CPU ``torch.Generator`` seeded with ``seed`` draws the initial noise and the scheduler's
  per-step noise, so results are reproducible and do not depend on the device's RNG.
* Device: CUDA when available (fp16, as released), else CPU in fp32.

Outputs: ``samples`` HxWx3 float32 sRGB images in [0, 1] at 256x256 (for prints, the print on black).
"""

from __future__ import annotations

import inspect
import json
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from ..extraction import CancelToken, Cancelled, ExtractionError, ProgressFn, no_progress

SIZE = 256
RELEASED_TEXT_GUIDANCE = 7.0
KIND_FOLDERS = {
    "texture": ("fabric-diffusion-texture",),
    "print": ("fabric-diffusion-print", "fabric-diffusion-logo"),
}
_LAYOUT = ("model_index.json, unet/, vae/, text_encoder/, tokenizer/ and scheduler/ "
           "(a diffusers StableDiffusionInstructPix2PixPipeline folder)")
# Schedulers that draw fresh noise every step (so samples that start from the same latent still differ).
_STOCHASTIC_SCHEDULERS = {
    "EulerAncestralDiscreteScheduler", "KDPM2AncestralDiscreteScheduler", "DDPMScheduler",
    "DPMSolverSDEScheduler", "LCMScheduler", "TCDScheduler", "DDPMParallelScheduler",
}


# ---------------------------------------------------------------------------------------------- folders

def _weights_present(folder: Path, stems: tuple[str, ...]) -> tuple[bool, bool]:
    """(plain weights present, only an 'fp16' variant present) for a component folder."""
    names = [p.name for p in folder.iterdir() if p.is_file()] if folder.is_dir() else []
    plain = variant = False
    for stem in stems:
        for name in names:
            if not name.startswith(stem + "."):
                continue
            rest = name[len(stem) + 1:]
            if rest in ("safetensors", "safetensors.index.json"):
                plain = True
            elif rest in ("fp16.safetensors", "fp16.safetensors.index.json"):
                variant = True
    return plain, variant and not plain


def check_pipeline_folder(folder: Path) -> Optional[str]:
    """Raise ExtractionError listing every missing part; return the weights variant to load ('fp16'/None)."""
    problems = []
    index = folder / "model_index.json"
    if not index.is_file():
        problems.append("model_index.json")
    else:
        try:
            json.loads(index.read_text())
        except (OSError, ValueError) as e:
            problems.append(f"a readable model_index.json ({e})")
    variants = []
    for comp, config, stems in (("unet", "config.json", ("diffusion_pytorch_model",)),
                                ("vae", "config.json", ("diffusion_pytorch_model",)),
                                ("text_encoder", "config.json", ("model", "pytorch_model"))):
        sub = folder / comp
        if not sub.is_dir():
            problems.append(f"{comp}/")
            continue
        if not (sub / config).is_file():
            problems.append(f"{comp}/{config}")
        plain, only_variant = _weights_present(sub, stems)
        if not plain and not only_variant:
            problems.append(f"{comp}/ weights ({stems[0]}.safetensors; .bin pickles are never loaded: "
                            f"convert them to safetensors)")
        variants.append(only_variant)
    if not (folder / "scheduler" / "scheduler_config.json").is_file():
        problems.append("scheduler/scheduler_config.json" if (folder / "scheduler").is_dir() else "scheduler/")
    tok = folder / "tokenizer"
    if not tok.is_dir():
        problems.append("tokenizer/")
    elif not ((tok / "tokenizer.json").is_file() or ((tok / "vocab.json").is_file()
                                                      and (tok / "merges.txt").is_file())):
        problems.append("tokenizer/vocab.json + merges.txt (or tokenizer.json)")
    if problems:
        raise ExtractionError(f"'{folder}' is not a complete FabricDiffusion pipeline folder: missing "
                              f"{', '.join(problems)}. Expected {_LAYOUT}.")
    return "fp16" if variants and all(variants) else None


def _is_pipeline_folder(p: Path) -> bool:
    return (p / "model_index.json").is_file()


def _named_candidates(parent: Path, name: str) -> list[Path]:
    out = [parent / name]
    # Hugging Face hub cache: models--<owner>--<name>/snapshots/<revision>/
    for repo in sorted(parent.glob(f"models--*--{name}")):
        snaps = sorted((p for p in (repo / "snapshots").glob("*") if p.is_dir()),
                       key=lambda p: p.stat().st_mtime, reverse=True)
        out.extend(snaps)
    return out


def find_pipeline_folder(checkpoint, kind: str) -> Path:
    """The pipeline folder for ``kind`` given a pipeline folder or a parent of the released folders."""
    if kind not in KIND_FOLDERS:
        raise ExtractionError(f"unknown kind '{kind}' (choose from {', '.join(KIND_FOLDERS)})")
    if checkpoint is None or str(checkpoint).strip() == "":
        raise ExtractionError("the official backend needs a checkpoint folder: the released "
                              f"{KIND_FOLDERS[kind][0]}/ pipeline folder, or a folder that holds "
                              "fabric-diffusion-texture/ and fabric-diffusion-print/")
    root = Path(checkpoint).expanduser()
    if not root.exists():
        raise ExtractionError(f"official checkpoint folder not found: '{root}'. Expected {_LAYOUT}, or a "
                              "folder holding fabric-diffusion-texture/ and fabric-diffusion-print/.")
    if not root.is_dir():
        raise ExtractionError(f"official checkpoint '{root}' is a file; expected a folder with {_LAYOUT}, "
                              "or a folder holding fabric-diffusion-texture/ and fabric-diffusion-print/.")
    names = KIND_FOLDERS[kind]
    other = [n for k, ns in KIND_FOLDERS.items() if k != kind for n in ns]
    looked = []
    if _is_pipeline_folder(root):
        if root.name not in other:
            return root
        # the other kind's folder was given: look beside it for this kind's
        parents = [root.parent]
        looked.append(f"'{root}' is the {[k for k in KIND_FOLDERS if root.name in KIND_FOLDERS[k]][0]} model")
    else:
        parents = [root]
    for parent in parents:
        for name in names:
            for cand in _named_candidates(parent, name):
                if cand.is_dir():
                    return cand          # completeness is checked (with a precise message) by the caller
                looked.append(str(cand))
    detail = "looked for " + ", ".join(looked)
    if not _is_pipeline_folder(root):
        try:
            entries = sorted(p.name for p in root.iterdir())
        except OSError:
            entries = []
        shown = ", ".join(entries[:8]) + (", ..." if len(entries) > 8 else "")
        detail += f"; it has no model_index.json and holds: {shown or 'nothing'}"
    raise ExtractionError(f"no {kind} model in '{root}': {detail}. Expected either the "
                          f"{names[0]}/ pipeline folder itself ({_LAYOUT}) or a folder holding "
                          f"{' or '.join(n + '/' for n in names)}.")


def resolve_device(device: str = "auto") -> str:
    import torch

    device = (device or "auto").lower()
    if device == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device.startswith("cuda"):
        if not torch.cuda.is_available():
            raise ExtractionError("device 'cuda' was asked for but no CUDA GPU is available (use 'auto' or 'cpu')")
        return device
    if device == "cpu":
        return "cpu"
    raise ExtractionError(f"unknown device '{device}' (choose 'auto', 'cpu' or 'cuda')")


# ---------------------------------------------------------------------------------------------- models

@dataclass
class LoadedModel:
    pipe: object                  # StableDiffusionInstructPix2PixPipeline (components only are used)
    folder: Path
    kind: str
    device: str
    dtype: object                 # torch.dtype
    circular_convs: int           # Conv2d switched to circular padding (0 for print)
    empty_embeds: object          # (1, L, D) text embedding of the empty prompt
    lock: threading.Lock


def _is_stochastic(scheduler) -> bool:
    if type(scheduler).__name__ in _STOCHASTIC_SCHEDULERS:
        return True
    return "sde" in str(getattr(scheduler.config, "algorithm_type", "") or "")


def _prepare_image(crop: np.ndarray):
    """HxWx3 (or HxW / HxWx4) float [0, 1] -> (1, 3, 256, 256) float32 tensor in [-1, 1], as released."""
    import torch
    from PIL import Image

    a = np.asarray(crop)
    if a.ndim == 2:
        a = np.repeat(a[:, :, None], 3, axis=2)
    if a.ndim != 3 or a.shape[2] not in (3, 4) or a.shape[0] < 1 or a.shape[1] < 1:
        raise ExtractionError(f"the crop must be an HxWx3 image, got shape {a.shape}")
    a = a[:, :, :3].astype(np.float32)
    if not np.isfinite(a).all():
        raise ExtractionError("the crop contains NaN or infinite values")
    u8 = np.clip(np.rint(a * 255.0), 0, 255).astype(np.uint8)
    img = Image.fromarray(u8, "RGB")
    if img.size != (SIZE, SIZE):
        img = img.resize((SIZE, SIZE), Image.Resampling.BICUBIC)
    x = np.asarray(img, np.float32) / 255.0 * 2.0 - 1.0
    return torch.from_numpy(np.ascontiguousarray(x.transpose(2, 0, 1)))[None]


class OfficialBackend:
    """FlattenBackend running the released FabricDiffusion texture / print pipelines."""

    name = "official"

    def __init__(self, checkpoint=None, device: str = "auto", *, text_guidance: float = RELEASED_TEXT_GUIDANCE,
                 three_way_batch: bool = False, fix_downsample_pad: bool = False):
        self.checkpoint = checkpoint
        self.device = device
        self.text_guidance = float(text_guidance)
        self.three_way_batch = bool(three_way_batch)
        self.fix_downsample_pad = bool(fix_downsample_pad)
        self._cache: dict = {}
        self._cache_lock = threading.Lock()

    # -- loading -----------------------------------------------------------------------------------

    def folder_for(self, kind: str) -> Path:
        return find_pipeline_folder(self.checkpoint, kind)

    def load(self, kind: str) -> LoadedModel:
        """The pipeline for ``kind``, loaded once per (folder, kind, device) and cached in this object."""
        folder = self.folder_for(kind)
        device = resolve_device(self.device)
        key = (str(folder.resolve()), kind, device)
        with self._cache_lock:
            hit = self._cache.get(key)
            if hit is None:
                hit = self._load(folder, kind, device)
                self._cache[key] = hit
            return hit

    def _load(self, folder: Path, kind: str, device: str) -> LoadedModel:
        variant = check_pipeline_folder(folder)
        import torch
        from diffusers import StableDiffusionInstructPix2PixPipeline

        from ..circular_padding import make_conv2d_circular

        dtype = torch.float16 if device.startswith("cuda") else torch.float32
        try:
            pipe = StableDiffusionInstructPix2PixPipeline.from_pretrained(
                str(folder), dtype=dtype, variant=variant, local_files_only=True, use_safetensors=True,
                safety_checker=None, feature_extractor=None, requires_safety_checker=False)
        except Exception as e:        # diffusers / transformers / safetensors raise many kinds
            raise ExtractionError(f"could not load the {kind} model from '{folder}': {type(e).__name__}: {e}. "
                                  f"Expected {_LAYOUT}.") from e
        in_ch = int(pipe.unet.config.in_channels)
        lat_ch = int(pipe.vae.config.latent_channels)
        if in_ch != 2 * lat_ch:
            raise ExtractionError(f"'{folder}' is not an image-conditioned (InstructPix2Pix-style) model: its UNet "
                                  f"takes {in_ch} input channels, expected {2 * lat_ch} (noisy latent + crop latent)")
        pipe.set_progress_bar_config(disable=True)
        pipe = pipe.to(device)
        for m in (pipe.unet, pipe.vae, pipe.text_encoder):
            m.eval()
            m.requires_grad_(False)
        circular = 0
        if kind == "texture":
            circular = (make_conv2d_circular(pipe.unet, fix_downsample_pad=self.fix_downsample_pad)
                        + make_conv2d_circular(pipe.vae, fix_downsample_pad=self.fix_downsample_pad))
        with torch.inference_mode():
            empty = self._encode_empty_prompt(pipe, device)
        return LoadedModel(pipe=pipe, folder=folder, kind=kind, device=device, dtype=dtype,
                           circular_convs=circular, empty_embeds=empty, lock=threading.Lock())

    @staticmethod
    def _encode_empty_prompt(pipe, device):
        tok = pipe.tokenizer
        ids = tok([""], padding="max_length", max_length=tok.model_max_length, truncation=True,
                  return_tensors="pt")
        mask = None
        if getattr(pipe.text_encoder.config, "use_attention_mask", False):
            mask = ids.attention_mask.to(device)
        embeds = pipe.text_encoder(ids.input_ids.to(device), attention_mask=mask)[0]
        return embeds.to(dtype=pipe.text_encoder.dtype, device=device)

    # -- FlattenBackend ------------------------------------------------------------------------------

    def flatten(self, crop: np.ndarray, *, kind: str, samples: int, seed: int, steps: int, guidance: float,
                progress: ProgressFn = no_progress, cancel: Optional[CancelToken] = None
                ) -> tuple[list[np.ndarray], dict]:
        cancel = cancel or CancelToken()
        progress = progress or no_progress
        samples, steps, guidance = int(samples), int(steps), float(guidance)
        if samples < 1 or steps < 1 or not np.isfinite(guidance) or guidance < 0:
            raise ExtractionError(f"bad sampling settings: samples={samples}, steps={steps}, guidance={guidance}")
        image = _prepare_image(crop)
        cancel.raise_if_cancelled()
        model = self.load(kind)
        cancel.raise_if_cancelled()
        images, info = self.sample(model, image, samples=samples, seed=int(seed), steps=steps,
                                   guidance=guidance, progress=progress, cancel=cancel)
        from ..tileability import wrap_seam_ratio

        out = [np.ascontiguousarray(im.transpose(1, 2, 0), dtype=np.float32) for im in images]
        details = {
            # The model gives no calibrated score of its own; its seam ratio is below for a caller to judge.
            "confidence": None,
            "model": str(model.folder),
            "device": model.device,
            "dtype": str(model.dtype).replace("torch.", ""),
            "size": SIZE,
            "circular_convs": model.circular_convs,
            "seam_ratio": [wrap_seam_ratio(o) for o in out],
            **info,
        }
        return out, details

    # -- sampling ----------------------------------------------------------------------------------

    def sample(self, model: LoadedModel, image, *, samples: int, seed: int, steps: int, guidance: float,
               progress: ProgressFn = no_progress, cancel: Optional[CancelToken] = None, init_noise=None):
        """Run the recipe on a prepared (1, 3, 256, 256) image in [-1, 1]. Returns (S, 3, H, W) float32 numpy
        in [0, 1] and a dict of what was done. ``init_noise`` (1 or S, C, h, w) replaces the initial noise draw
        (the eps of add_noise, or the pure noise for prints): the tests use it to check shift equivariance."""
        import torch

        cancel = cancel or CancelToken()
        with model.lock, torch.inference_mode():
            return self._sample(model, image, samples, seed, steps, guidance, progress, cancel, init_noise)

    def _sample(self, model, image, samples, seed, steps, guidance, progress, cancel, init_noise):
        import torch

        pipe, device, dtype = model.pipe, model.device, model.dtype
        unet, vae = pipe.unet, pipe.vae
        generator = torch.Generator("cpu").manual_seed(seed)

        # 1. Encode the (empty) prompt: computed once at load time.
        text_g, image_g = self.text_guidance, guidance
        do_cfg = text_g > 1.0 and image_g >= 1.0           # the InstructPix2Pix pipeline's switch
        rows = (3 if self.three_way_batch else 2) if do_cfg else 1
        embeds = model.empty_embeds.expand(rows * samples, -1, -1)

        # 2. Prepare the image latents: the posterior's mode, unscaled (as InstructPix2Pix).
        z = vae.encode(image.to(device=device, dtype=dtype)).latent_dist.mode()        # (1, C, h, w)
        cond = z.expand(samples, -1, -1, -1)
        if rows == 3:
            image_latents = torch.cat([cond, cond, torch.zeros_like(cond)])
        elif rows == 2:
            image_latents = torch.cat([cond, torch.zeros_like(cond)])
        else:
            image_latents = cond

        # 3. Prepare the timesteps, on a fresh scheduler (schedulers keep a step index).
        scheduler = type(pipe.scheduler).from_config(pipe.scheduler.config)
        scheduler.set_timesteps(steps, device=device)
        timesteps = scheduler.timesteps
        stochastic = _is_stochastic(scheduler)

        # 4. Initial latents.
        shape = tuple(z.shape[1:])
        if init_noise is not None:
            noise = torch.as_tensor(init_noise, dtype=torch.float32).cpu()
        elif model.kind == "texture" and stochastic:
            noise = torch.randn((1,) + shape, generator=generator, dtype=torch.float32)   # shared, as released
        else:
            noise = torch.randn((samples,) + shape, generator=generator, dtype=torch.float32)
        noise = noise.to(device).expand(samples, -1, -1, -1)
        if model.kind == "texture":
            zf = z.float()
            mean = zf.mean(dim=(1, 2, 3), keepdim=True)
            std = zf.std(dim=(1, 2, 3), keepdim=True).clamp_min(1e-6)
            z_std = ((zf - mean) / std).expand(samples, -1, -1, -1)
            latents = scheduler.add_noise(z_std, noise, timesteps[:1].expand(samples))
            init = "latent-inversion"
        else:
            latents = noise * scheduler.init_noise_sigma
            init = "noise"
        latents = latents.to(dtype)
        shared = init_noise is None and model.kind == "texture" and stochastic

        step_kwargs = {}
        step_params = inspect.signature(scheduler.step).parameters
        if "generator" in step_params:
            step_kwargs["generator"] = generator
        if "eta" in step_params:
            step_kwargs["eta"] = 0.0

        # 5. Denoising loop with the InstructPix2Pix guidance.
        total = len(timesteps)
        progress("flatten", 0, total)
        for i, t in enumerate(timesteps):
            cancel.raise_if_cancelled()
            x = torch.cat([latents] * rows) if rows > 1 else latents
            x = scheduler.scale_model_input(x, t)
            x = torch.cat([x, image_latents], dim=1)
            eps = unet(x, t, encoder_hidden_states=embeds, return_dict=False)[0]
            if rows == 3:
                e_text, e_image, e_uncond = eps.chunk(3)
                eps = e_uncond + text_g * (e_text - e_image) + image_g * (e_image - e_uncond)
            elif rows == 2:
                e_image, e_uncond = eps.chunk(2)        # e_text == e_image exactly: empty prompt in both
                eps = e_uncond + image_g * (e_image - e_uncond)
            latents = scheduler.step(eps, t, latents, return_dict=False, **step_kwargs)[0]
            progress("flatten", i + 1, total)

        # 6. Decode, one sample at a time so a cancel is noticed between them.
        out = []
        for s in range(samples):
            cancel.raise_if_cancelled()
            img = vae.decode(latents[s:s + 1] / vae.config.scaling_factor, return_dict=False)[0]
            out.append((img.float() / 2 + 0.5).clamp(0, 1).cpu().numpy()[0])
        info = {
            "scheduler": type(scheduler).__name__,
            "steps": total,
            "image_guidance": image_g,
            "text_guidance": text_g,
            "guidance_rows": rows,
            "init": init,
            "init_noise": "shared" if shared else "per-sample",
            "seed": seed,
        }
        return np.stack(out).astype(np.float32), info


__all__ = ["OfficialBackend", "LoadedModel", "find_pipeline_folder", "check_pipeline_folder", "resolve_device",
           "KIND_FOLDERS", "SIZE", "Cancelled"]
