"""`fabricdiffusion train texture|print|pbr|delight --data DIR --out RUN [--resume]`.

One loop for the four models. Seeds everything from (seed, step, rank), so the data order, the noise and
the condition dropout of step s are the same whether a run went straight through or was resumed at s;
checkpoints are written atomically (temporary file, then rename) and never pickled (checkpoint.py). Runs on CPU or a GPU unchanged (bf16
autocast where the hardware has it natively, fp32 elsewhere: precision.py), and scales out with torchrun
(DistributedDataParallel; gloo on CPU, NCCL on GPU): each process takes its share of every global batch.

The run folder holds config.json, log.jsonl (loss, learning rate, images/s), samples/step_NNNNNN.png,
checkpoint.safetensors (model, EMA, optimiser, step) and, at every checkpoint, model.safetensors (EMA weights) with
model_card.json (data, steps, wall time, hardware, sha256).
"""

from __future__ import annotations

import json
import math
import os
import platform
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from common.atomic_files import atomic_path, write_text_atomic

from ..tileability import align_cyclic
from .data_stream import PairStream
from .delight_net import DelightConfig, DelightNet, delight_loss
from .denoiser import ConditionalDenoiser, DenoiserConfig, encode, make_scheduler, parameter_count
from .pbr_net import PBRConfig, PBREstimator
from .precision import bf16_is_native
from .residual_shift import ResidualShiftSchedule
from .checkpoint import CHECKPOINT_NAME, LEGACY_CHECKPOINT_NAME, load_checkpoint, save_checkpoint
from .weights import (RUN_CARD, RUN_WEIGHTS, export_weights, load_model, load_state_dict, read_card, sha256,
                      weights_path)

KINDS = ("texture", "print", "pbr", "delight")
DELIGHT_WINDOW = 128                 # delighting trains on random windows of the crops (fully convolutional)
NEW_HEADS = ("gain.",)               # modules a fine-tune (--init-from) may add or replace, zero-initialised


@dataclass
class TrainConfig:
    kind: str = "texture"
    steps: int = 3000
    batch_size: int = 32
    lr: float = 2e-4
    warmup_steps: int = 100
    weight_decay: float = 0.0
    ema_decay: float = 0.999
    grad_clip: float = 1.0
    seed: int = 0
    bf16: bool = True                 # autocast where the hardware has bf16 natively (precision.py)
    log_every: int = 10
    checkpoint_every: int = 100
    sample_every: int = 250
    sample_guidance: float = 1.5      # the sample sheets' image guidance (1.5: the released recipe; 1: off)
    max_minutes: float | None = None  # stop (and checkpoint) after this much wall time
    threads: int | None = None        # torch CPU threads (default: all cores / processes)
    init_from: str | None = None      # start from another run's EMA weights of the same shapes (fine-tuning)
    # Texture targets rolled (wrap-around) to the phase that best matches the crop: a tile has no origin,
    # and x0 starts where the material does while the crop starts anywhere, so unaligned targets teach a
    # pixel-wise loss to blur toward the mean colour (the only estimate that is right at every phase).
    # Print targets warped into the crop's frame (print_in_crop_frame), for the same reason.
    align_targets: bool = False
    base_cache_on_disk: bool = True   # analytic bases kept beside the shards for the next run (BaseCache)
    # The PBR estimator's normal loss: 'angle_tilt' (the mean angle between estimate and truth plus, on targets
    # with relief, TILT_WEIGHT x (1 - the tilt-field correlation), the two figures the normals are scored by) or
    # 'mse' (MSE plus half the L1 of the encoded maps, like the other maps; a flat map minimises it).
    normal_loss: str = "angle_tilt"
    model: dict = field(default_factory=dict)   # overrides of DenoiserConfig / PBRConfig


def model_config(cfg: TrainConfig):
    if cfg.kind == "pbr":
        return PBRConfig.from_dict(cfg.model)
    if cfg.kind == "delight":
        return DelightConfig.from_dict(cfg.model)
    return DenoiserConfig.from_dict({"kind": cfg.kind, **cfg.model})


