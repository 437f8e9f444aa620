"""The captured region of a photo: an axis-aligned box or a four-corner quad, and its rectified crop.

A box is (x, y, w, h) in photo pixels, origin at the top-left corner of the top-left pixel, so the box covers
columns x .. x+w and rows y .. y+h (exclusive ends; floats allowed). A quad is four (x, y) points in the same
coordinates, given in any order; they are put in the order top-left, top-right, bottom-right, bottom-left
(clockwise on screen) and must form a convex quadrilateral with a real area.

Out-of-image regions: `Region.validate` rejects any region that is not inside the image (the crop must not
contain invented pixels, and a silently shrunk crop would change the tile scale the user asked for). A caller
that prefers to accept a box dragged a little past the edge (the UI) calls `Region.clipped_to` explicitly,
which returns the clipped box together with a message saying what was cut, and still rejects a box that is
mostly or wholly outside. Quads are never clipped (clipping a quad changes its perspective).

`rectify` turns the region into an upright rectangle whose size follows the quad's mean edge lengths.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Sequence

import cv2
import numpy as np

from inference.extraction import ExtractionError

MIN_SIDE_PX = 2.0          # a region thinner than this has no texture to extract
MIN_AREA_PX = 16.0
EDGE_TOLERANCE_PX = 0.5    # corners may sit this far outside the image (rounding of UI coordinates)
MAX_CLIP_FRACTION = 0.25   # clipped_to refuses to cut away more than this share of a box's area
SUPERSAMPLE_CAP = 4        # the intermediate warp is at most this times the output size (or MIN_INTERMEDIATE_PX)
MIN_INTERMEDIATE_PX = 2048


@dataclass(frozen=True)
class Region:
    """Either kind='box' (x, y, w, h set) or kind='quad' (quad: 4 (x, y) tuples ordered TL, TR, BR, BL)."""
    kind: str
    x: float = 0.0
    y: float = 0.0
    w: float = 0.0
    h: float = 0.0
    quad: Optional[tuple] = None

    # ---- construction ---------------------------------------------------------------------------------

    @staticmethod
    def box(x: float, y: float, w: float, h: float) -> "Region":
        vals = [_finite(v, name) for v, name in zip((x, y, w, h), ("x", "y", "width", "height"))]
        x, y, w, h = vals
        if w <= 0 or h <= 0:
            raise ExtractionError(f"the box has no area: width {w:g} and height {h:g} must both be positive")
        if w < MIN_SIDE_PX or h < MIN_SIDE_PX:
            raise ExtractionError(f"the box {w:g}x{h:g} px is too thin; each side needs at least {MIN_SIDE_PX:g} px")
        return Region("box", x, y, w, h)

    @staticmethod
    def from_quad(points: Sequence[Sequence[float]]) -> "Region":
        pts = np.asarray(points, dtype=np.float64)
        if pts.size != 8:
            raise ExtractionError(f"a quad needs exactly 4 corner points (8 numbers), got {pts.size} numbers")
        pts = pts.reshape(4, 2)
        if not np.isfinite(pts).all():
            raise ExtractionError("the quad has a corner that is not a finite number (NaN or infinity)")
        ordered = order_quad(pts)
        return Region("quad", quad=tuple((float(px), float(py)) for px, py in ordered))

    # ---- geometry -------------------------------------------------------------------------------------

    def corners(self) -> np.ndarray:
        """4x2 corners TL, TR, BR, BL (for a box, its outer corners)."""
        if self.kind == "quad":
            return np.asarray(self.quad, dtype=np.float64)
        x0, y0, x1, y1 = self.x, self.y, self.x + self.w, self.y + self.h
        return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)

    def bounds(self) -> tuple[float, float, float, float]:
        """Axis-aligned bounds (x0, y0, x1, y1) in photo pixels, exclusive ends."""
        c = self.corners()
        return float(c[:, 0].min()), float(c[:, 1].min()), float(c[:, 0].max()), float(c[:, 1].max())

    def edge_lengths(self) -> tuple[float, float, float, float]:
        """Lengths of the top, right, bottom and left edges in photo pixels."""
        c = self.corners()
        return tuple(float(np.linalg.norm(c[(i + 1) % 4] - c[i])) for i in range(4))

    @property
    def width_px(self) -> float:
        """Width of the captured region in photo pixels: a box's w, a quad's mean top/bottom edge length."""
        if self.kind == "box":
            return float(self.w)
        top, _, bottom, _ = self.edge_lengths()
        return 0.5 * (top + bottom)

    @property
    def height_px(self) -> float:
        """Height in photo pixels: a box's h, a quad's mean left/right edge length."""
        if self.kind == "box":
            return float(self.h)
        _, right, _, left = self.edge_lengths()
        return 0.5 * (right + left)

    @property
    def area_px(self) -> float:
        return _polygon_area(self.corners())

    def rows(self, image_height: Optional[int] = None) -> np.ndarray:
        """Integer pixel rows whose centres (row + 0.5) lie inside the region's vertical extent."""
        _, y0, _, y1 = self.bounds()
        r0, r1 = int(math.ceil(y0 - 0.5)), int(math.floor(y1 - 0.5))
        if image_height is not None:
            r0, r1 = max(r0, 0), min(r1, image_height - 1)
        return np.arange(r0, r1 + 1) if r1 >= r0 else np.zeros(0, dtype=int)

    def width_px_at_rows(self, rows) -> tuple[np.ndarray, np.ndarray]:
        """Horizontal extent of the region along each pixel row (sampled at the row centre, row + 0.5).

        Returns (x_left, x_right) float arrays in photo pixels; rows the region does not cross get NaN.
        x_right - x_left is the region's horizontal width at that row (for a rotated or perspective quad it
        differs from `width_px`, which follows the quad's own edges).
        """
        rows = np.asarray(rows, dtype=np.float64)
        yc = rows + 0.5
        left = np.full(rows.shape, np.nan)
        right = np.full(rows.shape, np.nan)
        c = self.corners()
        for i in range(4):
            (xa, ya), (xb, yb) = c[i], c[(i + 1) % 4]
            if ya == yb:
                continue
            lo, hi = min(ya, yb), max(ya, yb)
            sel = (yc >= lo) & (yc <= hi)
            xs = xa + (yc[sel] - ya) * (xb - xa) / (yb - ya)
            left[sel] = np.fmin(left[sel], xs)
            right[sel] = np.fmax(right[sel], xs)
        return left, right

    def columns(self, image_width: Optional[int] = None) -> np.ndarray:
        x0, _, x1, _ = self.bounds()
        c0, c1 = int(math.ceil(x0 - 0.5)), int(math.floor(x1 - 0.5))
        if image_width is not None:
            c0, c1 = max(c0, 0), min(c1, image_width - 1)
        return np.arange(c0, c1 + 1) if c1 >= c0 else np.zeros(0, dtype=int)

    # ---- validation against an image ------------------------------------------------------------------

    def validate(self, width: int, height: int) -> "Region":
        """Raise ExtractionError unless the region lies inside a width x height image; returns self."""
        x0, y0, x1, y1 = self.bounds()
        what = "box" if self.kind == "box" else "quad"
        if x1 <= 0 or y1 <= 0 or x0 >= width or y0 >= height:
            raise ExtractionError(
                f"the {what} ({self.describe()}) lies entirely outside the {width}x{height} photo")
        tol = EDGE_TOLERANCE_PX
        if x0 < -tol or y0 < -tol or x1 > width + tol or y1 > height + tol:
            over = max(-x0, -y0, x1 - width, y1 - height)
            hint = " (use a smaller box, or clip it to the photo)" if self.kind == "box" else ""
            raise ExtractionError(
                f"the {what} ({self.describe()}) extends {over:.1f} px outside the {width}x{height} photo{hint}")
        return self

    def clipped_to(self, width: int, height: int) -> tuple["Region", str]:
        """A box clipped to the image, plus a message ('' when nothing was cut).

        Refuses (ExtractionError) quads, boxes wholly outside, and boxes that would lose more than
        MAX_CLIP_FRACTION of their area: such a crop is not the one the user meant.
        """
        if self.kind != "box":
            self.validate(width, height)
            return self, ""
        x0, y0, x1, y1 = self.bounds()
        cx0, cy0, cx1, cy1 = max(x0, 0.0), max(y0, 0.0), min(x1, float(width)), min(y1, float(height))
        if cx1 <= cx0 or cy1 <= cy0:
            raise ExtractionError(f"the box ({self.describe()}) lies entirely outside the {width}x{height} photo")
        kept = (cx1 - cx0) * (cy1 - cy0) / (self.w * self.h)
        if kept >= 1.0 - 1e-9:
            return self, ""
        if kept < 1.0 - MAX_CLIP_FRACTION:
            raise ExtractionError(
                f"the box ({self.describe()}) is {100 * (1 - kept):.0f}% outside the {width}x{height} photo; "
                f"move it inside the photo")
        clipped = Region.box(cx0, cy0, cx1 - cx0, cy1 - cy0)
        return clipped, (f"the box was clipped to the photo: {self.describe()} -> {clipped.describe()} "
                         f"({100 * (1 - kept):.1f}% of its area was outside)")

    def describe(self) -> str:
        if self.kind == "box":
            return f"x={self.x:g}, y={self.y:g}, w={self.w:g}, h={self.h:g}"
        return ", ".join(f"({px:g}, {py:g})" for px, py in self.quad)


