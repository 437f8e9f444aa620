"""The condition's share of the denoiser's first convolution, computed once per sample instead of at every step.

Why: the UNet sees [z_t, condition] stacked along channels, and its first convolution is linear, so
conv([z, c]) = conv_z(z) + conv_c(c) + bias exactly (zero and circular padding both pad each channel on its
own). The condition does not change between sampling steps, and it is most of the input: 384 of a
low-band texture model's 387 channels. Measured on session 10's AMD EPYC (2 cores, AVX2, fp32): the 40 calls
of that convolution in a 20-step guided sample (20 steps x conditional and unconditional rows) took 0.25 s of
1.7 s; with the share computed once, the per-step convolution reads 3 channels.

Training never uses the share: each step sees a new condition. The parameters, and so the checkpoints, are
those of the plain convolution it replaces.
"""

from __future__ import annotations

from contextlib import contextmanager

import torch
import torch.nn as nn


class SplitInputConv(nn.Conv2d):
    """A Conv2d over [z_t (the first `leading` channels), condition] that can be given the condition's share
    precomputed (condition_share), and then reads only z_t."""

    leading: int
    _share: torch.Tensor | None

    @classmethod
    def replacing(cls, conv: nn.Conv2d, leading: int) -> "SplitInputConv":
        if not 0 < leading < conv.in_channels or conv.groups != 1:
            raise ValueError(f"cannot split a {conv.in_channels}-channel convolution after channel {leading}")
        split = cls(conv.in_channels, conv.out_channels, conv.kernel_size, stride=conv.stride,
                    padding=conv.padding, dilation=conv.dilation, bias=conv.bias is not None,
                    padding_mode=conv.padding_mode, device=conv.weight.device, dtype=conv.weight.dtype)
        split.load_state_dict(conv.state_dict())
        split.leading, split._share = leading, None
        return split

    def condition_share(self, c: torch.Tensor) -> torch.Tensor:
        """conv_c(c): the condition channels' part of the output, without the bias."""
        return self._conv_forward(c, self.weight[:, self.leading:], None)

    @contextmanager
    def sharing(self, share: torch.Tensor):
        """Within: forward takes z_t alone and adds `share` (one row per row of z_t)."""
        self._share = share
        try:
            yield self
        finally:
            self._share = None

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.shape[1] == self.in_channels:
            return super().forward(x)
        if self._share is None or x.shape[1] != self.leading:
            raise ValueError(f"{x.shape[1]} input channels: the whole input ({self.in_channels}) or, inside "
                             f"sharing(), z_t alone ({self.leading})")
        return self._conv_forward(x, self.weight[:, :self.leading], self.bias) + self._share