def build_model(cfg: TrainConfig):
    mc = model_config(cfg)
    if cfg.kind == "delight":
        return DelightNet(mc), mc
    return (PBREstimator(mc) if cfg.kind == "pbr" else ConditionalDenoiser(mc)), mc


# ---- batches -------------------------------------------------------------------------------------------

def _flip_maps(unit: dict, flip_x: bool, flip_y: bool) -> dict:
    """Mirror every image of a unit; a mirrored normal map's x (or y) component changes sign."""
    out = {}
    for k, v in unit.items():
        if not isinstance(v, np.ndarray):
            continue
        a = v[:, ::-1] if flip_x else v
        a = a[::-1] if flip_y else a
        if k in ("normal", "base_normal"):
            a = a.copy()
            if flip_x:
                a[:, :, 0] = 1 - a[:, :, 0]
            if flip_y:
                a[:, :, 1] = 1 - a[:, :, 1]
        out[k] = np.ascontiguousarray(a)
    return out


def _tensor(images: list[np.ndarray]) -> torch.Tensor:
    a = np.stack([im if im.ndim == 3 else im[:, :, None] for im in images]).astype(np.float32)
    return torch.from_numpy(a.transpose(0, 3, 1, 2))


def print_target(unit: dict, align_targets: bool = False) -> np.ndarray:
    """A print pair's training target (and what its sample sheet shows): the print on black, in the crop's
    frame with --align-targets."""
    if not align_targets:
        return unit["print_on_black"]
    from ..print_registration import print_in_crop_frame
    return print_in_crop_frame(unit["print_on_black"], unit["meta"], unit["x"].shape[:2])


def make_batch(kind: str, units: list[dict], rng: np.random.Generator,
               align_targets: bool = False, base_cache=None) -> dict[str, torch.Tensor]:
    """base_cache: an analytic_base.BaseCache for residual-on-analytic models; the base is computed on the
    unflipped crop and flipped with it, and aligned texture targets follow the base's phase."""
    if kind == "delight":
        return delight_batch(units, rng)
    if kind == "pbr" and base_cache is not None:
        units = [{**u, "base_normal": base_cache(u["key"], u["x0"])} for u in units]
        base_cache = None
    if base_cache is not None:
        units = [{**u, "base": base_cache(u["key"], u["x"])} for u in units]
    if kind == "print" and align_targets:
        units = [{**u, "print_on_black": print_target(u, align_targets)} for u in units]
    flipped = [_flip_maps(u, bool(rng.random() < 0.5), bool(rng.random() < 0.5)) for u in units]
    extra = {"base": _tensor([u["base"] for u in flipped])} if base_cache is not None else {}
    if kind == "texture":
        phase = "base" if base_cache is not None else "x"
        targets = [align_cyclic(u["x0"], u[phase]) if align_targets else u["x0"] for u in flipped]
        return {"x": _tensor([u["x"] for u in flipped]), "target": _tensor(targets), **extra}
    if kind == "print":
        return {"x": _tensor([u["x"] for u in flipped]), "target": _tensor([u["print_on_black"] for u in flipped]),
                **extra}
    has_base = bool(flipped) and "base_normal" in flipped[0]
    extra = {"base_normal": _tensor([u["base_normal"] for u in flipped])} if has_base else {}
    return {"texture": _tensor([u["x0"] for u in flipped]), **extra,
            **{m: _tensor([u[m] for u in flipped]) for m in ("albedo", "normal", "roughness", "metallic")}}


class AnalyticNormals:
    """The analytic normal map of each PBR target's texture (PBRConfig.normal_base='analytic'), made once per
    target and kept in memory at half precision (a 256² map is 0.4 MB); called as BaseCache is, (key, x0)."""

    def __init__(self):
        self._maps: dict[str, np.ndarray] = {}

    def __call__(self, key: str, texture: np.ndarray) -> np.ndarray:
        if key not in self._maps:
            from ..pbr_analytic import estimate_pbr
            self._maps[key] = estimate_pbr(texture).normal.astype(np.float16)
        return self._maps[key].astype(np.float32)


