"""Whether bf16 autocast pays on a device: it makes a training step faster where the hardware computes bf16
natively (CUDA with bf16, x86 CPUs with AVX512-BF16 or AMX) and is emulated, several times slower than fp32,
everywhere else (docs/experiments.md has the measurements).
"""

from __future__ import annotations

import torch


def bf16_is_native(device: torch.device | str) -> bool:
    """True where bf16 matrix products run in hardware on this device."""
    device = torch.device(device)
    if device.type == "cuda":
        return torch.cuda.is_available() and torch.cuda.is_bf16_supported()
    if device.type == "cpu":
        probes = ("_is_avx512_bf16_supported", "_is_amx_tile_supported")     # torch.cpu's own CPUID checks
        return any(bool(getattr(torch.cpu, name, lambda: False)()) for name in probes)
    return False