# ---- parsing ---------------------------------------------------------------------------------------------

def parse_box(text: str) -> Region:
    """'x,y,w,h' (commas and/or spaces) -> a box Region."""
    vals = _parse_numbers(text, "box")
    if len(vals) != 4:
        raise ExtractionError(f"a box needs 4 numbers 'x,y,w,h', got {len(vals)} in '{text}'")
    return Region.box(*vals)


def parse_quad(text: str) -> Region:
    """'x1,y1,x2,y2,x3,y3,x4,y4' (corners in any order) -> a quad Region."""
    vals = _parse_numbers(text, "quad")
    if len(vals) != 8:
        raise ExtractionError(
            f"a quad needs 8 numbers 'x1,y1,x2,y2,x3,y3,x4,y4' (4 corners), got {len(vals)} in '{text}'")
    return Region.from_quad(np.asarray(vals).reshape(4, 2))


def _parse_numbers(text: str, what: str) -> list[float]:
    if not isinstance(text, str):
        raise ExtractionError(f"the {what} must be given as text of comma-separated numbers, not {type(text).__name__}")
    parts = [p for p in text.replace(",", " ").replace(";", " ").split() if p]
    vals = []
    for p in parts:
        try:
            v = float(p)
        except ValueError:
            raise ExtractionError(f"'{p}' in the {what} '{text}' is not a number") from None
        if not math.isfinite(v):
            raise ExtractionError(f"the {what} '{text}' contains '{p}', which is not a finite number")
        vals.append(v)
    return vals