def delight_batch(units: list[dict], rng: np.random.Generator, window: int = DELIGHT_WINDOW) -> dict:
    """Crops and their albedo passes, the same random window of each, mirrored at random."""
    crops, albedos = [], []
    for u in units:
        if "crop_albedo" not in u:
            raise ValueError("delighting trains on pairs with an albedo pass: build the data with "
                             "`fabricdiffusion synth --passes albedo`")
        x, a = u["x"], u["crop_albedo"]
        h, w = x.shape[:2]
        size = min(window, h, w)
        y0, x0 = int(rng.integers(h - size + 1)), int(rng.integers(w - size + 1))
        flipped = _flip_maps({"x": x[y0:y0 + size, x0:x0 + size], "a": a[y0:y0 + size, x0:x0 + size]},
                             bool(rng.random() < 0.5), bool(rng.random() < 0.5))
        crops.append(flipped["x"])
        albedos.append(flipped["a"])
    return {"x": _tensor(crops), "albedo": _tensor(albedos)}


# ---- losses --------------------------------------------------------------------------------------------

def diffusion_loss(model, scheduler, batch, generator, condition_dropout: float, autocast: bool):
    """MSE of the z0 estimate at a uniform timestep; the condition is zeroed for a `condition_dropout` share
    of the batch (classifier-free guidance)."""
    core = model.module if hasattr(model, "module") else model
    patch = core.config.patch
    c = core.condition(encode(batch["x"], patch), encode(batch["base"], patch) if "base" in batch else None)
    z0 = core.training_target(batch["target"], c)
    b = z0.shape[0]
    if isinstance(scheduler, ResidualShiftSchedule):
        return residual_shift_loss(model, scheduler, z0, c, generator, condition_dropout, autocast)
    # Drawn on the CPU from the step's generator (the same on any device), then moved to the data's device.
    t = torch.randint(0, scheduler.config.num_train_timesteps, (b,), generator=generator).to(z0.device)
    noise = torch.randn(z0.shape, generator=generator).to(z0.device)
    keep = (torch.rand(b, generator=generator) >= condition_dropout).float().view(b, 1, 1, 1).to(z0.device)
    zt = scheduler.add_noise(z0, noise, t)
    with torch.autocast("cpu" if not z0.is_cuda else "cuda", dtype=torch.bfloat16, enabled=autocast):
        pred = model(zt, t, c * keep, base_from=c)
    return F.mse_loss(pred.float(), z0)


def parameter_groups(model) -> list[dict]:
    """The model's parameters, those named in its LR_SCALES (prefix → multiple of the base learning rate)
    in groups of their own."""
    scales = getattr(model, "LR_SCALES", {})
    groups: dict[float, list] = {}
    for name, param in model.named_parameters():
        scale = next((v for k, v in scales.items() if name.startswith(k)), 1.0)
        groups.setdefault(scale, []).append(param)
    return [{"params": params, "lr_scale": scale} for scale, params in groups.items()]


def residual_shift_loss(model, schedule, z0, c, generator, condition_dropout: float, autocast: bool):
    """MSE of the z0 estimate at a uniform step of the residual-shift process (residual_shift.py)."""
    b = z0.shape[0]
    t = torch.randint(0, schedule.steps, (b,), generator=generator)
    noise = torch.randn(z0.shape, generator=generator).to(z0.device)
    keep = (torch.rand(b, generator=generator) >= condition_dropout).float().view(b, 1, 1, 1).to(z0.device)
    core = model.module if hasattr(model, "module") else model
    with torch.no_grad():
        base = core.base(c)
    zin, embed = schedule.model_input(schedule.add_noise(z0, base, noise, t), t)
    with torch.autocast("cpu" if not z0.is_cuda else "cuda", dtype=torch.bfloat16, enabled=autocast):
        pred = model(zin, embed, c * keep, base_from=c)
    return F.mse_loss(pred.float(), z0)


