"""Circular ("wrap-around") padding for every 2D convolution of a network, so what it generates tiles.

Why: a convolution that pads with zeros sees an artificial black border, so the network treats the edge of
its output differently from the interior and the left edge never has to agree with the right one. With
circular padding the feature maps live on a torus: the pixel to the left of column 0 is column W-1. A
stack of circular convolutions, GroupNorm (its statistics ignore position), global self-attention (a
permutation of the tokens permutes its output) and nearest-neighbour upsampling is then equivariant to
circular shifts, and what it produces wraps around without a seam. FabricDiffusion's released texture model
(and TileGen before it) gets its tileability from exactly this switch, made at inference time on every
``torch.nn.Conv2d`` of both the UNet and the VAE; the print model is left with zero padding.

One catch in diffusers: ``Downsample2D`` built with ``padding=0`` (the VAE encoder's stride-2 convolutions)
does not let its convolution pad. It pads the right and bottom by one pixel *itself*, with
``F.pad(..., mode="constant")``, and then runs a conv whose own padding is 0. Setting ``padding_mode`` on
that conv changes nothing (there is nothing for it to pad), so a naive switch leaves a zero border on two
sides of every encoder downsampling and the encoder is not shift-equivariant. ``make_conv2d_circular``
therefore moves that asymmetric (0, 1, 0, 1) pad into the conv itself, as a circular pad, and turns the
block's manual zero pad off. The UNet's downsamplers pad symmetrically inside the conv (padding=1) and
need nothing special. 1x1 convolutions (padding 0) are unaffected either way; they are switched too, so
"every Conv2d is circular" holds literally.

Shift equivariance holds for shifts that are multiples of the network's total stride: 2 per stride-2
downsampling (8 pixels for SD's VAE, 8 latent pixels for SD's UNet).
"""

from __future__ import annotations

import torch.nn as nn

# The right/bottom pad Downsample2D(padding=0) applies by hand, in F.pad order (left, right, top, bottom).
_DOWNSAMPLE_PAD = (0, 1, 0, 1)
# Any non-zero value makes Downsample2D.forward skip its manual zero pad; a recognisable marker.
_PAD_MOVED_INTO_CONV = -1


def _downsample2d_class():
    try:
        from diffusers.models.downsampling import Downsample2D
    except Exception:                      # diffusers missing or reorganised: nothing to fix
        return None
    return Downsample2D


def make_conv2d_circular(module: nn.Module, *, fix_downsample_pad: bool = True) -> int:
    """Set padding_mode='circular' on every torch.nn.Conv2d inside ``module`` (in place).

    Returns how many convolutions were changed (those already circular are not counted again, so a second
    call returns 0). With ``fix_downsample_pad`` (default) diffusers' pad-then-conv ``Downsample2D`` blocks
    get a circular (0, 1, 0, 1) pad instead of their manual zero pad, so the result is circular everywhere;
    ``fix_downsample_pad=False`` does only the plain switch (what the released FabricDiffusion code does,
    which leaves those zero pads in the VAE encoder).
    """
    changed = 0
    downsample_cls = _downsample2d_class() if fix_downsample_pad else None
    if downsample_cls is not None:
        for m in module.modules():
            if (isinstance(m, downsample_cls) and getattr(m, "use_conv", False) and m.padding == 0
                    and isinstance(m.conv, nn.Conv2d)):
                conv = m.conv
                if tuple(conv.padding) != (0, 0):          # not the layout we know how to fix
                    continue
                # nn.Conv2d pads with _reversed_padding_repeated_twice (F.pad order) whenever its
                # padding_mode is not 'zeros'; giving it the block's asymmetric pad moves the pad into the
                # conv, where it is circular.
                conv._reversed_padding_repeated_twice = _DOWNSAMPLE_PAD
                m.padding = _PAD_MOVED_INTO_CONV
                if conv.padding_mode != "circular":
                    conv.padding_mode = "circular"
                    changed += 1
    for m in module.modules():
        if isinstance(m, nn.Conv2d) and m.padding_mode != "circular":
            m.padding_mode = "circular"
            changed += 1
    return changed


def count_conv2d(module: nn.Module) -> tuple[int, int]:
    """(circular, total) Conv2d counts inside ``module``."""
    convs = [m for m in module.modules() if isinstance(m, nn.Conv2d)]
    return sum(m.padding_mode == "circular" for m in convs), len(convs)


def manual_zero_pads(module: nn.Module) -> int:
    """How many diffusers Downsample2D blocks inside ``module`` still zero-pad by hand before their conv."""
    downsample_cls = _downsample2d_class()
    if downsample_cls is None:
        return 0
    return sum(1 for m in module.modules()
               if isinstance(m, downsample_cls) and getattr(m, "use_conv", False) and m.padding == 0)
