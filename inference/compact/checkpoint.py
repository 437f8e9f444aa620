"""A training run's resumable state in one safetensors file, never a pickle.

`checkpoint.safetensors` holds every tensor (the model's weights under `model/`, the EMA weights under
`ema/`, the optimiser's per-parameter state under `optim/<index>/<name>`) and, in the file's string
metadata, one JSON document with everything else: the step, the wall time so far, the training config
and the optimiser's parameter groups. Loading it parses a JSON header and raw tensor bytes, so a
crafted file can fail to load but cannot run code (a `torch.load` of a pickle can). The RNG needs no
state: training seeds every step from (seed, step, rank).

One file, written to a temporary name and renamed, so a kill leaves the previous checkpoint or the new one.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch

from common.atomic_files import atomic_path

CHECKPOINT_NAME = "checkpoint.safetensors"
LEGACY_CHECKPOINT_NAME = "checkpoint.pt"          # a pickle: refused, never opened
FORMAT = "fabricdiffusion-checkpoint"
VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint that cannot be read; the message names the file and what is wrong."""


def save_checkpoint(path: str | Path, *, model: dict, ema: dict, optimizer: dict, meta: dict) -> None:
    """model / ema: state dicts; optimizer: torch.optim state_dict(); meta: JSON-able (step, config, ...)."""
    from safetensors.torch import save_file
    tensors, optim_scalars = {}, {}
    for prefix, state in (("model", model), ("ema", ema)):
        for k, v in state.items():
            tensors[f"{prefix}/{k}"] = v.detach().cpu().contiguous()
    for index, values in optimizer["state"].items():
        for name, value in values.items():
            if torch.is_tensor(value):
                tensors[f"optim/{int(index)}/{name}"] = value.detach().cpu().contiguous()
            else:
                optim_scalars[f"{int(index)}/{name}"] = value
    header = {"format": FORMAT, "version": VERSION, "meta": meta,
              "optimizer": {"param_groups": optimizer["param_groups"], "scalars": optim_scalars}}
    with atomic_path(Path(path)) as tmp:
        save_file(tensors, str(tmp), metadata={"fabricdiffusion": json.dumps(header)})


def load_checkpoint(path: str | Path, device="cpu") -> dict:
    """{"model", "ema", "optimizer", "meta"} as save_checkpoint was given them. Raises CheckpointError."""
    from safetensors import SafetensorError, safe_open
    path = Path(path)
    try:
        with safe_open(str(path), framework="pt", device=str(device)) as f:
            metadata = f.metadata() or {}
            tensors = {k: f.get_tensor(k) for k in f.keys()}
    except (SafetensorError, OSError, ValueError, RuntimeError) as exc:
        raise CheckpointError(f"{path}: not a readable checkpoint ({exc})") from exc
    try:
        header = json.loads(metadata["fabricdiffusion"])
        if header.get("format") != FORMAT or not isinstance(header.get("meta"), dict):
            raise ValueError("not a FabricDiffusion training checkpoint")
        if int(header.get("version", 0)) > VERSION:
            raise ValueError(f"format version {header['version']} is newer than this version reads ({VERSION})")
        groups = header["optimizer"]["param_groups"]
        scalars = header["optimizer"].get("scalars", {})
        if not isinstance(groups, list) or not isinstance(scalars, dict):
            raise ValueError("damaged optimiser state")
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{path}: damaged checkpoint header ({exc})") from exc
    out = {"model": {}, "ema": {}, "meta": header["meta"]}
    optim_state: dict[int, dict] = {}
    for key, value in tensors.items():
        prefix, _, rest = key.partition("/")
        if prefix in ("model", "ema"):
            out[prefix][rest] = value
        elif prefix == "optim":
            index, _, name = rest.partition("/")
            optim_state.setdefault(int(index), {})[name] = value
        else:
            raise CheckpointError(f"{path}: unexpected tensor '{key}' in a checkpoint")
    for key, value in scalars.items():
        index, _, name = key.partition("/")
        optim_state.setdefault(int(index), {})[name] = value
    out["optimizer"] = {"state": optim_state, "param_groups": groups}
    return out
