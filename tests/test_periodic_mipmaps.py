"""A tile's mipmaps are filtered on the torus: a pattern too fine for a level leaves no alias there, a smooth one
is kept where GL samples it, and the viewport's textures carry those levels."""

import numpy as np
import pytest

from renderer.periodic_mipmaps import MAX_SIDE, level_sizes, mip_levels


def _u8(a):
    return np.round(np.clip(a, 0, 1) * 255).astype(np.uint8)


def test_level_sizes_are_gls():
    assert level_sizes(128, 134) == [(64, 67), (32, 33), (16, 16), (8, 8), (4, 4), (2, 2), (1, 1)]
    assert level_sizes(5, 1) == [(2, 1), (1, 1)]


def test_a_pattern_too_fine_for_a_level_leaves_no_alias():
    """Stripes of 2.46 texels (26 per 64-texel tile): above level 1's Nyquist. The box filter keeps them as a
    slow beat; the torus filter leaves level 1 flat at the stripes' mean."""
    x = np.arange(64)
    stripes = np.tile((0.5 + 0.4 * np.sin(2 * np.pi * x * 26 / 64))[None, :, None], (64, 1, 4))
    level1 = mip_levels(_u8(stripes), srgb=False)[0] / 255.0
    box = stripes.reshape(32, 2, 32, 2, 4).mean(axis=(1, 3))
    assert box.std() > 0.05
    assert level1.std() < 0.005
    assert abs(level1.mean() - 0.5) < 0.01


def test_a_smooth_pattern_is_kept_at_the_coarse_texel_centres():
    """A pattern well below Nyquist comes out as itself, sampled at texel i's centre (i + 0.5) / m, on levels
    of even and odd sizes alike."""
    h, w = 134, 128
    f = lambda u, v: 0.5 + 0.3 * np.sin(2 * np.pi * (2 * u + v)) * np.cos(2 * np.pi * v)
    v, u = (np.mgrid[0:h, 0:w] + 0.5) / np.array([h, w])[:, None, None]
    image = np.repeat(f(u, v)[..., None], 4, axis=2)
    for (m_x, m_y), level in zip(level_sizes(w, h)[:3], mip_levels(_u8(image), srgb=False)):
        cv, cu = (np.mgrid[0:m_y, 0:m_x] + 0.5) / np.array([m_y, m_x])[:, None, None]
        assert level.shape == (m_y, m_x, 4)
        assert np.abs(level[..., 0] / 255.0 - f(cu, cv)).max() < 0.02


def test_srgb_levels_average_light_not_codes():
    """A black and white checker of single texels: its first level is the mean of the light, sRGB 0.735,
    not the mean of the codes (0.5)."""
    checker = ((np.arange(16)[:, None] + np.arange(16)[None, :]) % 2).astype(np.float64)
    texels = _u8(np.repeat(checker[..., None], 4, axis=2))
    level1 = mip_levels(texels, srgb=True)[0] / 255.0
    assert np.allclose(level1[..., :3], 0.735, atol=0.01)
    assert np.allclose(level1[..., 3], 0.5, atol=0.01)     # alpha is stored linear


@pytest.mark.parametrize("lazy", [False, True])
def test_the_viewports_tiles_carry_the_torus_levels(renderer, lazy):
    from renderer.material import Material
    x = np.arange(64)
    stripes = np.tile((0.5 + 0.4 * np.sin(2 * np.pi * x * 26 / 64))[None, :, None], (64, 1, 3)).astype(np.float32)
    stripes[..., 2] = 1.0                                  # a normal map of fine ribs across u
    renderer.lazy_mipmaps = lazy
    textures = renderer._textures_for(Material("ribs", np.full((64, 64, 3), 0.5, np.float32), normal=stripes))
    if lazy:
        renderer.build_pending_mipmaps()
    level1 = np.frombuffer(textures.normal_metallic.read(level=1), np.uint8).reshape(32, 32, 4)
    assert level1[..., 0].std() < 2.0                      # codes: flat, where a 2x2 box beats
    assert not renderer._periodic_sources


def test_large_maps_keep_the_gpus_mipmaps(renderer):
    from renderer.material import Material
    big = np.full((MAX_SIDE + 2, 8, 3), 0.5, np.float32)
    renderer._textures_for(Material("tall", big))
    assert not renderer._periodic_sources
