"""Whether bf16 autocast pays on a device: it made a training step 1.85x faster on a CPU that computes bf16 natively
(reference_facts.md; CUDA with bf16, x86 CPUs with AVX512-BF16 or AMX) and is emulated, many times slower
than fp32, everywhere else.

Measured (session 9, AMD EPYC with AVX2 only, torch 2.13.0+cpu): the texture normaliser's training step
under bf16 autocast ran under 1 image/s against 6 images/s in fp32 (first epoch, bases included); the
Xeons of sessions 1-8 had native bf16 and trained at 18-26 images/s with it.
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
