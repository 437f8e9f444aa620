"""The condition's share of the denoiser's first convolution, computed once per sample instead of at every step.

Why: the UNet sees [z_t, condition] stacked along channels, and its first convolution is linear, so
conv([z, c]) = conv_z(z) + conv_c(c) + bias exactly (zero and circular padding both pad each channel on its
own). The condition does not change between sampling steps, and it is most of the input: 384 of a
low-band texture model's 387 channels, read 40 times in a 20-step guided sample (conditional and
unconditional rows). With the share computed once the per-step convolution reads 3 channels
(tests/benchmarks/bench_extract.py times a sample both ways in one run; docs/experiments.md).

Training never uses the share: each step sees a new condition. The convolution is the UNet's own, its class
switched in place (adopt), so the parameters and checkpoints are unchanged and nothing is initialised again.
The share is kept per thread: one cached model may be sampled from two threads at once. It is computed in
fp32, outside any autocast, and added to the z_t part's output (bf16 under autocast, so the sum is fp32).
"""

from __future__ import annotations

import threading
from contextlib import contextmanager

import torch
import torch.nn as nn


class SplitInputConv(nn.Conv2d):
    """A Conv2d over [z_t (the first `leading` channels), condition] that can be given the condition's share
    precomputed (condition_share), and then reads only z_t."""

    leading: int
    _shares: dict[int, torch.Tensor]       # by thread id, while that thread is inside sharing()

    @classmethod
    def adopt(cls, conv: nn.Conv2d, leading: int) -> "SplitInputConv":
        """conv itself, now a SplitInputConv reading z_t from its first `leading` input channels."""
        if type(conv) is not nn.Conv2d or not 0 < leading < conv.in_channels or conv.groups != 1:
            raise ValueError(f"cannot split a {conv.in_channels}-channel {type(conv).__name__} after channel "
                             f"{leading}")
        conv.__class__ = cls
        conv.leading, conv._shares = leading, {}
        return conv

    def condition_share(self, c: torch.Tensor) -> torch.Tensor:
        """conv_c(c): the condition channels' part of the output, without the bias, in fp32."""
        with torch.autocast(c.device.type, enabled=False):
            return self._conv_forward(c.float(), self.weight[:, self.leading:].float(), None)

    @contextmanager
    def sharing(self, share: torch.Tensor):
        """Within (on this thread): forward takes z_t alone and adds `share` (one row per row of z_t)."""
        key = threading.get_ident()
        self._shares[key] = share
        try:
            yield self
        finally:
            self._shares.pop(key, None)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.shape[1] == self.in_channels:
            return super().forward(x)
        share = self._shares.get(threading.get_ident())
        if share is None or x.shape[1] != self.leading:
            raise ValueError(f"{x.shape[1]} input channels: the whole input ({self.in_channels}) or, inside "
                             f"sharing(), z_t alone ({self.leading})")
        return self._conv_forward(x, self.weight[:, :self.leading], self.bias) + share
