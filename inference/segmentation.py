"""The garment's mask in a photo, with OpenCV's GrabCut (no learned weights).

Seeding:
- a user box: outside the box is definite background, inside is probable garment (GrabCut's rectangle mode);
- no box (product shots on a plain-ish background): the background colour is estimated from the photo's
  border. The border pixels are split in two colour clusters; when they differ, the background is the more
  uniform one (a studio backdrop is smoother than fabric with weave, shading and prints), so a garment that
  runs off the photo's edge is not mistaken for background. Border pixels of that colour are definite
  background, other pixels of that colour probable background, everything else probable garment.
- strokes refine either seed: (points, radius, is_foreground) painted as definite garment / background,
  then GrabCut runs again from the current labels (GC_INIT_WITH_MASK).

GrabCut runs at a reduced resolution (longer side `max_side`). One iteration is the default: on the sample
photos a second one changed under 0.1 % of the labels and took the silhouette a little further from the
mesh's. More iterations run one at a time and stop early when the labels stop changing. The result is cleaned (components much smaller than the largest are dropped, holes
not connected to the photo border are filled so prints and logos stay inside the garment) and upsampled
bilinearly.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Optional, Sequence

import cv2
import numpy as np

from inference.extraction import ExtractionError

Stroke = tuple  # (points: sequence of (x, y) photo pixels, radius_px: float, is_foreground: bool)

KEEP_COMPONENT_FRACTION = 0.10   # keep garment components at least this share of the largest one
MIN_BG_TOLERANCE = 10.0          # 8-bit RGB distance under which a pixel matches the background colour
BG_TOLERANCE_SIGMAS = 3.0
CONVERGED_FRACTION = 0.001       # stop iterating when fewer than this share of pixels change label
BORDER_FRACTION = 0.01           # width of the border ring used to estimate the background colour
WINDOW_MARGIN = 0.06             # background margin around the garment-like labels that GrabCut works on
FAR_BACKGROUND = 0.02            # backdrop-coloured pixels this far (share of the longer side) from any
                                 # garment-like pixel are definite background


@dataclass
class SegmentationInfo:
    seconds: float = 0.0
    iterations_run: int = 0
    work_size: tuple = (0, 0)            # (width, height) GrabCut ran at
    seed: str = ""                       # 'box', 'auto-background-colour' or 'auto-centre'
    background_rgb8: Optional[tuple] = None
    touches_border: dict = field(default_factory=dict)   # side -> share of that side covered by the garment
    changed: list = field(default_factory=list)          # pixels that changed label in each iteration
    window: tuple = (0, 0, 0, 0)                         # (x, y, w, h) GrabCut ran on, in work pixels


class GarmentSegmenter:
    """Interactive GrabCut session: segment once, then refine with strokes keeping the current labels."""

    def __init__(self, image: np.ndarray, seed_box=None, iterations: int = 1, max_side: int = 640):
        image = _as_rgb(image)
        self.full_h, self.full_w = image.shape[:2]
        if max_side < 32:
            raise ExtractionError(f"max_side must be at least 32 px, not {max_side}")
        if not 1 <= int(iterations) <= 50:
            raise ExtractionError(f"iterations must be between 1 and 50, not {iterations}")
        self.iterations = int(iterations)
        self.scale = min(1.0, max_side / max(self.full_w, self.full_h))
        if self.scale < 1.0:
            # reduced first and converted to 8 bits after: a float photo is converted at a sixth of its pixels
            w = max(1, int(round(self.full_w * self.scale)))
            h = max(1, int(round(self.full_h * self.scale)))
            image = cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA)
        self.small = _to_rgb8(image)
        self.info = SegmentationInfo(work_size=(self.small.shape[1], self.small.shape[0]))
        self._bgd = np.zeros((1, 65), np.float64)
        self._fgd = np.zeros((1, 65), np.float64)
        self._assumed_background: Optional[np.ndarray] = None    # definite background until a refinement
        self._gc = self._seed(seed_box)
        self._mask: Optional[np.ndarray] = None

    # ---- public ---------------------------------------------------------------------------------------

    def run(self, iterations: Optional[int] = None) -> np.ndarray:
        """Segment from the seed; returns the HxW bool mask at full resolution."""
        t0 = time.perf_counter()
        self._grabcut(iterations or self.iterations)
        self._mask = self._finish()
        self.info.seconds = time.perf_counter() - t0
        return self._mask

    def refine(self, strokes: Sequence[Stroke], iterations: Optional[int] = None) -> np.ndarray:
        """Paint strokes as definite garment/background and re-run GrabCut from the current labels."""
        t0 = time.perf_counter()
        if self._assumed_background is not None:
            self._gc[self._assumed_background & (self._gc == cv2.GC_BGD)] = cv2.GC_PR_BGD
            self._assumed_background = None
        self._paint(strokes)
        self._grabcut(iterations or self.iterations)
        self._mask = self._finish()
        self.info.seconds = time.perf_counter() - t0
        return self._mask

    @property
    def mask(self) -> Optional[np.ndarray]:
        return self._mask

    # ---- seeding --------------------------------------------------------------------------------------

    def _seed(self, seed_box) -> np.ndarray:
        h, w = self.small.shape[:2]
        gc = np.full((h, w), cv2.GC_PR_BGD, np.uint8)
        if seed_box is not None:
            x0, y0, x1, y1 = _box_bounds(seed_box, self.full_w, self.full_h)
            s = self.scale
            bx0, by0 = int(np.floor(x0 * s)), int(np.floor(y0 * s))
            bx1, by1 = int(np.ceil(x1 * s)), int(np.ceil(y1 * s))
            bx0, by0, bx1, by1 = max(bx0, 0), max(by0, 0), min(bx1, w), min(by1, h)
            if bx1 - bx0 < 2 or by1 - by0 < 2:
                raise ExtractionError("the garment box is too small to segment")
            if bx0 == 0 and by0 == 0 and bx1 == w and by1 == h:
                # a box covering the whole photo leaves no background sample: fall back to the colour seed
                return self._seed(None)
            inside = np.zeros((h, w), bool)
            inside[by0:by1, bx0:bx1] = True
            gc[:] = cv2.GC_BGD
            gc[inside] = cv2.GC_PR_FGD
            self.info.seed = "box"
            # inside the box, pixels of the (plain) background colour seen outside it start as probable
            # background: GrabCut then converges in a couple of iterations instead of peeling the box inwards
            img = self.small.astype(np.float32)
            bg_mean, bg_sigma = _background_colour(img[~inside])
            tol = max(MIN_BG_TOLERANCE, BG_TOLERANCE_SIGMAS * bg_sigma)
            near = _near_colour(img, bg_mean, tol) & inside
            if near.any() and (inside & ~near).any():
                gc[near] = cv2.GC_PR_BGD
                self.info.background_rgb8 = tuple(int(round(v)) for v in bg_mean)
            return gc
        img = self.small.astype(np.float32)
        b = max(2, int(round(BORDER_FRACTION * max(h, w))))
        ring = np.zeros((h, w), bool)
        ring[:b] = ring[-b:] = True
        ring[:, :b] = ring[:, -b:] = True
        bg_mean, bg_sigma = _background_colour(img[ring])
        tol = max(MIN_BG_TOLERANCE, BG_TOLERANCE_SIGMAS * bg_sigma)
        near = _near_colour(img, bg_mean, tol)
        garment_like = ~near
        if garment_like.sum() < 0.005 * h * w or near[ring].mean() < 0.05:
            # no usable background colour: classic centre seed
            gc[:] = cv2.GC_PR_BGD
            gc[ring] = cv2.GC_BGD
            gc[h // 6:h - h // 6, w // 6:w - w // 6] = cv2.GC_PR_FGD
            self.info.seed = "auto-centre"
            return gc
        gc[near] = cv2.GC_PR_BGD
        gc[garment_like] = cv2.GC_PR_FGD
        gc[ring & near] = cv2.GC_BGD
        # Backdrop far from anything garment-like is taken as certain for the first run: as definite
        # background it leaves GrabCut's graph cut less to decide (the labels come out the same on the samples,
        # in 12-15 % less time). A refinement gives it back, so a stroke can still claim a pale part there.
        far = cv2.distanceTransform((~garment_like).astype(np.uint8), cv2.DIST_L2, 3) > FAR_BACKGROUND * max(h, w)
        self._assumed_background = near & far & ~ring
        gc[self._assumed_background] = cv2.GC_BGD
        self.info.seed = "auto-background-colour"
        self.info.background_rgb8 = tuple(int(round(v)) for v in bg_mean)
        return gc

    def _paint(self, strokes: Sequence[Stroke]) -> None:
        if not strokes:
            return
        s = self.scale
        for k, stroke in enumerate(strokes):
            try:
                points, radius, is_fg = stroke
            except (TypeError, ValueError):
                raise ExtractionError(f"stroke {k} must be (points, radius, is_foreground)") from None
            pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
            if len(pts) == 0 or not np.isfinite(pts).all() or not np.isfinite(float(radius)) or radius <= 0:
                raise ExtractionError(f"stroke {k} needs at least one finite point and a positive radius")
            value = cv2.GC_FGD if is_fg else cv2.GC_BGD
            r = max(1, int(round(float(radius) * s)))
            p = np.round(pts * s - 0.5).astype(np.int32)
            for q in p:
                cv2.circle(self._gc, (int(q[0]), int(q[1])), r, int(value), thickness=-1)
            if len(p) > 1:
                cv2.polylines(self._gc, [p.reshape(-1, 1, 2)], False, int(value), thickness=2 * r + 1)

    # ---- GrabCut --------------------------------------------------------------------------------------

    def _grabcut(self, iterations: int) -> None:
        gc = self._gc
        fg = (gc == cv2.GC_FGD) | (gc == cv2.GC_PR_FGD)
        if fg.all() or not fg.any():
            raise ExtractionError("segmentation needs both garment and background pixels; adjust the box or strokes")
        # GrabCut's cost grows with the pixel count: run it on the window around the garment-like labels
        # (plus a margin of background for its colour model). Outside it only background labels remain and
        # they are left as they are, so a later stroke that widens the window can still claim them.
        h, w = gc.shape
        ys, xs = np.nonzero(fg)
        m = int(round(WINDOW_MARGIN * max(h, w)))
        y0, y1 = max(ys.min() - m, 0), min(ys.max() + 1 + m, h)
        x0, x1 = max(xs.min() - m, 0), min(xs.max() + 1 + m, w)
        img = np.ascontiguousarray(self.small[y0:y1, x0:x1])
        win = np.ascontiguousarray(gc[y0:y1, x0:x1])
        if not ((win == cv2.GC_BGD) | (win == cv2.GC_PR_BGD)).any():
            img, win, (y0, y1, x0, x1) = self.small, gc.copy(), (0, h, 0, w)
        prev = (win == cv2.GC_FGD) | (win == cv2.GC_PR_FGD)
        # The colour models start from k-means on a sample of the labelled pixels (GrabCut's own start runs
        # k-means on all of them: a fifth of a run's time); every iteration then learns them from all.
        self._bgd = _colour_model(img[~prev])
        self._fgd = _colour_model(img[prev])
        for it in range(iterations):
            cv2.grabCut(img, win, None, self._bgd, self._fgd, 1, cv2.GC_EVAL)
            self.info.iterations_run = it + 1
            cur = (win == cv2.GC_FGD) | (win == cv2.GC_PR_FGD)
            changed = np.count_nonzero(cur != prev)
            prev = cur
            self.info.changed.append(int(changed))
            if it > 0 and changed < CONVERGED_FRACTION * h * w:
                break
        gc[y0:y1, x0:x1] = win
        self.info.window = (int(x0), int(y0), int(x1 - x0), int(y1 - y0))

    def _finish(self) -> np.ndarray:
        gc = self._gc
        fg = ((gc == cv2.GC_FGD) | (gc == cv2.GC_PR_FGD)).astype(np.uint8)
        fg = cv2.morphologyEx(fg, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
        fg = _keep_large_components(fg, must_keep=(gc == cv2.GC_FGD))
        fg = _fill_holes(fg)
        full = self._upsample(fg)
        full = _fill_holes(full.astype(np.uint8)).astype(bool)
        self.info.touches_border = {
            "top": float(full[0].mean()), "bottom": float(full[-1].mean()),
            "left": float(full[:, 0].mean()), "right": float(full[:, -1].mean())}
        return full

    def _upsample(self, fg: np.ndarray) -> np.ndarray:
        # Bilinear upsampling of the hard labels, thresholded at one half. (A guided filter on the full-size
        # photo was tried for the edge: it did not bring the silhouette closer to the mesh's on the samples.)
        if self.scale >= 1.0:
            return fg.astype(bool)
        soft = cv2.resize(fg.astype(np.float32), (self.full_w, self.full_h), interpolation=cv2.INTER_LINEAR)
        return soft > 0.5


def garment_mask(image: np.ndarray, seed_box=None, strokes: Optional[Sequence[Stroke]] = None,
                 iterations: int = 1, max_side: int = 640) -> np.ndarray:
    """HxW bool mask of the garment at the photo's full resolution.

    image: HxW(xC) float in [0, 1] (sRGB as read by common.image_io.read_image) or uint8.
    seed_box: (x, y, w, h) in photo pixels, or a Region (its bounds are used), or None for the automatic seed.
    strokes: optional list of (points, radius_px, is_foreground), painted as definite labels and re-run.
    """
    seg = GarmentSegmenter(image, seed_box=seed_box, iterations=iterations, max_side=max_side)
    mask = seg.run()
    if strokes:
        mask = seg.refine(strokes)
    return mask


# ---- helpers ---------------------------------------------------------------------------------------------

def _as_rgb(image: np.ndarray) -> np.ndarray:
    """HxWx3 of the image's colour channels: uint8 as it is, anything else float32 (uint16 scaled to [0, 1]).
    Floats are clipped and their NaNs zeroed by _to_rgb8 after the reduction (a sixth of the pixels), so an
    HDR highlight brightens the reduced pixel it falls in and a NaN darkens it."""
    img = np.asarray(image)
    if img.ndim == 2:
        img = img[:, :, None]
    if img.ndim != 3 or img.shape[0] < 4 or img.shape[1] < 4:
        raise ExtractionError(f"cannot segment an image of shape {np.asarray(image).shape}")
    c = img.shape[2]
    img = np.repeat(img[:, :, :1], 3, axis=2) if c in (1, 2) else img[:, :, :3]
    if img.dtype == np.uint8:
        return np.ascontiguousarray(img)
    if img.dtype == np.uint16:
        return np.ascontiguousarray(img, np.float32) / 65535.0
    return np.ascontiguousarray(img, np.float32)


def _to_rgb8(img: np.ndarray) -> np.ndarray:
    if img.dtype == np.uint8:
        return np.ascontiguousarray(img)
    f = np.nan_to_num(img, nan=0.0, posinf=1.0, neginf=0.0)
    return np.ascontiguousarray((np.clip(f, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8))


GMM_COMPONENTS = 5                # OpenCV's GrabCut colour models: 5 Gaussians each
GMM_START_SAMPLES = 20000         # pixels the k-means start of a colour model looks at


def _colour_model(pixels: np.ndarray) -> np.ndarray:
    """A GrabCut colour model (OpenCV's layout: 5 weights, 5 RGB means, 5 row-major 3x3 covariances) from
    k-means on at most GMM_START_SAMPLES of the pixels, with a small variance added to a singular covariance
    as OpenCV does."""
    x = pixels.reshape(-1, 3).astype(np.float32)
    if len(x) > GMM_START_SAMPLES:
        x = x[:: len(x) // GMM_START_SAMPLES + 1]
    model = np.zeros((1, 13 * GMM_COMPONENTS), np.float64)
    if len(x) < GMM_COMPONENTS:
        raise ExtractionError("segmentation needs both garment and background pixels; adjust the box or strokes")
    cv2.setRNGSeed(0)                                   # k-means picks its start at random: repeatable runs
    crit = (cv2.TERM_CRITERIA_MAX_ITER, 10, 0.0)
    _, labels, _ = cv2.kmeans(x, GMM_COMPONENTS, None, crit, 1, cv2.KMEANS_PP_CENTERS)
    labels, x = labels.ravel(), x.astype(np.float64)
    for k in range(GMM_COMPONENTS):
        members = x[labels == k]
        if len(members) == 0:
            continue
        cov = np.cov(members.T, bias=True) if len(members) > 1 else np.zeros((3, 3))
        if np.linalg.det(cov) <= np.finfo(np.float64).eps:
            cov = cov + 0.01 * np.eye(3)
        model[0, k] = len(members) / len(x)
        model[0, GMM_COMPONENTS + 3 * k:GMM_COMPONENTS + 3 * k + 3] = members.mean(axis=0)
        model[0, 4 * GMM_COMPONENTS + 9 * k:4 * GMM_COMPONENTS + 9 * k + 9] = cov.ravel()
    return model


def _box_bounds(seed_box, width: int, height: int) -> tuple[float, float, float, float]:
    if hasattr(seed_box, "bounds"):
        x0, y0, x1, y1 = seed_box.bounds()
    else:
        try:
            x, y, w, h = (float(v) for v in seed_box)
        except (TypeError, ValueError):
            raise ExtractionError("the garment box must be (x, y, w, h) in photo pixels") from None
        if not np.isfinite([x, y, w, h]).all() or w <= 0 or h <= 0:
            raise ExtractionError(f"the garment box ({x:g}, {y:g}, {w:g}, {h:g}) needs finite values and a positive size")
        x0, y0, x1, y1 = x, y, x + w, y + h
    x0, y0, x1, y1 = max(x0, 0.0), max(y0, 0.0), min(x1, float(width)), min(y1, float(height))
    if x1 <= x0 or y1 <= y0:
        raise ExtractionError(f"the garment box lies outside the {width}x{height} photo")
    return x0, y0, x1, y1


def _near_colour(img: np.ndarray, colour: np.ndarray, tol: float) -> np.ndarray:
    """Pixels within tol of colour, de-speckled: a pixel counts if most of its 3x3 neighbourhood does."""
    near = np.linalg.norm(img - colour, axis=2) <= tol
    return cv2.medianBlur(near.astype(np.uint8) * 255, 3) > 127


def _background_colour(samples: np.ndarray) -> tuple[np.ndarray, float]:
    """Mean colour and RMS spread (8-bit units) of the background among border pixels.

    Two k-means clusters; if their centres are close the whole border is background; otherwise the cluster
    with the smaller spread (a plain backdrop) is, provided it holds at least 10% of the border.
    """
    samples = samples.reshape(-1, 3).astype(np.float32)
    if len(samples) > 20000:
        samples = samples[:: len(samples) // 20000 + 1]
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 20, 0.5)
    cv2.setRNGSeed(1)
    _, labels, centres = cv2.kmeans(samples, 2, None, crit, 2, cv2.KMEANS_PP_CENTERS)
    labels = labels.ravel()

    def robust(sel):
        pts = samples[sel]
        med = np.median(pts, axis=0)
        spread = float(np.median(np.linalg.norm(pts - med, axis=1))) * 1.4826 / np.sqrt(2.0)
        return med, spread

    if np.linalg.norm(centres[0] - centres[1]) < 3 * MIN_BG_TOLERANCE:
        return robust(np.ones(len(samples), bool))
    stats = []
    for k in (0, 1):
        sel = labels == k
        share = sel.mean()
        med, spread = robust(sel)
        stats.append((share >= 0.10, spread, k, med))
    candidates = [s for s in stats if s[0]] or stats
    _, spread, _, med = min(candidates, key=lambda s: s[1])
    return med, spread


def _keep_large_components(fg: np.ndarray, must_keep: Optional[np.ndarray] = None) -> np.ndarray:
    n, lab, stats, _ = cv2.connectedComponentsWithStats(fg, connectivity=8)
    if n <= 2:
        return fg
    areas = stats[1:, cv2.CC_STAT_AREA]
    keep = np.zeros(n, bool)
    keep[1:] = areas >= KEEP_COMPONENT_FRACTION * areas.max()
    if must_keep is not None and must_keep.any():
        keep[np.unique(lab[must_keep & (lab > 0)])] = True
    return keep[lab].astype(np.uint8)


def _fill_holes(fg: np.ndarray) -> np.ndarray:
    """Fill background regions that do not touch the photo border (prints, logos, specular holes)."""
    bg = (fg == 0).astype(np.uint8)
    n, lab = cv2.connectedComponents(bg, connectivity=4)
    if n <= 1:
        return fg
    border = np.unique(np.concatenate([lab[0], lab[-1], lab[:, 0], lab[:, -1]]))
    outside = np.zeros(n, bool)
    outside[border] = True
    outside[0] = False
    return np.where(outside[lab], 0, 1).astype(np.uint8)
