"""The analytic backend's result as the compact model's starting point (DenoiserConfig.residual='analytic').

Why: the analytic backend already gets most of a print right, so a network that corrects its result (a mask
edge cut in the wrong place, a fabric thread kept, shading left on the print, a colour off) has less to learn
than one that draws the whole print from noise. The network sees the crop and the analytic result; its z0
estimate is that result plus its output. For textures the analytic tile (delit, lattice-rectified, tileable)
is resized periodically to the model's size, and training targets are rolled to its phase rather than the
crop's. (How the print and texture runs on it scored: docs/experiments.md.)

The base is computed with numpy and OpenCV outside the network (on the unflipped crop, then flipped with the
rest of the training unit: the flipped base stands for the flipped crop's, which the analytic steps would
give up to their choice of phase) and cached per pair, in memory and beside the shards (BaseCache), so each
pair pays its 30-65 ms once per version of the analytic code.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from common.atomic_files import atomic_path


EXTENTS = ("tile", "crop")


def analytic_base(crop: np.ndarray, kind: str, size: int, extent: str = "tile") -> np.ndarray:
    """size x size x 3 float32 in [0, 1]: the analytic backend's first candidate for the crop at the model's
    size (a texture tile resized with wrap-around filtering, so it still tiles)."""
    return analytic_base_and_details(crop, kind, size, extent)[0]


def repeats_to_cover(tile_fraction) -> tuple[int, int]:
    """(nx, ny): whole repeats of a tile covering tile_fraction of the crop that come closest to the crop."""
    return tuple(max(1, int(round(1.0 / max(float(f), 1e-6)))) for f in tile_fraction)


def analytic_base_and_details(crop: np.ndarray, kind: str, size: int, extent: str = "tile",
                              photo_white: float | None = None) -> tuple[np.ndarray, dict]:
    """The base and the analytic backend's details for it: a model that corrects the analytic tile keeps its
    layout, so the tile's extent in the crop (tile_fraction, which the tile-size estimate needs) carries over.

    extent 'crop' (textures): the tile repeated the whole number of times that comes closest to the crop's
    extent, then resized to size. The analytic tile is often a few lattice cells, a quarter to three quarters
    of the crop (first 128 test pairs: median 0.49), so at 'tile' the base shows the pattern magnified about
    twice against a target that spans about one crop, and a target rolled into register with it
    (--align-targets) still disagrees everywhere but at one point; at 'crop' the scales agree to within
    the rounding. tile_fraction then becomes the repeated tile's. photo_white: the crop's (read from the
    photo by the pipeline), as the analytic backend takes it; None: the backend's own (training bases)."""
    if extent not in EXTENTS:
        raise ValueError(f"extent must be one of {EXTENTS}, not '{extent}'")
    import cv2
    from ..backends.analytic import AnalyticBackend
    from ..lattice import resize_periodic
    x = np.clip(np.asarray(crop, np.float32)[:, :, :3], 0.0, 1.0)
    if x.shape[:2] != (size, size):
        x = cv2.resize(x, (size, size), interpolation=cv2.INTER_AREA if max(x.shape[:2]) > size else cv2.INTER_CUBIC)
    light = {} if photo_white is None else {"photo_white": float(photo_white)}
    candidates, details = AnalyticBackend().flatten(x, kind=kind, samples=1, seed=0, **light)
    out = np.asarray(candidates[0], np.float32)[:, :, :3]
    if kind == "texture" and extent == "crop":
        nx, ny = repeats_to_cover(details["tile_fraction"])
        out = np.tile(out, (ny, nx, 1))
        details = {**details, "tile_fraction": [float(nx * details["tile_fraction"][0]),
                                                float(ny * details["tile_fraction"][1])], "repeats": [nx, ny]}
    if out.shape[:2] != (size, size):
        out = resize_periodic(out, (size, size)) if kind == "texture" else cv2.resize(out, (size, size),
                                                                                   interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(np.clip(out, 0.0, 1.0), dtype=np.float32), details


class BaseCache:
    """Analytic bases of training pairs by pair key, as float16 (a 256² base is 384 KB): 7000 pairs ≈ 2.7 GB.

    folder: also kept on disk (one .npy per pair, written atomically), so the next run on the same pairs
    reads them instead of paying the first epoch's 50-65 ms per pair again (7-9 minutes for 8000 pairs on
    2 cores). fingerprint() names the folder, so a change to the analytic code starts a new one. A folder
    that cannot be written (read-only data) leaves the cache in memory, with one message."""

    def __init__(self, kind: str, size: int, extent: str = "tile", folder=None, print_fn=print):
        self.kind, self.size, self.extent = kind, int(size), extent
        self._bases: dict[str, np.ndarray] = {}
        self.folder = None if folder is None else Path(folder)
        self._print = print_fn
        self.read = self.computed = 0

    def __call__(self, key: str, crop: np.ndarray) -> np.ndarray:
        base = self._bases.get(key)
        if base is None:
            base = self._from_disk(key)
            if base is None:
                base = analytic_base(crop, self.kind, self.size, self.extent).astype(np.float16)
                self.computed += 1
                self._to_disk(key, base)
            self._bases[key] = base
        return base.astype(np.float32)

    def __len__(self) -> int:
        return len(self._bases)

    def _path(self, key: str) -> Path:
        return self.folder / (key.replace("/", "__") + ".npy")

    def _from_disk(self, key: str):
        if self.folder is None:
            return None
        try:
            base = np.load(self._path(key), allow_pickle=False)
        except (OSError, ValueError, EOFError):       # missing, or damaged: computed again
            return None
        if base.shape != (self.size, self.size, 3) or base.dtype != np.float16:
            return None
        self.read += 1
        return base

    def _to_disk(self, key: str, base: np.ndarray) -> None:
        if self.folder is None:
            return
        path = self._path(key)
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            with atomic_path(path) as tmp, open(tmp, "wb") as f:
                np.save(f, base, allow_pickle=False)
        except OSError as error:
            self._print(f"analytic bases kept in memory only: cannot write {self.folder} ({error})")
            self.folder = None


def fingerprint() -> str:
    """12 hex digits of the sources the analytic base comes from (the inference package's top-level modules,
    the analytic backend and this file): a cache folder named by it is never read by changed code."""
    root = Path(__file__).resolve().parents[1]
    files = sorted(root.glob("*.py")) + [root / "backends" / "analytic.py", Path(__file__).resolve()]
    digest = hashlib.sha256()
    for f in files:
        digest.update(f.name.encode() + b"\0" + f.read_bytes())
    return digest.hexdigest()[:12]


def cache_folder(data, kind: str, size: int, extent: str) -> Path:
    """Where the bases of the pairs in a synth folder are kept: beside its shards."""
    return Path(data) / "analytic_bases" / f"{kind}-{size}-{extent}-{fingerprint()}"
