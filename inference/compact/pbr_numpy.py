"""The compact PBR estimator's forward pass in numpy, for the runtime.

`auto` PBR takes its roughness from the compact estimator (inference.pipeline.estimate_pbr). Running that
network through torch makes every cold `extract` import torch, which costs more than the rest of the
extraction together on a laptop CPU; the network is small (three levels of one residual block at a quarter
of the texture's side), so plain numpy runs it as fast. The layers are the ones inference.compact.pbr_net
builds (res_block.py), read from the same safetensors weights; tests/test_compact_models.py holds the two
forward passes to the same output. Arrays are channels-last (H, W, C) float32 throughout.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..pbr_analytic import LUMA, estimate_pbr as analytic_pbr
from .pbr_config import LOG_GAIN_RANGE, MIN_BASE_Z, PBRConfig
from .weights import WeightsError, verified_card_and_weights

GROUPS = 8              # GroupNorm(8, C), as res_block.ResBlock
NORM_EPS = 1e-5         # torch's GroupNorm default


IM2COL_BYTES = 64 << 20   # the unfolded rows of one convolution are made in bands of about this size


def conv2d(x: np.ndarray, weight: np.ndarray, bias: np.ndarray, padding: str = "wrap") -> np.ndarray:
    """torch.nn.Conv2d with padding k // 2 (np.pad's mode: 'wrap' for torch's circular, 'reflect' for its
    reflect), stride 1: x (H, W, Cin), weight (Cout, Cin, k, k).
    The k x k neighbourhoods are unfolded (im2col, the k² shifted copies side by side in the channel axis) a
    band of rows at a time, so that each band is one matrix product with the weights."""
    cout, cin, k, _ = weight.shape
    h, w = x.shape[:2]
    if k == 1:
        return x @ weight[:, :, 0, 0].T + bias
    r = k // 2
    padded = np.pad(x, ((r, r), (r, r), (0, 0)), mode=padding)
    kernel = np.ascontiguousarray(weight.transpose(2, 3, 1, 0).reshape(k * k * cin, cout))   # (dy, dx, c) rows
    out = np.empty((h, w, cout), np.float32)
    band = max(1, IM2COL_BYTES // (w * cin * k * k * 4))
    for y in range(0, h, band):
        b = min(band, h - y)
        rows = np.concatenate([padded[y + dy:y + dy + b, dx:dx + w] for dy in range(k) for dx in range(k)], axis=2)
        np.matmul(rows.reshape(b * w, -1), kernel, out=out[y:y + b].reshape(b * w, cout))
    out += bias
    return out


def group_norm(x: np.ndarray, weight: np.ndarray, bias: np.ndarray) -> np.ndarray:
    """torch.nn.GroupNorm(GROUPS, C): per-channel sums pooled per group, then one scale and shift per channel."""
    c = x.shape[-1]
    flat = x.reshape(-1, c)
    n = flat.shape[0] * (c // GROUPS)
    mean = flat.sum(axis=0, dtype=np.float64).reshape(GROUPS, -1).sum(axis=1) / n
    square = np.einsum("ij,ij->j", flat, flat, dtype=np.float64).reshape(GROUPS, -1).sum(axis=1) / n
    inv_std = 1.0 / np.sqrt(np.maximum(square - mean * mean, 0.0) + NORM_EPS)
    scale = weight * np.repeat(inv_std, c // GROUPS).astype(np.float32)
    shift = bias - np.repeat(mean, c // GROUPS).astype(np.float32) * scale
    return x * scale + shift


def silu(x: np.ndarray) -> np.ndarray:
    e = np.exp(-x)
    e += 1.0
    return np.divide(x, e, out=e)


def sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-x))


def pixel_unshuffle(x: np.ndarray, p: int) -> np.ndarray:
    """torch's F.pixel_unshuffle channel order: channel c * p² + i * p + j holds pixel (i, j) of each block."""
    h, w, c = x.shape
    return x.reshape(h // p, p, w // p, p, c).transpose(0, 2, 4, 1, 3).reshape(h // p, w // p, c * p * p)


def pixel_shuffle(x: np.ndarray, p: int) -> np.ndarray:
    h, w, cp = x.shape
    c = cp // (p * p)
    return x.reshape(h, w, c, p, p).transpose(0, 3, 1, 4, 2).reshape(h * p, w * p, c)


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    return np.where(c <= 0.04045, c / 12.92, ((np.maximum(c, 0.0) + 0.055) / 1.055) ** 2.4).astype(np.float32)


def linear_to_srgb(c: np.ndarray) -> np.ndarray:
    c = np.clip(c, 0.0, 1.0)
    return np.where(c <= 0.0031308, c * 12.92, 1.055 * np.maximum(c, 1e-12) ** (1 / 2.4) - 0.055).astype(np.float32)


def unet_shapes(widths, blocks_per_level: int) -> dict[str, tuple[int, ...]]:
    """The state-dict names and shapes of res_block.unet_levels(widths, blocks_per_level)."""
    w, shapes = widths, {}

    def block(name, cin, cout):
        shapes.update({f"{name}.norm1.weight": (cin,), f"{name}.norm1.bias": (cin,),
                       f"{name}.conv1.weight": (cout, cin, 3, 3), f"{name}.conv1.bias": (cout,),
                       f"{name}.norm2.weight": (cout,), f"{name}.norm2.bias": (cout,),
                       f"{name}.conv2.weight": (cout, cout, 3, 3), f"{name}.conv2.bias": (cout,)})
        if cin != cout:
            shapes.update({f"{name}.skip.weight": (cout, cin, 1, 1), f"{name}.skip.bias": (cout,)})

    for i in range(len(w)):
        for j in range(blocks_per_level):
            block(f"down.{i}.{j}", (w[i - 1] if i else w[0]) if j == 0 else w[i], w[i])
    for k, i in enumerate(reversed(range(len(w) - 1))):
        for j in range(blocks_per_level):
            block(f"up.{k}.{j}", w[i + 1] + w[i] if j == 0 else w[i], w[i])
    return shapes


def check_state(state: dict[str, np.ndarray], expected: dict[str, tuple[int, ...]], what: str) -> None:
    """WeightsError unless the state dict holds every expected tensor at its shape."""
    missing = sorted(set(expected) - set(state))
    if missing:
        raise WeightsError(f"weights lack {len(missing)} tensors of the {what} (first: {missing[0]})")
    wrong = [k for k, shape in expected.items() if state[k].shape != shape]
    if wrong:
        raise WeightsError(f"weights do not fit the {what}'s config: {wrong[0]} is "
                           f"{state[wrong[0]].shape}, not {expected[wrong[0]]}")


def res_block(state: dict, name: str, x: np.ndarray, padding: str) -> np.ndarray:
    """res_block.ResBlock."""
    s = state
    h = conv2d(silu(group_norm(x, s[f"{name}.norm1.weight"], s[f"{name}.norm1.bias"])),
               s[f"{name}.conv1.weight"], s[f"{name}.conv1.bias"], padding)
    h = conv2d(silu(group_norm(h, s[f"{name}.norm2.weight"], s[f"{name}.norm2.bias"])),
               s[f"{name}.conv2.weight"], s[f"{name}.conv2.bias"], padding)
    skip = conv2d(x, s[f"{name}.skip.weight"], s[f"{name}.skip.bias"]) if f"{name}.skip.weight" in s else x
    return h + skip


def run_unet(state: dict, x: np.ndarray, levels: int, blocks_per_level: int, padding: str) -> np.ndarray:
    """res_block.run_unet: down the levels (average pooling between them), then up (nearest upsampling, the
    skip concatenated)."""
    def level(x, prefix, i):
        for j in range(blocks_per_level):
            x = res_block(state, f"{prefix}.{i}.{j}", x, padding)
        return x

    skips = []
    for i in range(levels):
        if i:
            hh, ww, c = x.shape
            x = x.reshape(hh // 2, 2, ww // 2, 2, c).mean(axis=(1, 3))
        x = level(x, "down", i)
        skips.append(x)
    for i, skip in enumerate(reversed(skips[:-1])):
        x = np.repeat(np.repeat(x, 2, axis=0), 2, axis=1)
        x = level(np.concatenate([x, skip], axis=2), "up", i)
    return x


class NumpyPBREstimator:
    """PBREstimator.forward on one texture, from its state dict (names as torch's)."""

    def __init__(self, config: PBRConfig, state: dict[str, np.ndarray]):
        self.config = config
        self.state = {k: np.asarray(v, np.float32) for k, v in state.items()}
        check_state(self.state, self.expected_shapes(), "PBR estimator")

    @property
    def multiple(self) -> int:
        return self.config.patch * 2 ** (len(self.config.widths) - 1)

    def expected_shapes(self) -> dict[str, tuple[int, ...]]:
        """The state dict's names and shapes that PBREstimator(config) has."""
        cfg = self.config
        w, p2 = cfg.widths, cfg.patch ** 2
        shapes = {"stem.weight": (w[0], 3 * p2, 3, 3), "stem.bias": (w[0],),
                  "head.0.weight": (w[0],), "head.0.bias": (w[0],),
                  "head.2.weight": (8 * p2, w[0], 3, 3), "head.2.bias": (8 * p2,),
                  **unet_shapes(w, cfg.blocks_per_level)}
        if cfg.albedo_gain:
            shapes.update({"gain.weight": (3, 5), "gain.bias": (3,)})
        return shapes

    def __call__(self, texture: np.ndarray) -> dict[str, np.ndarray]:
        """texture (H, W, 3) sRGB in [0, 1], H and W multiples of `multiple` → maps (H, W, C) as
        PBREstimator.forward returns them: albedo, normal (encoded), roughness, metallic."""
        cfg, s = self.config, self.state
        p = cfg.patch
        texture = np.asarray(texture, np.float32)
        x = conv2d(pixel_unshuffle(texture * 2 - 1, p), s["stem.weight"], s["stem.bias"])
        x = run_unet(s, x, len(cfg.widths), cfg.blocks_per_level, "wrap")
        x = silu(group_norm(x, s["head.0.weight"], s["head.0.bias"]))
        out = pixel_shuffle(conv2d(x, s["head.2.weight"], s["head.2.bias"]), p)     # (H, W, 8)
        roughness = sigmoid(out[:, :, 6:7])
        uses_analytic = (cfg.albedo_residual and cfg.albedo_base == "analytic") or cfg.normal_base == "analytic"
        analytic = analytic_pbr(texture) if uses_analytic else None
        if cfg.albedo_residual:
            base = analytic.albedo if cfg.albedo_base == "analytic" else texture
            local = 0.5 * np.tanh(out[:, :, 0:3])
            if cfg.albedo_gain:
                local = local - local.mean(axis=(0, 1), keepdims=True)
                gain = np.exp(np.clip(s["gain.weight"] @ self._gain_statistics(texture, roughness) + s["gain.bias"],
                                      -3.0, 3.0))
                albedo = linear_to_srgb(srgb_to_linear(np.clip(base + local, 0.0, 1.0)) * gain)
            else:
                albedo = np.clip(base + local, 0.0, 1.0)
        else:
            albedo = sigmoid(out[:, :, 0:3])
        if cfg.normal_base == "analytic":             # as PBREstimator.forward
            b = analytic.normal * 2 - 1
            slope = b[:, :, 0:2] / np.maximum(b[:, :, 2:3], MIN_BASE_Z)
            slope = slope * np.exp(np.clip(out[:, :, 5:6], *LOG_GAIN_RANGE)) + np.tanh(out[:, :, 3:5])
            n = np.concatenate([slope, np.ones_like(slope[:, :, :1])], axis=2)
        else:
            n = np.concatenate([np.tanh(out[:, :, 3:5]), np.logaddexp(0.0, out[:, :, 5:6]) + 1e-3], axis=2)
        normal = n / np.maximum(np.sqrt((n * n).sum(axis=2, keepdims=True)), 1e-12) * 0.5 + 0.5
        return {"albedo": albedo.astype(np.float32), "normal": normal.astype(np.float32),
                "roughness": roughness.astype(np.float32), "metallic": sigmoid(out[:, :, 7:8]).astype(np.float32)}

    @staticmethod
    def _gain_statistics(texture: np.ndarray, roughness: np.ndarray) -> np.ndarray:
        """pbr_net.gain_statistics for one texture: (5,)."""
        luminance = srgb_to_linear(np.clip(texture, 0.0, 1.0)) @ LUMA
        log_y = np.log(luminance + 1e-3)
        mean_log = np.log(luminance.mean() + 1e-3)
        r = float(roughness.mean())
        return np.array([r, r * r, mean_log, r * mean_log, log_y.std()], np.float32)


def load_numpy_network(folder: Path, kind: str, config_class, network_class):
    """(network, card) from a folder's model card of this kind and its weights, the checksum verified first:
    network_class(config_class.from_dict(card's model), state). WeightsError on anything wrong (as
    weights.load_verified)."""
    from safetensors import SafetensorError
    from safetensors.numpy import load_file
    card, weights = verified_card_and_weights(Path(folder), kind)
    try:
        state = load_file(str(weights))
    except (SafetensorError, OSError, ValueError) as exc:
        raise WeightsError(f"{weights}: not a readable safetensors file ({exc})") from exc
    try:
        config = config_class.from_dict({k: v for k, v in card["model"].items() if k != "kind"})
        network = network_class(config, state)
    except (WeightsError, ValueError, TypeError) as exc:
        raise WeightsError(f"{weights}: does not fit its model card ({type(exc).__name__}: {exc})") from exc
    return network, card


def load_pbr_numpy(folder: Path) -> tuple[NumpyPBREstimator, dict]:
    """(estimator, card) from a folder's PBR model card and weights (load_numpy_network)."""
    return load_numpy_network(folder, "pbr", PBRConfig, NumpyPBREstimator)
