"""What goes into and comes out of one extraction: options, the result, progress and cancellation.

Plain dataclasses and numpy arrays so the app's worker thread, the CLI and the evaluation harness share one
call (inference.pipeline.extract) and nothing GL- or torch-shaped crosses the boundary.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np


KINDS = ("texture", "print")
BACKENDS = ("analytic", "compact", "official")
# Who estimates the PBR maps: 'auto' takes each map from the estimator that wins it on the Cycles dev set
# (inference.pipeline.estimate_pbr: analytic albedo; compact roughness, and the compact normal map where it
# refines the analytic relief, when installed).
PBR_ESTIMATORS = ("auto", "analytic", "compact")
# PBRMaps.estimator of a compact estimator whose normal map refines the analytic one (PBRConfig.normal_base):
# `auto` takes that normal map, where it keeps the analytic one beside a compact estimator trained to a flat map.
COMPACT_RELIEF = "compact, relief refined from analytic"
# How the analytic backend removes a texture crop's shading: 'analytic' (inference.delighting), 'learned' (the
# compact delighting network; an error where none is installed) or 'auto' (learned where installed).
DELIGHTINGS = ("auto", "analytic", "learned")

# progress(stage, done, total): stage is a short human label ("flatten", "pbr", ...), counts are steps.
ProgressFn = Callable[[str, int, int], None]


class Cancelled(Exception):
    """Raised inside a job when its CancelToken was cancelled; the job leaves nothing behind."""


class ExtractionError(ValueError):
    """Bad input or a backend that cannot run; the message is for the user."""


class CancelToken:
    """Thread-safe flag the UI sets and the job polls between steps."""

    def __init__(self):
        self._event = threading.Event()

    def cancel(self) -> None:
        self._event.set()

    @property
    def cancelled(self) -> bool:
        return self._event.is_set()

    def raise_if_cancelled(self) -> None:
        if self._event.is_set():
            raise Cancelled("cancelled")


def no_progress(stage: str, done: int, total: int) -> None:
    pass


@dataclass
class ExtractOptions:
    backend: str = "analytic"
    kind: str = "texture"            # 'texture' (tileable fabric) or 'print' (RGBA print/logo)
    samples: int = 3                 # candidates to return (the released recipe's default)
    seed: int = 0
    steps: int = 20                  # diffusion sampling steps
    guidance: float = 1.5            # image guidance scale
    checkpoint: Optional[str] = None  # folder with weights (official: the diffusers pipeline folders)
    pbr: bool = True                 # also estimate PBR maps for the chosen candidate
    normal_strength: float = 1.0
    pbr_estimator: str = "auto"      # PBR_ESTIMATORS
    delighting: str = "auto"         # DELIGHTINGS (the analytic backend's texture path)
    alpha_rule: str = "released"     # print alpha: 'released' or 'paper' (inference.print_alpha)
    alpha_threshold: float = 0.1
    max_crop_px: int = 1024          # the rectified crop's longer side is capped here
    # The photo's exposure: the linear level at which it shows a white diffuse surface (inference.flat_light).
    # A backend that keeps the crop's exposure (the analytic one) has its texture put in the flat render's
    # light with it; 1.0 leaves the texture at the photo's exposure. None: read from the photo, from the
    # garment's lit level over the crop's (where the garment mask is known), else PHOTO_WHITE.
    photo_white: Optional[float] = None
    # The linear RGB (any scale) that a grey or white surface shows in the photo: the photo is white balanced
    # by it before anything else (inference.white_balance). None: the photo's colours as they are.
    neutral: Optional[tuple] = None
    # The analytic backend's whole-crop sample closes its wrap-around with the photo's fabric past the box
    # (inference.surround); False: with the smooth field alone (the app's live preview, which must be quick).
    fabric_beyond: bool = True
    device: str = "auto"             # 'auto', 'cpu' or 'cuda'

    def __post_init__(self):
        if self.backend not in BACKENDS:
            raise ExtractionError(f"unknown backend '{self.backend}' (choose from {', '.join(BACKENDS)})")
        if self.pbr_estimator not in PBR_ESTIMATORS:
            raise ExtractionError(f"unknown PBR estimator '{self.pbr_estimator}' "
                                  f"(choose from {', '.join(PBR_ESTIMATORS)})")
        if self.delighting not in DELIGHTINGS:
            raise ExtractionError(f"unknown delighting '{self.delighting}' (choose from {', '.join(DELIGHTINGS)})")
        if self.kind not in KINDS:
            raise ExtractionError(f"unknown kind '{self.kind}' (choose from {', '.join(KINDS)})")
        if not 1 <= int(self.samples) <= 16:
            raise ExtractionError(f"samples must be between 1 and 16, not {self.samples}")
        if not 1 <= int(self.steps) <= 1000:
            raise ExtractionError(f"steps must be between 1 and 1000, not {self.steps}")
        if not np.isfinite(self.guidance) or self.guidance < 0:
            raise ExtractionError(f"guidance must be a finite number >= 0, not {self.guidance}")
        if not 0.0 < float(self.alpha_threshold) < 1.0:
            raise ExtractionError(f"alpha threshold must be in (0, 1), not {self.alpha_threshold}")
        if not np.isfinite(self.normal_strength) or not 0.0 <= self.normal_strength <= 100.0:
            raise ExtractionError(f"normal strength must be a finite number in [0, 100], not {self.normal_strength}")
        if not 16 <= int(self.max_crop_px) <= 8192:
            raise ExtractionError(f"max_crop_px must be between 16 and 8192, not {self.max_crop_px}")
        if self.photo_white is not None:
            try:
                white = float(self.photo_white)
            except (TypeError, ValueError):
                white = float("nan")
            if not np.isfinite(white) or not 0.05 <= white <= 4.0:
                raise ExtractionError(f"photo white must be a number in [0.05, 4], not {self.photo_white}")
        if self.neutral is not None:
            from .white_balance import neutral_gains
            neutral_gains(self.neutral)              # raises ExtractionError with the reason
        if int(self.seed) < 0:
            raise ExtractionError(f"seed must be a whole number >= 0, not {self.seed}")


@dataclass
class PBRMaps:
    """Tileable maps at the texture's size. albedo sRGB HxWx3, normal encoded HxWx3 (OpenGL, n*0.5+0.5),
    roughness/metallic/height HxW linear in [0, 1]."""
    albedo: np.ndarray
    normal: np.ndarray
    roughness: np.ndarray
    metallic: np.ndarray
    height: Optional[np.ndarray] = None
    estimator: str = "analytic"      # which estimator made them: 'analytic', 'compact' or 'auto: ...' (per map)


@dataclass
class TileScale:
    """Suggested physical size of one tile, from the garment silhouette (paper appendix C.3)."""
    width_cm: float
    height_cm: float
    sigma_cm: float                  # one-standard-deviation uncertainty of each side
    method: str = "silhouette"       # 'silhouette', 'silhouette_truncated' (garment cut by the photo edge) or 'default'
    garment_width_cm: float = 0.0


@dataclass
class Extraction:
    candidates: list                 # n flat textures, HxWx3 float32 sRGB in [0, 1] (prints: on black)
    chosen: int = 0
    pbr: Optional[PBRMaps] = None
    print_rgba: Optional[np.ndarray] = None   # HxWx4 float32, straight alpha, trimmed to the print's box
    tile_scale: Optional[TileScale] = None
    confidence: float = 0.0          # backend's own belief that the candidate tiles and is faithful, [0, 1]
    timings: dict = field(default_factory=dict)   # stage -> seconds
    crop: Optional[np.ndarray] = None             # the rectified crop the backend saw (sRGB float32)
    info: dict = field(default_factory=dict)      # backend details (lattice, periods, ...)

    @property
    def texture(self) -> np.ndarray:
        return self.candidates[self.chosen]