# normal_loss='angle_tilt', on the targets with relief (tilt field RMS, mean removed, at least RELIEF_RMS): beside
# the angle in radians, TILT_WEIGHT x (1 - the tilt fields' correlation) and SCALE_WEIGHT x the squared log of
# their RMS ratio. Without the scale term the mean angle is least for a relief shrunk toward flat wherever the
# network is unsure of it: the RMS tilt of the dev set's quilted check and pile fell to 0.1x the truth's.
TILT_WEIGHT = 0.2
SCALE_WEIGHT = 0.25
RELIEF_RMS = 0.02


def pbr_loss(model, batch, autocast: bool, normal_loss: str = "angle_tilt"):
    """MSE (what the paper's table reports) plus L1 per map, equal weights; the normal map by normal_loss
    (TrainConfig)."""
    with torch.autocast("cpu" if not batch["texture"].is_cuda else "cuda", dtype=torch.bfloat16, enabled=autocast):
        out = model(batch["texture"], batch.get("base_normal"))
    loss = 0.0
    for m in ("albedo", "normal", "roughness", "metallic"):
        p = out[m].float()
        if m == "normal" and normal_loss == "angle_tilt":
            loss = loss + normal_angle_tilt_loss(p, batch[m])
        elif m == "normal" and normal_loss != "mse":
            raise ValueError(f"normal_loss must be 'angle_tilt' or 'mse', not '{normal_loss}'")
        else:
            loss = loss + F.mse_loss(p, batch[m]) + 0.5 * F.l1_loss(p, batch[m])
    return loss


def normal_angle_tilt_loss(estimate: torch.Tensor, truth: torch.Tensor) -> torch.Tensor:
    """Mean angle (radians) between two encoded normal maps (B, 3, H, W), plus, over the targets with relief,
    TILT_WEIGHT x (1 - the correlation of their tilt fields) and SCALE_WEIGHT x log²(RMS tilt ratio): the
    figures evaluation.metrics.normal_scores reports, so that a flat map (correlation 0, ratio 0) does not win
    as it wins MSE."""
    e, t = estimate * 2 - 1, truth * 2 - 1
    e = e / e.norm(dim=1, keepdim=True).clamp_min(1e-6)
    t = t / t.norm(dim=1, keepdim=True).clamp_min(1e-6)
    cross = torch.linalg.cross(e, t, dim=1)
    angle = torch.atan2((cross * cross).sum(dim=1).add(1e-8).sqrt(), (e * t).sum(dim=1)).mean()
    te = e[:, 0:2] - e[:, 0:2].mean(dim=(2, 3), keepdim=True)
    tt = t[:, 0:2] - t[:, 0:2].mean(dim=(2, 3), keepdim=True)
    ne, nt = (te * te).sum(dim=(1, 2, 3)), (tt * tt).sum(dim=(1, 2, 3))
    corr = (te * tt).sum(dim=(1, 2, 3)) / (ne * nt).add(1e-12).sqrt()
    relief = (nt / tt[0].numel() > RELIEF_RMS ** 2).float()
    log_ratio = 0.5 * (torch.log(ne + 1e-8) - torch.log(nt + 1e-8))
    per_target = TILT_WEIGHT * (1 - corr) + SCALE_WEIGHT * log_ratio ** 2
    return angle + (per_target * relief).sum() / relief.sum().clamp_min(1.0)


# ---- checkpoints ---------------------------------------------------------------------------------------

