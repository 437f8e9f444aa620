"""Pseudo-BRDF parameter draws of the FabricDiffusion paper.

Sec. 3.2 "Scaling up training data with Pseudo-BRDF materials": the 100k colour-only textile images
become materials whose albedo is the image, whose normal map is flat, and whose roughness and metallic
maps are uniform values drawn per material:

* roughness ~ N(0.708, 0.193^2), where 0.708 and 0.193 are the population mean and standard deviation
  of the mean roughness of the real fabric BRDF dataset. The paper does not say what happens outside
  [0, 1]; roughness must lie there, so draws are clipped (not re-drawn), which puts about 6.5 % of the
  mass exactly at 1 and a negligible 0.01 % at 0.
* metallic = max(beta, 0), beta ~ U(-0.05, 0.05): exactly 0 half of the time, otherwise U(0, 0.05).

Supplementary "Logos and prints dataset": the prints get roughness ~ U(0.4, 0.7), metallic ~ U(0, 0.3)
and a flat normal map.

Each function takes a ``numpy.random.Generator`` and returns one Python float.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "TEXTILE_ROUGHNESS_MEAN",
    "TEXTILE_ROUGHNESS_STD",
    "TEXTILE_METALLIC_LOW",
    "TEXTILE_METALLIC_HIGH",
    "PRINT_ROUGHNESS_LOW",
    "PRINT_ROUGHNESS_HIGH",
    "PRINT_METALLIC_LOW",
    "PRINT_METALLIC_HIGH",
    "textile_roughness",
    "textile_metallic",
    "print_roughness",
    "print_metallic",
]

# Textile (colour-only) images, Sec. 3.2
TEXTILE_ROUGHNESS_MEAN = 0.708
TEXTILE_ROUGHNESS_STD = 0.193
TEXTILE_METALLIC_LOW = -0.05    # metallic = max(U(LOW, HIGH), 0)
TEXTILE_METALLIC_HIGH = 0.05

# Prints and logos, Supplementary "Logos and prints dataset"
PRINT_ROUGHNESS_LOW = 0.4
PRINT_ROUGHNESS_HIGH = 0.7
PRINT_METALLIC_LOW = 0.0
PRINT_METALLIC_HIGH = 0.3


def textile_roughness(rng: np.random.Generator) -> float:
    """Uniform roughness of a pseudo-BRDF textile: N(0.708, 0.193^2) clipped to [0, 1]."""
    return float(np.clip(rng.normal(TEXTILE_ROUGHNESS_MEAN, TEXTILE_ROUGHNESS_STD), 0.0, 1.0))


def textile_metallic(rng: np.random.Generator) -> float:
    """Uniform metallic of a pseudo-BRDF textile: max(U(-0.05, 0.05), 0)."""
    return max(float(rng.uniform(TEXTILE_METALLIC_LOW, TEXTILE_METALLIC_HIGH)), 0.0)


def print_roughness(rng: np.random.Generator) -> float:
    """Uniform roughness of a print: U(0.4, 0.7)."""
    return float(rng.uniform(PRINT_ROUGHNESS_LOW, PRINT_ROUGHNESS_HIGH))


def print_metallic(rng: np.random.Generator) -> float:
    """Uniform metallic of a print: U(0, 0.3)."""
    return float(rng.uniform(PRINT_METALLIC_LOW, PRINT_METALLIC_HIGH))
