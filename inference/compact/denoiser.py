"""The compact texture normaliser (and print model): an image-conditioned denoising diffusion model, the
paper's section 3.3 scaled to a 2-core CPU.

Space: a lossless pixel-unshuffle (space-to-depth) of the 256² sRGB image into a 32² grid of 192-channel
cells, so no autoencoder has to be trained; the grid size is that of SD 1.5's latents for a 256² input.
Model: diffusers' UNet2DModel on that grid. The condition (the crop, unshuffled the same way) is
concatenated to the noisy input along channels, its input weights zero-initialised (InstructPix2Pix);
no text. Texture models use circular padding in every convolution, so what they output tiles; print models
do not. Classifier-free guidance: the condition is replaced by zeros in ~10% of training steps.

Parameterisation: the network predicts the clean encoding z0 ("sample" prediction). The first convolution
maps each 192-channel cell to 64 features, so the network cannot carry per-pixel noise through; trained to
predict v (or eps) it learns to leave fine noise in place. Predicting z0 keeps every output clean; each 8x8
cell of the output is then drawn from a learnt 64-dimensional basis of 8x8 patches.

With residual='analytic' the z0 estimate is the analytic backend's result for the crop plus the network's
output: a learnt correction (shading, colour, distortion) rather than an image drawn from scratch. The base
is computed outside the network and shown to it as a second condition next to the crop (analytic_base.py); with space='low_band' as well, the diffusion runs on the mean colour of each
cell only and the output keeps the analytic result's detail (low_band.py). With process='residual_shift' the diffusion
itself runs from that base (plus noise) to the flat texture, so sampling starts where training did
(residual_shift.py).

Notation (code → paper): z0 → the flat texture's encoding E(x0); c → E(x), the crop; zt → the noisy
latent at timestep t; the network's output → its estimate of z0.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn as nn
import torch.nn.functional as F

from ..circular_padding import make_conv2d_circular
from .config_dict import config_from_dict, config_to_dict
from .condition_share import SplitInputConv
from .low_band import cell_means, merge, smooth


@dataclass
class DenoiserConfig:
    kind: str = "texture"                    # 'texture' (circular padding, tiles) or 'print'
    image_size: int = 256
    patch: int = 8                           # unshuffle factor: 256² x 3 -> 32² x 192, lossless
    block_out_channels: tuple = (64, 128, 128)
    layers_per_block: int = 2
    attention_levels: tuple = (False, False, True)   # self-attention only on the coarsest (8²) grid
    num_train_timesteps: int = 1000
    beta_schedule: str = "squaredcos_cap_v2"  # cosine: keeps fine texture detail at low noise levels
    prediction_type: str = "sample"          # the network predicts z0 (see the module docstring); the only choice
    condition_dropout: float = 0.1           # classifier-free guidance (paper: 10% of steps)
    # 'analytic': the network's z0 estimate is the analytic backend's result, which the network also sees
    # (analytic_base.py), plus what the network outputs (its last convolution zero-initialised), so
    # training starts from that result instead of from nothing. 'none': the network's output alone.
    residual: str = "none"
    # 'ddpm': the usual process to pure noise, sampled by DDIM. 'residual_shift': the process ends at the
    # residual's base plus noise of spread shift_kappa and is trained and sampled on the same shift_steps
    # steps (residual_shift.py: what the sampler feeds the network is what training fed it).
    process: str = "ddpm"
    shift_kappa: float = 0.5
    shift_steps: int = 20
    # 'pixels': the diffusion runs on the whole unshuffled image. 'low_band': on each cell's mean colour
    # only (32² x 3), the output keeping the analytic base's high band (low_band.py); needs residual
    # 'analytic'. The condition is the whole unshuffled crop (and base) either way.
    space: str = "pixels"
    # With space 'low_band': apply (and train on) only the part of the correction of the base's low band up
    # to this many cycles per image (0: all of it). A correction at the pattern's own scale is what a
    # target out of register with the base teaches (ghosts of the pattern); colour and shading are smooth.
    low_band_cutoff: int = 0
    # With residual 'analytic', textures: 'tile' bases on the analytic tile as it is (often a few lattice
    # cells, shown magnified at the model's size); 'crop' on it repeated to about the crop's extent, the
    # scale of the crop and of its target (analytic_base.py).
    base_extent: str = "tile"

    @property
    def cell_channels(self) -> int:
        """Channels of an unshuffled image: what the condition is made of."""
        return 3 * self.patch * self.patch

    @property
    def channels(self) -> int:
        """Channels of the space the diffusion runs in."""
        return 3 if self.space == "low_band" else self.cell_channels

    @property
    def condition_channels(self) -> int:
        """The crop's encoding, and with residual 'analytic' the analytic base's after it."""
        return self.cell_channels * (2 if self.residual == "analytic" else 1)

    @property
    def grid(self) -> int:
        return self.image_size // self.patch

    @classmethod
    def from_dict(cls, values: dict) -> "DenoiserConfig":
        return config_from_dict(cls, values)

    def to_dict(self) -> dict:
        return config_to_dict(self)


def encode(images: torch.Tensor, patch: int) -> torch.Tensor:
    """(B, 3, H, W) sRGB in [0, 1] → (B, 3·p², H/p, W/p) in [-1, 1]: lossless space-to-depth."""
    return F.pixel_unshuffle(images * 2.0 - 1.0, patch)


def decode(z: torch.Tensor, patch: int) -> torch.Tensor:
    return ((F.pixel_shuffle(z, patch) + 1.0) / 2.0).clamp(0.0, 1.0)


class ConditionalDenoiser(nn.Module):
    """z0_hat = net([zt, c], t) (+ the residual's base). A zero condition means 'unconditional'
    (classifier-free guidance). With residual 'analytic', c is condition(crop, base): both encodings."""

    def __init__(self, config: DenoiserConfig):
        super().__init__()
        from diffusers import UNet2DModel
        self.config = config
        c = config.channels
        down = tuple("AttnDownBlock2D" if a else "DownBlock2D" for a in config.attention_levels)
        up = tuple("AttnUpBlock2D" if a else "UpBlock2D" for a in reversed(config.attention_levels))
        self.unet = UNet2DModel(sample_size=config.grid, in_channels=c + config.condition_channels, out_channels=c,
                                block_out_channels=tuple(config.block_out_channels),
                                layers_per_block=config.layers_per_block, down_block_types=down,
                                up_block_types=up, attention_head_dim=32, norm_num_groups=32,
                                num_train_timesteps=config.num_train_timesteps)
        with torch.no_grad():                    # the condition's input weights start at zero
            self.unet.conv_in.weight[:, c:].zero_()
        if config.residual not in ("none", "analytic"):
            raise ValueError(f"residual must be 'none' or 'analytic', not '{config.residual}'")
        if config.prediction_type != "sample":
            raise ValueError(f"prediction_type must be 'sample' (the network predicts z0), not "
                             f"'{config.prediction_type}'")
        if config.residual != "none":
            with torch.no_grad():                # start at z0_hat = the base
                self.unet.conv_out.weight.zero_()
                self.unet.conv_out.bias.zero_()
        if config.process not in ("ddpm", "residual_shift"):
            raise ValueError(f"process must be 'ddpm' or 'residual_shift', not '{config.process}'")
        if config.space not in ("pixels", "low_band"):
            raise ValueError(f"space must be 'pixels' or 'low_band', not '{config.space}'")
        if config.space == "low_band" and config.residual != "analytic":
            raise ValueError("space 'low_band' keeps the analytic base's high band: it needs residual 'analytic'")
        if config.low_band_cutoff and (config.space != "low_band" or config.kind != "texture"):
            raise ValueError("low_band_cutoff is for texture models in space 'low_band' (a periodic correction)")
        if config.base_extent not in ("tile", "crop"):
            raise ValueError(f"base_extent must be 'tile' or 'crop', not '{config.base_extent}'")
        if config.base_extent == "crop" and (config.residual != "analytic" or config.kind != "texture"):
            raise ValueError("base_extent 'crop' repeats the analytic texture tile: it needs residual 'analytic' "
                             "and kind 'texture'")
        if config.process == "residual_shift" and config.residual == "none":
            raise ValueError("process 'residual_shift' ends at the residual's base: it needs residual 'analytic'")
        self.circular_convs = make_conv2d_circular(self.unet) if config.kind == "texture" else 0
        self.unet.conv_in = SplitInputConv.adopt(self.unet.conv_in, leading=c)   # condition_share.py

    def forward(self, zt: torch.Tensor, t: torch.Tensor, c: torch.Tensor,
                base_from: torch.Tensor | None = None, share: torch.Tensor | None = None) -> torch.Tensor:
        """base_from: the condition the residual's base comes from, when the network's own condition c is
        dropped (zeros) for classifier-free guidance: the base stays, only the network loses sight of the
        crop, so guidance extrapolates what the network does with the crop, not the crop's contrast.
        share: condition_share(c), when a sampler has computed it once for all its steps."""
        if share is None:
            out = self.unet(torch.cat([zt, c], dim=1), t).sample
        else:
            with self.unet.conv_in.sharing(share):
                out = self.unet(zt, t).sample
        if self.config.residual != "none":
            out = out + self.base(c if base_from is None else base_from)
        return out

    def condition_share(self, c: torch.Tensor) -> torch.Tensor:
        """The condition's part of the first convolution (condition_share.py): the same at every step."""
        return self.unet.conv_in.condition_share(c)

    def condition(self, crop: torch.Tensor, analytic: torch.Tensor | None = None) -> torch.Tensor:
        """The network's condition from the encoded crop (and, residual 'analytic', the encoded analytic base)."""
        if self.config.residual != "analytic":
            return crop
        if analytic is None:
            raise ValueError("a residual-on-analytic model needs the analytic base of its crop (analytic_base.py)")
        return torch.cat([crop, analytic], dim=1)

    def base(self, c: torch.Tensor) -> torch.Tensor:
        """The residual's base for condition c: the analytic base that condition() put after the crop."""
        analytic = c[:, self.config.cell_channels:]
        return cell_means(analytic) if self.config.space == "low_band" else analytic

    def encode_target(self, images: torch.Tensor) -> torch.Tensor:
        """(B, 3, H, W) sRGB in [0, 1] → the space the diffusion runs in (z0 for a training target)."""
        z = encode(images, self.config.patch)
        return cell_means(z) if self.config.space == "low_band" else z

    def training_target(self, images: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        """z0 for training: the target's encoding; with a low-band cutoff, the base's low band plus the
        smooth part of the target's difference from it (what to_images applies)."""
        z = self.encode_target(images)
        if self.config.low_band_cutoff:
            base = self.base(c)
            z = base + smooth(z - base, self.config.low_band_cutoff)
        return z

    def to_images(self, z: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        """z in the model's space (and the condition it was sampled with) → (B, 3, H, W) sRGB in [0, 1]."""
        p = self.config.patch
        if self.config.space == "low_band":
            merged = merge(z, c[:, self.config.cell_channels:], p, wrap=self.config.kind == "texture",
                           cutoff=self.config.low_band_cutoff)
            return ((merged + 1.0) / 2.0).clamp(0.0, 1.0)
        return decode(z, p)


def make_scheduler(config: DenoiserConfig):
    """DDIM with trailing timesteps, so the first of 20 sampling steps starts at the last training step; or,
    for process 'residual_shift', that process's schedule."""
    if config.process == "residual_shift":
        from .residual_shift import ResidualShiftSchedule
        return ResidualShiftSchedule(steps=config.shift_steps, kappa=config.shift_kappa,
                                     num_train_timesteps=config.num_train_timesteps)
    from diffusers import DDIMScheduler
    return DDIMScheduler(num_train_timesteps=config.num_train_timesteps, beta_schedule=config.beta_schedule,
                         prediction_type=config.prediction_type, clip_sample=False, set_alpha_to_one=False,
                         timestep_spacing="trailing")


def parameter_count(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())