def ship(run: str | Path, models_dir: str | Path, name: str, metrics: dict | list | None = None,
         data_licence: str | None = None) -> Path:
    """Copy a run's EMA weights into the product's models folder as fp16 safetensors (half the bytes; the
    loader computes in fp32) with its model card, the new file's sha256 and any evaluation metrics."""
    from safetensors.torch import save_file
    run, models_dir = Path(run), Path(models_dir)
    card_path = run / RUN_CARD
    card = read_card(card_path)
    source = weights_path(card_path, card, RUN_WEIGHTS)
    if sha256(source) != card.get("sha256"):
        raise ValueError(f"{run}: weights do not match their model card")
    weights = load_state_dict(source)
    models_dir.mkdir(parents=True, exist_ok=True)
    path = models_dir / f"{name}.safetensors"
    with atomic_path(path) as tmp:
        save_file({k: v.half() if v.is_floating_point() else v for k, v in weights.items()}, str(tmp))
    card = {**card, "weights": path.name, "sha256": sha256(path), "bytes": path.stat().st_size,
            "stored_dtype": "float16", "run": str(run)}
    from ..synth.shards import read_index
    index = read_index(card["data"]) if Path(card["data"]).is_dir() else None
    if index:                          # what the data was: enough to rebuild it with `fabricdiffusion synth`
        card["data_built_with"] = {"kind": index["kind"], "split": index["split"], "seed": index["seed"],
                                   "pairs": sum(s["pairs"] for s in index["shards"].values()),
                                   "splits_file": "inference/synth/splits.json"}
    lineage = _lineage(run)
    if len(lineage) > 1:               # fine-tuned: what every run before it cost
        card["lineage"] = lineage
        card["total_steps"] = sum(r["steps"] for r in lineage)
        card["total_wall_time_s"] = round(sum(r["wall_time_s"] for r in lineage), 1)
    if metrics:
        card["metrics"] = metrics
    if data_licence:
        card["training_data_licence"] = data_licence
    write_text_atomic(models_dir / f"{name}.json", json.dumps(card, indent=1))
    return path


def _source_model(weights: Path) -> dict:
    """The model config on the card beside a weights file (a run's model_card.json, or a shipped NAME.json)."""
    for card in (weights.with_suffix(".json"), weights.parent / RUN_CARD):
        if card.is_file():
            return dict(read_card(card).get("model") or {})
    return {}


def _lineage(run: Path) -> list[dict]:
    """The run and the runs it was fine-tuned from (--init-from), newest first, as far as their cards say."""
    chain, seen = [], set()
    while run is not None and (run / "model_card.json").is_file() and str(run.resolve()) not in seen:
        seen.add(str(run.resolve()))
        card = json.loads((run / "model_card.json").read_text())
        chain.append({"run": str(run), "steps": int(card.get("steps", 0)),
                      "wall_time_s": float(card.get("wall_time_s", 0.0)), "hardware": card.get("hardware"),
                      "model": card.get("model")})
        source = (card.get("train") or {}).get("init_from")
        run = Path(source) if source else None
        if run is not None and run.suffix == ".safetensors":
            shipped = run.with_suffix(".json")          # shipped weights: their card holds their lineage
            if shipped.is_file() and not (run.parent / "model_card.json").is_file():
                return chain + list(json.loads(shipped.read_text()).get("lineage") or [])
            run = run.parent
    return chain


def hardware() -> str:
    if torch.cuda.is_available():
        return torch.cuda.get_device_name(0)
    name = platform.processor() or platform.machine()
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                name = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{name}, {os.cpu_count()} cores, torch {torch.__version__}"


# ---- the loop ------------------------------------------------------------------------------------------

