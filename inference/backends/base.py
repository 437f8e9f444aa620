"""The one thing every flattening backend does: a rectified crop in, n flat candidates out."""

from __future__ import annotations

from typing import Protocol

import numpy as np

from ..extraction import CancelToken, ProgressFn


class FlattenBackend(Protocol):
    name: str

    def flatten(self, crop: np.ndarray, *, kind: str, samples: int, seed: int, steps: int, guidance: float,
                progress: ProgressFn, cancel: CancelToken) -> tuple[list[np.ndarray], dict]:
        """crop: HxWx3 float32 sRGB in [0, 1] at its native (capped) resolution. Returns the candidates
        (HxWx3 float32 sRGB; for kind='print' the print on black) and a dict of details, including
        'confidence' in [0, 1] where the backend can judge it."""
        ...
