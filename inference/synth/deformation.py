"""Procedural cloth deformations, so one garment mesh yields many distortions of the same fabric.

Two effects, both smooth and deterministic per seed: wrinkles (a few travelling sine folds of 2-12 cm
wavelength displaced along the normal, sharper on one side like real folds) and a bend (the garment leans and
bows a little about a horizontal axis, as on a body in motion or a hanger). UVs and panels are kept, so tile
sizes in centimetres stay those of the flat pattern, as with real cloth.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from renderer.garment import Garment, vertex_normals, vertex_tangents


@dataclass(frozen=True)
class DeformationConfig:
    folds: tuple[int, int] = (3, 7)                 # number of fold directions, inclusive range
    wavelength_cm: tuple[float, float] = (2.5, 12.0)
    amplitude_fraction: tuple[float, float] = (0.04, 0.12)   # of the wavelength: deep folds look like cloth
    bend_deg: tuple[float, float] = (-12.0, 12.0)   # lean/bow about the horizontal axis, over the height
    twist_deg: tuple[float, float] = (-8.0, 8.0)    # about the vertical axis, over the height


def deform_garment(garment: Garment, seed: int, config: DeformationConfig = DeformationConfig(),
                   strength: float = 1.0) -> Garment:
    """A copy of the garment with wrinkles and a bend; strength 0 returns the mesh unchanged."""
    rng = np.random.default_rng(seed)
    p = garment.positions.astype(np.float64)
    n = garment.normals.astype(np.float64)
    lo, hi = p.min(axis=0), p.max(axis=0)
    height = max(hi[1] - lo[1], 1e-6)

    # Wrinkles: sum of folds along random directions; |sin|-shaped so ridges are narrower than valleys.
    displacement = np.zeros(len(p))
    for _ in range(int(rng.integers(config.folds[0], config.folds[1] + 1))):
        direction = rng.normal(size=3)
        direction[1] *= 0.5                          # gravity: folds run mostly across the height
        direction /= np.linalg.norm(direction)
        wavelength = rng.uniform(*config.wavelength_cm) / 100.0
        amplitude = rng.uniform(*config.amplitude_fraction) * wavelength
        phase = rng.uniform(0, 2 * np.pi)
        # Folds fade in and out over the garment instead of covering all of it.
        centre = lo + rng.uniform(0, 1, 3) * (hi - lo)
        reach = rng.uniform(0.15, 0.5) * np.linalg.norm(hi - lo)
        envelope = np.exp(-np.sum((p - centre) ** 2, axis=1) / (2 * reach ** 2))
        wave = np.sin(2 * np.pi * (p @ direction) / wavelength + phase)
        displacement += amplitude * envelope * (np.abs(wave) * 2 - 1)
    q = p + strength * displacement[:, None] * n

    # Bend about the horizontal (x) axis and twist about y, both growing with height from the bottom.
    t = (q[:, 1] - lo[1]) / height
    bend = np.radians(rng.uniform(*config.bend_deg)) * strength * t
    twist = np.radians(rng.uniform(*config.twist_deg)) * strength * t
    centre = (lo + hi) / 2
    y, z = q[:, 1] - lo[1], q[:, 2] - centre[2]
    q[:, 1], q[:, 2] = lo[1] + y * np.cos(bend) - z * np.sin(bend), centre[2] + y * np.sin(bend) + z * np.cos(bend)
    x, z = q[:, 0] - centre[0], q[:, 2] - centre[2]
    q[:, 0], q[:, 2] = centre[0] + x * np.cos(twist) + z * np.sin(twist), centre[2] - x * np.sin(twist) + z * np.cos(twist)

    faces = garment.faces.astype(np.int64)
    normals = vertex_normals(q, faces)
    tangents = vertex_tangents(q, normals, garment.uvs.astype(np.float64), faces)
    return replace(garment, positions=q.astype(np.float32), normals=normals.astype(np.float32),
                   tangents=tangents.astype(np.float32))
