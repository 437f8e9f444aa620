"""Residual shifting (Yue et al., "ResShift", NeurIPS 2023): a diffusion process that ends at the model's
base (the analytic result) plus a little noise instead of at pure noise, sampled in the same few steps it
was trained on.

Why: a DDPM model trained on zt built from the true flat texture but sampled from its base noised part-way
never sees those inputs in training, and its samples come out worse than its own base. Here the first
sampling step gets exactly what training fed it, z_T = base + κ·√η_T·ε, and every later step a draw of the same
forward process, given the model's estimate of z0.

Forward, t = 1..T, η_t rising from η_1 ≈ 0 to η_T ≈ 1, base b:
    z_t = z0 + η_t · (b − z0) + κ · √η_t · ε
Reverse, for any s < t (the walk from z0 to b is Gaussian in η, so skipping steps is exact):
    z_s ~ N( (η_s/η_t) · z_t + (1 − η_s/η_t) · ẑ0,  κ² · (η_s/η_t) · (η_t − η_s) )
with ẑ0 the network's z0 estimate; at s = 0 (η_0 = 0) the result is ẑ0 itself.

Code indexes steps 0..T−1 for t = 1..T. The network gets z_t / √(κ²η_t + 1) (ResShift's input
normalisation) and a timestep spread over the UNet's embedding range.
"""

from __future__ import annotations

import math

import torch


class ResidualShiftSchedule:
    def __init__(self, steps: int = 20, kappa: float = 0.5, min_noise: float = 0.04, eta_last: float = 0.99,
                 power: float = 0.3, num_train_timesteps: int = 1000):
        if steps < 2:
            raise ValueError(f"a residual-shift schedule needs at least 2 steps, not {steps}")
        self.steps, self.kappa, self.num_train_timesteps = int(steps), float(kappa), int(num_train_timesteps)
        # ResShift's schedule: √η geometric in ((t−1)/(T−1))^power from κ√η_1 = min_noise to η_T = eta_last.
        sqrt_first = min(min_noise / kappa, math.sqrt(eta_last) * 0.5)
        frac = (torch.arange(steps, dtype=torch.float64) / (steps - 1)) ** power
        sqrt_eta = sqrt_first * (math.sqrt(eta_last) / sqrt_first) ** frac
        self.etas = (sqrt_eta ** 2).float()                                       # (T,), index 0 = t 1

    def _eta(self, t: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
        return self.etas[t.long().cpu()].to(like.device).view(-1, 1, 1, 1)

    def add_noise(self, z0: torch.Tensor, base: torch.Tensor, noise: torch.Tensor, t: torch.Tensor):
        eta = self._eta(t, z0)
        return z0 + eta * (base - z0) + self.kappa * eta.sqrt() * noise

    def start(self, base: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        """z_T: where sampling begins."""
        last = torch.full((base.shape[0],), self.steps - 1, dtype=torch.long)
        return self.add_noise(base, base, noise, last)

    def model_input(self, zt: torch.Tensor, t: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(z_t scaled to about unit spread, the timestep the UNet's embedding sees)."""
        eta = self._eta(t, zt)
        embed = ((t.float() + 1) / self.steps * (self.num_train_timesteps - 1)).round().long().to(zt.device)
        return zt / (self.kappa ** 2 * eta + 1).sqrt(), embed

    def timesteps(self, steps: int) -> list[int]:
        """`steps` step indices from T−1 down to 0, evenly spread (all of them when steps = T)."""
        steps = max(1, min(int(steps), self.steps))
        if steps == 1:
            return [self.steps - 1]
        return sorted({round(i * (self.steps - 1) / (steps - 1)) for i in range(steps)}, reverse=True)

    def step(self, z0_hat: torch.Tensor, zt: torch.Tensor, t: int, s: int | None,
             generator: torch.Generator | None = None) -> torch.Tensor:
        """z_s from z_t and the z0 estimate (s None: the end, z0_hat)."""
        if s is None:
            return z0_hat
        eta_t, eta_s = float(self.etas[t]), float(self.etas[s])
        ratio = eta_s / eta_t
        mean = ratio * zt + (1 - ratio) * z0_hat
        std = self.kappa * math.sqrt(ratio * (eta_t - eta_s))
        noise = torch.randn(zt.shape, generator=generator).to(zt.device)
        return mean + std * noise