def _finite(v, name: str) -> float:
    try:
        v = float(v)
    except (TypeError, ValueError):
        raise ExtractionError(f"box {name} '{v}' is not a number") from None
    if not math.isfinite(v):
        raise ExtractionError(f"box {name} is not a finite number ({v})")
    return v


# ---- quad ordering ---------------------------------------------------------------------------------------

def order_quad(points: np.ndarray) -> np.ndarray:
    """Order 4 points TL, TR, BR, BL (clockwise on screen, y down); reject degenerate or non-convex sets.

    The points are sorted by angle around their centroid, which turns any input order (including a
    'bow-tie' order that would self-intersect) into the boundary order of the convex quadrilateral they
    span. The start is the corner whose direction from the centroid is closest to up-left (-135 degrees),
    so a rotated square still starts at its upper-left corner. Four points with one inside the triangle of
    the others cannot be the image of a rectangle and are rejected, as are repeated or collinear corners.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(4, 2)
    span = float(np.ptp(pts, axis=0).max())
    if span < MIN_SIDE_PX:
        raise ExtractionError("the quad's corners (nearly) coincide: it has no area")
    centre = pts.mean(axis=0)
    ang = np.arctan2(pts[:, 1] - centre[1], pts[:, 0] - centre[0])   # y down: increasing angle = clockwise
    pts = pts[np.argsort(ang, kind="stable")]
    ang = np.sort(ang)
    # pick the corner closest to the up-left direction
    target = -0.75 * math.pi
    diff = np.abs((ang - target + math.pi) % (2 * math.pi) - math.pi)
    start = int(np.argmin(diff))
    pts = np.roll(pts, -start, axis=0)

    area = _polygon_area(pts)
    edges = [float(np.linalg.norm(pts[(i + 1) % 4] - pts[i])) for i in range(4)]
    if min(edges) < MIN_SIDE_PX:
        raise ExtractionError(f"two corners of the quad are closer than {MIN_SIDE_PX:g} px: it is degenerate")
    if area < MIN_AREA_PX or area < 1e-3 * span * span:
        raise ExtractionError("the quad has (nearly) zero area: its corners are collinear")
    # convexity: every consecutive cross product has the same sign (clockwise on screen = positive here)
    cross = []
    for i in range(4):
        a, b, c = pts[i], pts[(i + 1) % 4], pts[(i + 2) % 4]
        cross.append((b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0]))
    cross = np.asarray(cross)
    tol = 1e-3 * span * span
    if not ((cross > tol).all() or (cross < -tol).all()):
        raise ExtractionError(
            "the quad is not convex (one corner lies inside, or on the edge of, the triangle of the others); "
            "a photographed rectangle always gives a convex quad")
    return pts


def _polygon_area(pts: np.ndarray) -> float:
    x, y = pts[:, 0], pts[:, 1]
    return float(0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


# ---- rectification ---------------------------------------------------------------------------------------

def output_size(region: Region, max_side: int = 1024) -> tuple[int, int]:
    """(width, height) of the rectified crop: the mean edge lengths, scaled down so the longer side <= max_side."""
    if max_side < 1:
        raise ExtractionError(f"max_side must be at least 1 px, not {max_side}")
    w, h = region.width_px, region.height_px
    s = min(1.0, max_side / max(w, h))
    return max(1, int(round(w * s))), max(1, int(round(h * s)))


def rectify(image: np.ndarray, region: Region, max_side: int = 1024) -> np.ndarray:
    """The region as an upright rectangle (same dtype and channels as image).

    Boxes are sliced (fractional boxes are resampled) and resized with INTER_AREA. Quads are warped with a
    perspective transform to the quad's natural size (mean edge lengths: about one output pixel per photo
    pixel), then reduced to the capped size with INTER_AREA, so strong downscaling averages instead of
    aliasing. The region must lie inside the image (see Region.validate / Region.clipped_to).
    """
    image = np.asarray(image)
    if image.ndim not in (2, 3) or image.shape[0] == 0 or image.shape[1] == 0:
        raise ExtractionError(f"cannot crop an image of shape {image.shape}")
    height, width = image.shape[:2]
    region.validate(width, height)
    out_w, out_h = output_size(region, max_side)
    work = image.astype(np.float32) if image.dtype not in (np.uint8, np.uint16, np.float32) else image

    if region.kind == "box" and _is_integral(region):
        x0, y0 = max(int(round(region.x)), 0), max(int(round(region.y)), 0)
        x1, y1 = min(int(round(region.x + region.w)), width), min(int(round(region.y + region.h)), height)
        crop = work[y0:y1, x0:x1]
        if crop.shape[1] != out_w or crop.shape[0] != out_h:
            crop = _resize(crop, out_w, out_h)
        return np.ascontiguousarray(crop).astype(image.dtype, copy=False)

    # Natural size: the mean edge lengths, about one intermediate pixel per photo pixel. Beyond the cap (an
    # enormous quad reduced a lot) the warp would itself undersample, so the source is low-passed first.
    nat_w = max(1, int(round(region.width_px)))
    nat_h = max(1, int(round(region.height_px)))
    cap = max(SUPERSAMPLE_CAP * max(out_w, out_h), MIN_INTERMEDIATE_PX)
    x0, y0, x1, y1 = region.bounds()
    # work on the quad's bounding box only (plus a margin for the interpolation footprint)
    margin = 2
    cx0, cy0 = max(int(math.floor(x0)) - margin, 0), max(int(math.floor(y0)) - margin, 0)
    cx1, cy1 = min(int(math.ceil(x1)) + margin, width), min(int(math.ceil(y1)) + margin, height)
    work = work[cy0:cy1, cx0:cx1]
    if max(nat_w, nat_h) > cap:
        s = cap / max(nat_w, nat_h)
        nat_w, nat_h = max(1, int(round(nat_w * s))), max(1, int(round(nat_h * s)))
        sigma = 0.5 / s
        work = _join([cv2.GaussianBlur(np.ascontiguousarray(p), (0, 0), sigma, borderType=cv2.BORDER_REFLECT)
                      for p in _channel_groups(work)], work)
    src = region.corners().astype(np.float32) - np.float32([cx0, cy0])
    # pixel-centre convention: photo corner (x, y) is at array coordinate (x - 0.5, y - 0.5)
    src = src - 0.5
    dst = np.array([[-0.5, -0.5], [nat_w - 0.5, -0.5], [nat_w - 0.5, nat_h - 0.5], [-0.5, nat_h - 0.5]],
                   dtype=np.float32)
    m = cv2.getPerspectiveTransform(src, dst)
    warped = _warp(work, m, nat_w, nat_h)
    if (nat_w, nat_h) != (out_w, out_h):
        warped = _resize(warped, out_w, out_h)
    return np.ascontiguousarray(warped).astype(image.dtype, copy=False)


def _is_integral(region: Region) -> bool:
    return all(abs(v - round(v)) < 1e-6 for v in (region.x, region.y, region.w, region.h))


def _channel_groups(img: np.ndarray):
    """OpenCV's warps take at most 4 channels; split wider images into groups."""
    if img.ndim == 2 or img.shape[2] <= 4:
        return [img]
    return [img[:, :, i:i + 4] for i in range(0, img.shape[2], 4)]


def _join(parts, like: np.ndarray) -> np.ndarray:
    parts = [p[:, :, None] if p.ndim == 2 and like.ndim == 3 else p for p in parts]
    out = parts[0] if len(parts) == 1 else np.concatenate(parts, axis=2)
    if like.ndim == 3 and out.ndim == 2:
        out = out[:, :, None]
    return out


def _resize(img: np.ndarray, w: int, h: int) -> np.ndarray:
    interp = cv2.INTER_AREA if (w <= img.shape[1] and h <= img.shape[0]) else cv2.INTER_LINEAR
    return _join([cv2.resize(np.ascontiguousarray(p), (w, h), interpolation=interp)
                  for p in _channel_groups(img)], img)


def _warp(img: np.ndarray, m: np.ndarray, w: int, h: int) -> np.ndarray:
    return _join([cv2.warpPerspective(np.ascontiguousarray(p), m, (w, h), flags=cv2.INTER_LINEAR,
                                      borderMode=cv2.BORDER_REPLICATE)
                  for p in _channel_groups(img)], img)