def train(cfg: TrainConfig, data: str | Path, out: str | Path, resume: bool = False,
          print_fn=print, stop_at: int | None = None) -> dict:
    """stop_at: checkpoint and return at that step (the schedule still runs to cfg.steps), as a kill
    would, so a later --resume continues exactly."""
    if cfg.kind not in KINDS:
        raise ValueError(f"unknown model kind '{cfg.kind}' (choose from {', '.join(KINDS)})")
    rank, world = int(os.environ.get("RANK", 0)), int(os.environ.get("WORLD_SIZE", 1))
    distributed = world > 1
    device = torch.device(f"cuda:{int(os.environ.get('LOCAL_RANK', 0))}" if torch.cuda.is_available() else "cpu")
    if distributed:
        import torch.distributed as dist
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo")
    if device.type == "cpu":
        torch.set_num_threads(cfg.threads or max(1, (os.cpu_count() or 2) // world))
    autocast = cfg.bf16 and bf16_is_native(device)     # emulated bf16 is slower than fp32

    run = Path(out)
    run.mkdir(parents=True, exist_ok=True)
    (run / "samples").mkdir(exist_ok=True)
    checkpoint_path = run / CHECKPOINT_NAME
    if (run / LEGACY_CHECKPOINT_NAME).exists():
        raise ValueError(f"{run} holds {LEGACY_CHECKPOINT_NAME}, a pickle checkpoint, which is never loaded (a "
                         f"pickle can run code); start a new run, with --init-from {run / RUN_WEIGHTS} to keep "
                         f"its weights")
    if checkpoint_path.exists() and not resume:
        raise ValueError(f"{run} already holds a run; pass --resume to continue it, or use another folder")

    torch.manual_seed(cfg.seed)                          # identical initial weights on every rank
    model, mc = build_model(cfg)
    model.to(device)
    if cfg.init_from and not (resume and checkpoint_path.exists()):
        source = Path(cfg.init_from)
        source = source / RUN_WEIGHTS if source.is_dir() else source
        if source.suffix != ".safetensors":
            raise ValueError(f"--init-from {source}: weights are read from .safetensors files only")
        missing, unexpected = model.load_state_dict({k: v.float() for k, v in load_state_dict(source).items()},
                                                    strict=False)
        # A fine-tune may add or replace zero-initialised heads (PBRConfig.albedo_gain); all else must match.
        missing = [k for k in missing if not k.startswith(NEW_HEADS)]
        unexpected = [k for k in unexpected if not k.startswith(NEW_HEADS)]
        if missing or unexpected:
            raise ValueError(f"{source}: its weights do not fit this model (missing {missing[:4]}, "
                             f"unexpected {unexpected[:4]})")
        if cfg.kind == "pbr" and _source_model(source).get("normal_base", "none") != mc.normal_base:
            model.zero_normal_head()          # its normal outputs meant another thing
    ema = {k: v.detach().clone() for k, v in model.state_dict().items()}
    optimizer = torch.optim.AdamW(parameter_groups(model), lr=cfg.lr, weight_decay=cfg.weight_decay)
    start_step, elapsed_before = 0, 0.0
    if resume and checkpoint_path.exists():
        state = load_checkpoint(checkpoint_path, device)
        state = {**state, **state["meta"]}
        may_change = ("steps", "max_minutes", "log_every", "checkpoint_every", "sample_every", "sample_guidance",
                      "threads", "base_cache_on_disk")
        saved = {k: v for k, v in state["config"].items() if k not in may_change}
        now = {k: v for k, v in asdict(cfg).items() if k not in may_change}
        if saved != now:
            changed = sorted(k for k in now if saved.get(k) != now[k])
            raise ValueError(f"{run} was trained with a different configuration ({', '.join(changed)}); "
                             f"resume with the same one")
        model.load_state_dict(state["model"])
        ema = {k: v.to(device) for k, v in state["ema"].items()}
        optimizer.load_state_dict(state["optimizer"])
        start_step, elapsed_before = int(state["step"]), float(state["elapsed_s"])
    if rank == 0:
        write_text_atomic(run / "config.json", json.dumps({"train": asdict(cfg), "model": mc.to_dict(),
                                                      "data": str(data)}, indent=1))
    net = model
    if distributed:
        from torch.nn.parallel import DistributedDataParallel
        net = DistributedDataParallel(model)

    unit = "target" if cfg.kind == "pbr" else "pair"
    stream = PairStream(data, seed=cfg.seed, unit=unit, rank=rank, world=world)
    expected = {"texture": "texture", "print": "print", "pbr": "texture", "delight": "texture"}[cfg.kind]
    if stream.kind != expected:
        raise ValueError(f"{data} holds {stream.kind} pairs; the {cfg.kind} model trains on {expected} pairs")
    scheduler = make_scheduler(mc) if cfg.kind in ("texture", "print") else None
    base_cache = None
    if cfg.kind == "pbr" and mc.normal_base == "analytic":
        base_cache = AnalyticNormals()
    if cfg.kind in ("texture", "print") and mc.residual == "analytic":
        from .analytic_base import BaseCache, cache_folder
        folder = cache_folder(data, cfg.kind, mc.image_size, mc.base_extent) if cfg.base_cache_on_disk else None
        base_cache = BaseCache(cfg.kind, mc.image_size, mc.base_extent, folder,
                               print_fn=print_fn if rank == 0 else (lambda m: None))
    preview = _preview_units(data, cfg.kind)
    params = parameter_count(model)
    if rank == 0 and start_step == 0:
        print_fn(f"{cfg.kind} model: {params / 1e6:.2f} M parameters; {stream.epoch_length} {unit}s per epoch; "
                 f"{world} process(es) on {device}")

    t_start = time.perf_counter()
    step = start_step
    last_log_t, last_log_step = time.perf_counter(), start_step
    log = open(run / "log.jsonl", "a") if rank == 0 else None
    loss_sum, loss_n = 0.0, 0
    done = start_step

    def save(step_now: int) -> None:
        if rank != 0:
            return
        elapsed = elapsed_before + time.perf_counter() - t_start
        save_checkpoint(checkpoint_path, model=model.state_dict(), ema=ema, optimizer=optimizer.state_dict(),
                        meta={"step": step_now, "elapsed_s": elapsed, "config": asdict(cfg)})
        export_weights(ema, run, {"kind": cfg.kind, "model": mc.to_dict(), "steps": step_now,
                                  "batch_size": cfg.batch_size, "data": str(data),
                                  "data_units": stream.epoch_length, "wall_time_s": round(elapsed, 1),
                                  "hardware": hardware(), "processes": world, "parameters": params,
                                  "precision": "bf16 autocast" if autocast else "fp32",
                                  "train": asdict(cfg)})

    try:
        for step, units in stream.batches(cfg.batch_size, start_step):
            if step >= cfg.steps or (stop_at is not None and step >= stop_at):
                break
            if cfg.max_minutes is not None and (time.perf_counter() - t_start) / 60 > cfg.max_minutes:
                break
            rng = np.random.default_rng([cfg.seed, step, rank])
            generator = torch.Generator().manual_seed(int(rng.integers(2 ** 62)))
            batch = {k: v.to(device) for k, v in make_batch(cfg.kind, units, rng, cfg.align_targets,
                                                            base_cache).items()}
            lr = cfg.lr * min(1.0, (step + 1) / max(1, cfg.warmup_steps))
            lr *= 0.5 * (1 + math.cos(math.pi * min(1.0, step / max(1, cfg.steps))))   # cosine decay
            lr = max(lr, cfg.lr * 0.05)
            for g in optimizer.param_groups:
                g["lr"] = lr * g.get("lr_scale", 1.0)
            if cfg.kind == "pbr":
                loss = pbr_loss(net, batch, autocast, cfg.normal_loss)
            elif cfg.kind == "delight":
                loss = delight_loss(net, batch["x"], batch["albedo"])
            else:
                loss = diffusion_loss(net, scheduler, batch, generator, mc.condition_dropout, autocast)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
            optimizer.step()
            decay = min(cfg.ema_decay, (1 + step) / (10 + step))
            with torch.no_grad():
                for k, v in model.state_dict().items():
                    if v.dtype.is_floating_point:
                        ema[k].mul_(decay).add_(v.detach(), alpha=1 - decay)
                    else:
                        ema[k].copy_(v)
            loss_sum += float(loss.detach())
            loss_n += 1
            done = step + 1
            if rank == 0 and done % cfg.log_every == 0:
                now = time.perf_counter()
                rate = (done - last_log_step) * cfg.batch_size / max(now - last_log_t, 1e-9)
                record = {"step": done, "loss": loss_sum / loss_n, "lr": lr, "images_per_s": round(rate, 2),
                          "elapsed_s": round(elapsed_before + now - t_start, 1)}
                log.write(json.dumps(record) + "\n")
                log.flush()
                print_fn(f"step {done}/{cfg.steps}  loss {record['loss']:.4f}  lr {lr:.2e}  {rate:.1f} img/s")
                last_log_t, last_log_step = now, done
                loss_sum, loss_n = 0.0, 0
            if done % cfg.checkpoint_every == 0:
                save(done)
            if rank == 0 and cfg.sample_every and done % cfg.sample_every == 0:
                write_sample_sheet(cfg.kind, mc, ema, preview, run / "samples" / f"step_{done:06d}.png", device,
                                   cfg.align_targets, cfg.sample_guidance)
    finally:
        if log:
            log.close()
    final_step = done
    if final_step % cfg.checkpoint_every:
        save(final_step)
    if rank == 0 and cfg.sample_every and final_step % cfg.sample_every:
        write_sample_sheet(cfg.kind, mc, ema, preview, run / "samples" / f"step_{final_step:06d}.png", device,
                           cfg.align_targets, cfg.sample_guidance)
    if distributed:
        import torch.distributed as dist
        dist.barrier()
        dist.destroy_process_group()
    return {"step": final_step, "run": str(run)}


def _preview_units(data, kind: str, count: int = 4) -> list[dict]:
    """The first pair of each of the first `count` scenes: different fabrics on the sample sheet."""
    from ..synth.shards import iter_pairs
    units, seen = [], set()
    for r in iter_pairs(data, limit=64 * count):
        if r.meta["target"] not in seen:
            seen.add(r.meta["target"])
            units.append({"x": r.x, **r.target, **{f"crop_{k}": v for k, v in r.passes.items()}, "meta": r.meta})
            if len(units) == count:
                break
    return units


def write_sample_sheet(kind: str, mc, ema: dict, units: list[dict], path: Path, device,
                       align_targets: bool = False, guidance: float = 1.5) -> None:
    """Rows: input | model output (20 steps at this guidance) | ground truth (as trained on), from the EMA
    weights."""
    from common.image_io import write_image
    model, _ = load_model(kind, mc.to_dict(), ema, device)
    rows = []
    for u in units:
        if kind == "delight":
            from .learned_delighting import delight_with
            truth = u.get("crop_albedo", np.zeros_like(u["x"]))
            rows.append(np.concatenate([u["x"], delight_with(model, u["x"]), truth], axis=1))
        elif kind == "pbr":
            base = None
            if mc.normal_base == "analytic":
                from ..pbr_analytic import estimate_pbr
                base = _tensor([estimate_pbr(u["x0"]).normal]).to(device)
            with torch.no_grad():
                out = model(_tensor([u["x0"]]).to(device), base)
            pred = [out[m][0].cpu().numpy().transpose(1, 2, 0) for m in ("albedo", "normal", "roughness")]
            pred[2] = np.repeat(pred[2], 3, axis=2)
            truth = [u["albedo"], u["normal"], np.repeat(u["roughness"][:, :, None], 3, axis=2)]
            rows.append(np.concatenate([u["x0"], *pred, *truth], axis=1))
        else:
            from .sampling import sample
            out = sample(model, u["x"], samples=1, steps=20, guidance=guidance, seed=0)[0]
            target = u["x0"] if kind == "texture" else print_target(u, align_targets)
            rows.append(np.concatenate([u["x"], out, target], axis=1))
    write_image(path, np.concatenate(rows, axis=0))
