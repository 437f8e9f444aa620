"""The fabric just beyond a region: the crop and a margin of the photo past two of its edges, at the crop's scale.

A tile that keeps the crop where it is (the analytic backend's periodic sample) has to close its wrap-around:
the crop's right edge must run on into its left edge. Without anything beyond the crop, the smooth field of
Moisan's decomposition closes it, which smears the patterns cut at the border (the spots of an animal print
end in blurred wedges along a cross through the 2x2 tiling). The photo usually shows the same fabric past the
box. With a margin of it on the right, the first columns of the tile can come from the fabric that follows the
crop's last column (a minimum-error cut decides, row by row, where: inference.quilting), so the tile keeps the
crop's own period and its seams run where fabric meets the same fabric.

The margin is MARGIN_SHARE of the region's short side, in the region's own frame (a quad is grown through its
homography), on the right and below, or on the other side of an axis where that side is not the crop's own
fabric (outside the photo or the garment, or holding a crease: region_surround). `Surround.image` is
flipped so that the crop always sits at its top-left; `Surround.unflip` turns a tile cut from it back.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import cv2
import numpy as np

from .extraction import ExtractionError
from .region import EDGE_TOLERANCE_PX, Region, rectify

MARGIN_SHARE = 0.125       # of the crop's short side
MIN_MARGIN_PX = 6          # in crop pixels: a narrower margin cannot hold a cut
MIN_GARMENT_SHARE = 0.95   # of the margin's pixels that the garment mask must cover
MAX_OUTLIER_SHARE = 0.08   # of the margin's delit pixels that may lie outside the crop's 0.5-99.5 % levels
MIN_CORNER_GARMENT_SHARE = 0.5   # the same two for the corner beyond both edges: off the garment or unlike
MAX_CORNER_OUTLIER_SHARE = 0.25  # the crop over half or a quarter of it


@dataclass(frozen=True)
class Surround:
    image: np.ndarray        # (H + m) x (W + m) x C: the crop at the top-left, the photo's margin right and below
    margin: int              # m, crop pixels
    flip_x: bool             # the margin lay left of the crop (the image is mirrored left-right)
    flip_y: bool             # the margin lay above the crop (mirrored top-bottom)

    def unflip(self, tile: np.ndarray) -> np.ndarray:
        """A tile cut from `image`, in the photo's orientation again."""
        out = tile[:, ::-1] if self.flip_x else tile
        out = out[::-1] if self.flip_y else out
        return np.ascontiguousarray(out)


def _unit_to_region(region: Region) -> np.ndarray:
    """The 3x3 homography from the unit square (u right, v down) to the region's corners in the photo."""
    unit = np.float32([[0, 0], [1, 0], [1, 1], [0, 1]])
    return cv2.getPerspectiveTransform(unit, region.corners().astype(np.float32)).astype(np.float64)


def _grown(region: Region, u: tuple[float, float], v: tuple[float, float]) -> np.ndarray:
    """Corners TL, TR, BR, BL of the region's own [u0, u1] x [v0, v1] (the region itself is [0, 1]²)."""
    h = _unit_to_region(region)
    pts = np.array([[u[0], v[0], 1], [u[1], v[0], 1], [u[1], v[1], 1], [u[0], v[1], 1]], np.float64)
    mapped = pts @ h.T
    if (mapped[:, 2] <= 1e-9).any():      # grown across the quad's horizon: no such region in the photo
        return np.full((4, 2), np.nan)
    return mapped[:, :2] / mapped[:, 2:3]


def _inside(corners: np.ndarray, width: int, height: int) -> bool:
    tol = EDGE_TOLERANCE_PX
    if not np.isfinite(corners).all():
        return False
    return bool((corners[:, 0] >= -tol).all() and (corners[:, 1] >= -tol).all()
                and (corners[:, 0] <= width + tol).all() and (corners[:, 1] <= height + tol).all())


