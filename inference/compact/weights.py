"""The compact models' weights on disk: model cards, checksums, loading and shipping.

A model is a JSON card beside a safetensors file. The card names the weights by a plain file name in its own
folder; any other name (a path, `..`, a symlink out of the folder, another suffix) is refused before a byte
of it is read. The card's sha256 proves the weights are the ones the card was written for (integrity), not
who wrote them (origin): a card and weights from someone else load as faithfully as our own, so weights
come only from folders the user names, never from a project file.

Used by the runtime (backends/compact.py) and by training; imports nothing of training.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from common.atomic_files import atomic_path, write_json_atomic

NAMES = {"texture": "texture_normaliser", "print": "print_model", "pbr": "pbr_estimator",
         "delight": "delighting_net"}
RUN_CARD = "model_card.json"
RUN_WEIGHTS = "model.safetensors"
MAX_CARD_BYTES = 1 << 20


class WeightsError(ValueError):
    """Weights or a model card that cannot be used; the message names the file and what is wrong."""


def sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def read_card(card_path: Path) -> dict:
    """A model card as a dict, or WeightsError: unreadable, too big, not a JSON object."""
    try:
        if card_path.stat().st_size > MAX_CARD_BYTES:
            raise WeightsError(f"{card_path}: a model card of {card_path.stat().st_size} bytes is not a model card")
        card = json.loads(card_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as exc:
        if isinstance(exc, WeightsError):
            raise
        raise WeightsError(f"{card_path}: unreadable model card ({type(exc).__name__}: {exc})") from exc
    if not isinstance(card, dict):
        raise WeightsError(f"{card_path}: a model card is a JSON object, this one is a {type(card).__name__}")
    return card


def weights_path(card_path: Path, card: dict, default: str) -> Path:
    """The weights file a card names, confined to the card's folder; refused before anything is read."""
    name = card.get("weights", default)
    folder = card_path.parent
    if (not isinstance(name, str) or not name or name in (".", "..") or "/" in name or "\\" in name
            or "\0" in name or not name.endswith(".safetensors")):
        raise WeightsError(f"{card_path}: 'weights' must be the name of a .safetensors file beside the card, "
                           f"not {str(name)[:80]!r}")
    path = folder / name
    if path.is_symlink():
        target = path.resolve()
        if folder.resolve() not in target.parents:
            raise WeightsError(f"{card_path}: its weights {name} are a link to a file outside the model folder")
    if not path.is_file():
        raise WeightsError(f"{card_path} names weights {name}, which are missing")
    return path


def find_card(folder: Path, kind: str) -> Path:
    """<name>.json in a models folder, or a training run's model_card.json."""
    named = folder / f"{NAMES[kind]}.json"
    if named.is_file():
        return named
    if (folder / RUN_CARD).is_file():
        return folder / RUN_CARD
    raise WeightsError(f"no compact {kind} model in {folder} (expected {NAMES[kind]}.json and "
                       f"{NAMES[kind]}.safetensors, or a training run's {RUN_CARD}); "
                       f"train one with `fabricdiffusion train {kind} --data ... --out ...`")


def card_and_weights(folder: Path, kind: str) -> tuple[dict, Path]:
    """The card and the checked path of one model's weights (the card's kind must match)."""
    card_path = find_card(folder, kind)
    card = read_card(card_path)
    if card.get("kind") != kind:
        raise WeightsError(f"{card_path} describes a '{card.get('kind')}' model, not '{kind}'")
    if not isinstance(card.get("model"), dict):
        raise WeightsError(f"{card_path}: its 'model' entry (the model's configuration) is missing or not an object")
    default = f"{NAMES[kind]}.safetensors" if card_path.name != RUN_CARD else RUN_WEIGHTS
    return card, weights_path(card_path, card, default)


def load_state_dict(path: Path) -> dict:
    """Tensors of a safetensors file (never a pickle), or WeightsError for a damaged file."""
    from safetensors import SafetensorError
    from safetensors.torch import load_file
    try:
        return load_file(str(path))
    except (SafetensorError, OSError, ValueError, RuntimeError) as exc:
        raise WeightsError(f"{path}: not a readable safetensors file ({exc})") from exc


def build_model(kind: str, model_dict: dict):
    """An untrained model of this kind and its config, from a card's 'model' entry."""
    from .denoiser import ConditionalDenoiser, DenoiserConfig
    from .pbr_net import PBRConfig, PBREstimator
    if kind == "delight":
        from .delight_net import DelightConfig, DelightNet
        mc = DelightConfig.from_dict({k: v for k, v in model_dict.items() if k != "kind"})
        return DelightNet(mc), mc
    if kind == "pbr":
        mc = PBRConfig.from_dict({k: v for k, v in model_dict.items() if k != "kind"})
        return PBREstimator(mc), mc
    mc = DenoiserConfig.from_dict({**{k: v for k, v in model_dict.items() if k != "kind"}, "kind": kind})
    return ConditionalDenoiser(mc), mc


def load_model(kind: str, model_dict: dict, state: dict, device="cpu"):
    model, mc = build_model(kind, model_dict)
    model.load_state_dict(state)
    return model.to(device).eval(), mc


def verified_card_and_weights(folder: Path, kind: str) -> tuple[dict, Path]:
    """card_and_weights, after the weights' sha256 is checked against the card's."""
    card, weights = card_and_weights(folder, kind)
    digest = sha256(weights)
    if digest != card.get("sha256"):
        raise WeightsError(f"{weights}: checksum {digest[:12]}… does not match its model card "
                           f"({str(card.get('sha256'))[:12]}…); the file is damaged or was replaced")
    return card, weights


def load_verified(folder: Path, kind: str, device="cpu"):
    """(model, config, card) after the checksum is checked; WeightsError on anything wrong."""
    card, weights = verified_card_and_weights(folder, kind)
    state = load_state_dict(weights)
    try:
        model, config = load_model(kind, card["model"], state, device)
    except Exception as exc:          # wrong shapes, missing keys, a config the classes refuse
        raise WeightsError(f"{weights}: does not fit its model card ({type(exc).__name__}: {exc})") from exc
    return model, config, card


def export_weights(ema_state: dict, run: Path, card: dict) -> Path:
    """EMA weights as safetensors plus a model card that records their sha256 (the loader checks it)."""
    from safetensors.torch import save_file
    path = run / RUN_WEIGHTS
    with atomic_path(path) as tmp:
        save_file({k: v.detach().float().contiguous() for k, v in ema_state.items()}, str(tmp))
    card = {**card, "weights": path.name, "sha256": sha256(path), "bytes": path.stat().st_size}
    write_json_atomic(run / RUN_CARD, card)
    return path
