import os
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
SHARED = ROOT.parent / "shared" / "data"


@pytest.fixture(scope="session")
def gl_ctx():
    from renderer.context import create_headless_context

    ctx = create_headless_context()
    yield ctx
    ctx.release()


@pytest.fixture()
def renderer(gl_ctx):
    from renderer.scene_renderer import GarmentRenderer

    r = GarmentRenderer(gl_ctx, 256, 256)
    yield r
    r.release()


def checker(size_px: int, squares: int, a=(0.0, 0.0, 0.0), b=(1.0, 1.0, 1.0)) -> np.ndarray:
    """squares x squares checker of size_px: one tile of a pattern whose period is the tile (squares even)."""
    idx = (np.arange(size_px) * squares // size_px)
    mask = (idx[:, None] + idx[None, :]) % 2 == 0
    return np.where(mask[:, :, None], np.asarray(a, np.float32), np.asarray(b, np.float32)).astype(np.float32)
