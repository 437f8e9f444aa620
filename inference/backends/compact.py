"""Backend `compact`: the project's own models (inference.compact), loaded from safetensors weights whose
sha256 the model card records. Default folder: assets/models/ (texture_normaliser, print_model,
pbr_estimator); a run folder from `fabricdiffusion train` (model.safetensors + model_card.json) works too.
"""

from __future__ import annotations

import sys
import threading
from pathlib import Path

import numpy as np

from ..extraction import COMPACT_RELIEF, CancelToken, ExtractionError, ExtractOptions, PBRMaps, ProgressFn

MODELS_DIR = Path(__file__).resolve().parents[2] / "assets" / "models"

_cache: dict[tuple, object] = {}
_lock = threading.Lock()


def is_installed(kind: str, folder=None) -> bool:
    """Whether a model of this kind is in the folder (a named card, or a run folder of that kind); says
    nothing about its weights being intact, which load_compact checks."""
    from ..compact.weights import NAMES, RUN_CARD, WeightsError, read_card
    folder = Path(folder) if folder else MODELS_DIR
    if (folder / f"{NAMES[kind]}.json").is_file():
        return True
    if not (folder / RUN_CARD).is_file():
        return False
    try:
        return read_card(folder / RUN_CARD).get("kind") == kind
    except WeightsError:
        return False


def load_compact(kind: str, folder=None, device: str = "cpu"):
    """(model, config, card) with the checksum verified; cached per (folder, kind, device)."""
    from ..compact.weights import WeightsError, load_verified
    folder = Path(folder) if folder else MODELS_DIR
    key = (str(folder), kind, device)
    with _lock:
        if key in _cache:
            return _cache[key]
        try:
            _cache[key] = load_verified(folder, kind, device)
        except WeightsError as exc:
            raise ExtractionError(str(exc)) from exc
        return _cache[key]


def _device(name: str) -> str:
    import torch
    if name == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    return name


class CompactBackend:
    name = "compact"

    def __init__(self, checkpoint=None, device: str = "auto"):
        self.folder = Path(checkpoint) if checkpoint else MODELS_DIR
        self.device = _device(device)

    def flatten(self, crop, *, kind, samples, seed, steps, guidance, progress: ProgressFn, cancel: CancelToken,
                photo_white: float | None = None):
        """photo_white: this crop's, for the analytic base of a model on the analytic result (the level the
        analytic backend puts the texture in the flat light from); ignored by other models."""
        import cv2
        from ..compact.precision import bf16_is_native
        from ..compact.sampling import sample
        model, config, card = load_compact(kind, self.folder, self.device)
        size = config.image_size
        x = cv2.resize(np.asarray(crop, np.float32), (size, size),
                       interpolation=cv2.INTER_AREA if max(crop.shape[:2]) > size else cv2.INTER_CUBIC)
        x = np.clip(x, 0, 1)
        base, fraction, method = None, (1.0, 1.0), None
        if config.residual == "analytic":     # it corrects the analytic result and keeps that tile's extent
            from ..compact.analytic_base import analytic_base_and_details
            base, analytic = analytic_base_and_details(x, kind, size, config.base_extent, photo_white)
            fraction, method = analytic.get("tile_fraction", fraction), analytic.get("method")
        out = sample(model, x, samples=samples, steps=steps, guidance=guidance, seed=seed, progress=progress,
                     cancel=cancel, autocast=bf16_is_native(self.device), analytic=base)
        return out, {"confidence": None, "model": card.get("weights"), "steps_trained": card.get("steps"),
                     "tile_fraction": tuple(fraction), "device": self.device,
                     "base": config.residual, "analytic_method": method}


def load_pbr_numpy(folder=None):
    """(numpy PBR estimator, card) with the checksum verified; cached per folder."""
    from ..compact.pbr_numpy import load_pbr_numpy as load
    from ..compact.weights import WeightsError
    folder = Path(folder) if folder else MODELS_DIR
    key = (str(folder), "pbr", "numpy")
    with _lock:
        if key not in _cache:
            try:
                _cache[key] = load(folder)
            except WeightsError as exc:
                raise ExtractionError(str(exc)) from exc
        return _cache[key]


def pbr_runs_in_torch(device: str) -> bool:
    """Whether the PBR estimator runs through torch: where torch is loaded already (the compact backend,
    training) or a GPU is asked for. Elsewhere the numpy pass (compact/pbr_numpy.py) gives the same maps
    without the import, which costs more than the pass itself."""
    return "torch" in sys.modules or device not in ("auto", "cpu")


def estimate_pbr_compact(texture: np.ndarray, options: ExtractOptions) -> PBRMaps | None:
    """PBR maps from the compact estimator in options.checkpoint (default assets/models); None when none is
    installed there. Damaged or mismatched weights raise ExtractionError rather than pass for missing."""
    if not is_installed("pbr", options.checkpoint):
        return None
    from ..lattice import resize_periodic
    in_torch = pbr_runs_in_torch(options.device)
    if in_torch:
        model, _, _ = load_compact("pbr", options.checkpoint, _device(options.device))
    else:
        model, _ = load_pbr_numpy(options.checkpoint)
    h, w = texture.shape[:2]
    m = model.multiple
    size = (max(m, round(h / m) * m), max(m, round(w / m) * m))       # the net's grid; periodic resizes
    x = resize_periodic(np.asarray(texture, np.float32), size) if size != (h, w) else np.asarray(texture, np.float32)
    if in_torch:
        import torch
        device = next(model.parameters()).device
        base = None
        if model.config.normal_base == "analytic":
            from ..pbr_analytic import estimate_pbr as analytic_pbr
            base = torch.from_numpy(np.ascontiguousarray(analytic_pbr(x).normal.transpose(2, 0, 1)))[None].to(device)
        with torch.inference_mode():      # no autograd bookkeeping: a quarter faster at 1024² than no_grad
            out = model(torch.from_numpy(np.ascontiguousarray(x.transpose(2, 0, 1)))[None].to(device), base)
        maps = {k: v[0].float().cpu().numpy().transpose(1, 2, 0) for k, v in out.items()}
    else:
        maps = model(x)
    if size != (h, w):
        maps = {k: np.clip(resize_periodic(v, (h, w)), 0, 1).reshape(h, w, -1) for k, v in maps.items()}
    n = maps["normal"] * 2 - 1
    n[:, :, :2] *= float(options.normal_strength)                        # tilt scaled as in pbr_analytic
    maps["normal"] = n / np.maximum(np.linalg.norm(n, axis=2, keepdims=True), 1e-6) * 0.5 + 0.5  # resampling
    estimator = COMPACT_RELIEF if model.config.normal_base == "analytic" else "compact"
    return PBRMaps(albedo=maps["albedo"], normal=maps["normal"], roughness=smooth_roughness(maps["roughness"][:, :, 0]),
                   metallic=maps["metallic"][:, :, 0], estimator=estimator)


ROUGHNESS_SIGMA_PX = 1.5


def smooth_roughness(roughness: np.ndarray) -> np.ndarray:
    """The estimator's roughness, reconstructed from its cells: the head draws each 4x4 cell of the map
    through one pixel shuffle, so the map steps at cell borders (twice the change inside a cell) and at the
    wrap-around. A Gaussian of ROUGHNESS_SIGMA_PX on the torus takes the steps out and keeps the map
    tileable; roughness MSE against the truth does not change (synthetic test split 0.0210, Cycles dev
    0.0112; docs/evaluation.md)."""
    from scipy.ndimage import gaussian_filter
    return gaussian_filter(np.asarray(roughness, np.float32), ROUGHNESS_SIGMA_PX, mode="wrap")
