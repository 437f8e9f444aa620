"""Pseudo-BRDF draws of the paper (Sec. 3.2 and the prints appendix) against their distributions."""

import numpy as np
import pytest
from scipy import stats

from inference.synth import pseudo_brdf as pb

N = 20_000


def _draw(fn, seed, n=N):
    rng = np.random.default_rng(seed)
    return np.array([fn(rng) for _ in range(n)])


def _clipped_normal_moments(mu, sigma, lo=0.0, hi=1.0):
    """Mean and std of clip(X, lo, hi), X ~ N(mu, sigma^2) (mass beyond the bounds sits on them)."""
    a, b = (lo - mu) / sigma, (hi - mu) / sigma
    pa, pb_ = stats.norm.cdf(a), stats.norm.cdf(b)
    fa, fb = stats.norm.pdf(a), stats.norm.pdf(b)
    mid = pb_ - pa
    m1 = mu * mid + sigma * (fa - fb) + lo * pa + hi * (1 - pb_)
    m2 = ((mu**2 + sigma**2) * mid + 2 * mu * sigma * (fa - fb) + sigma**2 * (a * fa - b * fb)
          + lo**2 * pa + hi**2 * (1 - pb_))
    return m1, np.sqrt(m2 - m1**2), pa, 1 - pb_


def test_constants_are_the_papers():
    assert (pb.TEXTILE_ROUGHNESS_MEAN, pb.TEXTILE_ROUGHNESS_STD) == (0.708, 0.193)
    assert (pb.TEXTILE_METALLIC_LOW, pb.TEXTILE_METALLIC_HIGH) == (-0.05, 0.05)
    assert (pb.PRINT_ROUGHNESS_LOW, pb.PRINT_ROUGHNESS_HIGH) == (0.4, 0.7)
    assert (pb.PRINT_METALLIC_LOW, pb.PRINT_METALLIC_HIGH) == (0.0, 0.3)


def test_returns_python_floats_and_is_deterministic():
    for fn in (pb.textile_roughness, pb.textile_metallic, pb.print_roughness, pb.print_metallic):
        a = fn(np.random.default_rng(3))
        assert type(a) is float
        assert a == fn(np.random.default_rng(3))


def test_clipped_moments_formula_matches_a_big_reference_sample():
    ref = np.clip(np.random.default_rng(12345).normal(0.708, 0.193, 2_000_000), 0, 1)
    m, s, p0, p1 = _clipped_normal_moments(0.708, 0.193)
    assert abs(ref.mean() - m) < 5e-4 and abs(ref.std() - s) < 5e-4
    assert abs((ref == 1).mean() - p1) < 1e-3


def test_textile_roughness_is_clipped_normal():
    x = _draw(pb.textile_roughness, 0)
    assert x.min() >= 0.0 and x.max() <= 1.0
    m, s, p0, p1 = _clipped_normal_moments(0.708, 0.193)
    # standard errors: std/sqrt(N) ~ 0.0013 for the mean, ~0.001 for the std
    assert abs(x.mean() - m) < 0.005
    assert abs(x.std() - s) < 0.004
    # clipped, not truncated or re-drawn: ~6.5 % of the draws sit exactly on 1
    assert abs((x == 1.0).mean() - p1) < 0.01
    assert p1 > 0.06
    assert (x == 0.0).mean() < 0.002
    # the interior follows the normal: KS on draws strictly inside (0, 1) against the truncated normal
    inner = x[(x > 0) & (x < 1)]
    a, b = (0 - 0.708) / 0.193, (1 - 0.708) / 0.193
    assert stats.kstest(inner, stats.truncnorm(a, b, loc=0.708, scale=0.193).cdf).pvalue > 0.01


def test_textile_metallic_half_zero_half_uniform():
    x = _draw(pb.textile_metallic, 1)
    assert x.min() == 0.0 and x.max() <= 0.05
    zero = (x == 0.0).mean()
    assert abs(zero - 0.5) < 0.02            # SE 0.0035
    pos = x[x > 0]
    assert stats.kstest(pos, stats.uniform(0, 0.05).cdf).pvalue > 0.01
    assert abs(pos.mean() - 0.025) < 0.001


def test_print_roughness_uniform():
    x = _draw(pb.print_roughness, 2)
    assert x.min() >= 0.4 and x.max() <= 0.7
    assert abs(x.mean() - 0.55) < 0.003      # SE 0.0006
    assert stats.kstest(x, stats.uniform(0.4, 0.3).cdf).pvalue > 0.01


def test_print_metallic_uniform():
    x = _draw(pb.print_metallic, 3)
    assert x.min() >= 0.0 and x.max() <= 0.3
    assert abs(x.mean() - 0.15) < 0.004
    assert stats.kstest(x, stats.uniform(0, 0.3).cdf).pvalue > 0.01


@pytest.mark.parametrize("fn", [pb.textile_roughness, pb.print_roughness, pb.print_metallic])
def test_not_a_constant(fn):
    assert np.std(_draw(fn, 4, 200)) > 0.01