def _fit(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """image resized to size (w, h): averaged where it shrinks, interpolated where it grows."""
    if (image.shape[1], image.shape[0]) == tuple(size):
        return image
    shrink = image.shape[1] > size[0] or image.shape[0] > size[1]
    return cv2.resize(image, tuple(size), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)


def _luminance(image: np.ndarray) -> np.ndarray:
    return np.asarray(image, np.float32)[..., :3] @ np.float32([0.2126, 0.7152, 0.0722])


def region_surround(image: np.ndarray, region: Region, crop_shape, garment_mask: Optional[np.ndarray] = None,
                    share: float = MARGIN_SHARE) -> Optional[Surround]:
    """The crop (of crop_shape, as rectify made it) with a margin of the photo past one edge of each axis, or
    None where no side of an axis has a margin of the crop's fabric.

    A side's margin is the crop's fabric where it lies inside the photo, the garment mask (HxW bool, the
    photo's size) covers MIN_GARMENT_SHARE of it, and, once the shading is divided out (inference.delighting),
    at most MAX_OUTLIER_SHARE of its pixels fall outside the levels the crop spans (a crease, a seam or a
    pocket edge just past the box is something the designer left out of it); the corner beyond both edges
    must pass the same. The right and the bottom are taken where they pass, else the other side of the axis.
    A mask that is not the photo's size is not used."""
    from .delighting import delight
    height, width = image.shape[:2]
    ch, cw = int(crop_shape[0]), int(crop_shape[1])
    margin = int(round(share * min(ch, cw)))
    if margin < MIN_MARGIN_PX:
        return None
    gu, gv = margin / cw, margin / ch
    # Sides that fit in the photo: left, right, top, bottom.
    fits = {"left": _inside(_grown(region, (-gu, 1.0), (0.0, 1.0)), width, height),
            "right": _inside(_grown(region, (0.0, 1.0 + gu), (0.0, 1.0)), width, height),
            "top": _inside(_grown(region, (0.0, 1.0), (-gv, 1.0)), width, height),
            "bottom": _inside(_grown(region, (0.0, 1.0), (0.0, 1.0 + gv)), width, height)}
    if not ((fits["left"] or fits["right"]) and (fits["top"] or fits["bottom"])):
        return None
    n = {k: int(v) for k, v in fits.items()}
    u = (-gu * n["left"], 1.0 + gu * n["right"])
    v = (-gv * n["top"], 1.0 + gv * n["bottom"])
    corners = _grown(region, u, v)
    if not _inside(corners, width, height):
        return None
    corners = np.clip(corners, 0.0, [width, height])
    size = (cw + margin * (n["left"] + n["right"]), ch + margin * (n["top"] + n["bottom"]))
    if garment_mask is not None and np.shape(garment_mask)[:2] != (height, width):
        garment_mask = None                # a mask of another image says nothing about this one's pixels
    try:           # the margin is optional: a region it cannot be grown from keeps the smooth field
        if region.kind == "box":
            # Whole photo pixels (rectify slices them instead of warping): the grown box moves by under a
            # pixel, and the tile is cut from `whole` alone, so that shift changes nothing in it.
            bx, by = np.floor(corners[:, 0].min()), np.floor(corners[:, 1].min())
            bx1 = min(np.ceil(corners[:, 0].max()), width)
            by1 = min(np.ceil(corners[:, 1].max()), height)
            grown = Region.box(bx, by, bx1 - bx, by1 - by)
        else:
            grown = Region.from_quad(corners)
        # At about the crop's scale (rectify keeps one scale for both axes, as it did for the crop), then
        # to exactly the crop's pixels plus the margins.
        whole = _fit(rectify(image, grown, max_side=max(size)), size)
        mask = None
        if garment_mask is not None:
            # Only its share of each strip counts: the part under the grown region, read every k-th pixel
            # where the crop is a reduction by k or more.
            k = max(1, int(max(grown.width_px, grown.height_px) / max(size)))
            gx0, gy0 = int(np.floor(corners[:, 0].min())), int(np.floor(corners[:, 1].min()))
            gx1 = min(int(np.ceil(corners[:, 0].max())) + 2 * k, width)     # a little past the far edges, so
            gy1 = min(int(np.ceil(corners[:, 1].max())) + 2 * k, height)    # the warp reads no border there
            part = np.asarray(garment_mask[gy0:gy1:k, gx0:gx1:k], bool).astype(np.float32)
            local = Region.from_quad(np.minimum((corners - [gx0, gy0]) / k, [part.shape[1], part.shape[0]]))
            mask = _fit(rectify(part, local, max_side=max(size)), size)
    except ExtractionError:
        return None
    x0, y0 = margin * n["left"], margin * n["top"]          # the crop inside `whole`
    x1, y1 = x0 + cw, y0 + ch
    lum = _luminance(delight(whole))
    lo, hi = np.percentile(lum[y0:y1, x0:x1], [0.5, 99.5])

    def unlike(ys: slice, xs: slice, on_garment: float = MIN_GARMENT_SHARE) -> float:
        """The share of a part of the margin that is not the crop's fabric (1 where it cannot be used)."""
        if mask is not None and float(mask[ys, xs].mean()) < on_garment:
            return 1.0
        part = lum[ys, xs]
        return float(((part < lo) | (part > hi)).mean()) if part.size else 1.0

    side = {"left": unlike(slice(y0, y1), slice(0, x0)) if fits["left"] else 1.0,
            "right": unlike(slice(y0, y1), slice(x1, None)) if fits["right"] else 1.0,
            "top": unlike(slice(0, y0), slice(x0, x1)) if fits["top"] else 1.0,
            "bottom": unlike(slice(y1, None), slice(x0, x1)) if fits["bottom"] else 1.0}
    flip_x = side["right"] > MAX_OUTLIER_SHARE and side["left"] < side["right"]
    flip_y = side["bottom"] > MAX_OUTLIER_SHARE and side["top"] < side["bottom"]
    if min(side["left"], side["right"]) > MAX_OUTLIER_SHARE or min(side["top"], side["bottom"]) > MAX_OUTLIER_SHARE:
        return None
    # The corner beyond both edges lands in the tile too (its first rows and columns). It is a small square,
    # where a garment mask's ragged edge and a pattern's brightest crossing weigh more than along a strip.
    corner = (slice(0, y0) if flip_y else slice(y1, None), slice(0, x0) if flip_x else slice(x1, None))
    if unlike(*corner, on_garment=MIN_CORNER_GARMENT_SHARE) > MAX_CORNER_OUTLIER_SHARE:
        return None
    xs = slice(0, x1) if flip_x else slice(x0, x1 + margin)
    ys = slice(0, y1) if flip_y else slice(y0, y1 + margin)
    out = whole[ys, xs]
    out = out[:, ::-1] if flip_x else out
    out = out[::-1] if flip_y else out
    return Surround(np.ascontiguousarray(out, dtype=np.float32), margin, flip_x, flip_y)
