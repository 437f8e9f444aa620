"""The analytic flattening backend: no weights, deterministic, fast; the fallback and the baseline.

Texture: delight -> stripes (one orientation: inference.stripes registers the repeats onto one period and
rebuilds a tile that repeats exactly) -> else find the repeat lattice -> when there is one, resample a whole number of cells into an
axis-aligned tile (rotation/shear rectified) and cut its wrap-around seam where the next period agrees best
(so drift between repeats does not show); when there is none, a stochastic fabric (is_stochastic: one dye, an
even grain, no mid-scale structure) is delit again at a finer scale, since its slow variation is shading; then the whole delit crop made tileable in place as the first
candidate (its wrap-around closed by cuts through the photo's fabric beyond the crop where extract passes that
surround, else by a smooth correction) and seam-cut quilting for the others.
Candidates differ by seed: the lattice cut's phase (where in the crop the tile is read), or the quilting's
window, overlap and period choice; with three or more, a lattice's last candidate is the whole crop made
tileable (the crop may hold a larger repeat than the lattice found). With place_seams=True each tile is then rolled so its border falls on its
quietest lines (the same periodic texture, a nicer preview); off by default, because it would also flatter the
wrap-seam ratio that the evaluation compares backends with. Output tiles keep the crop's native detail,
resized (periodically) only to stay within [128, 1024] px. details: confidence, scores (per candidate),
method ('stripes' | 'lattice' | 'periodic' | 'quilting' | 'print'), lattice ([[ax, ay], [bx, by]] px in the crop, or None),
lattice_confidence, stochastic, striped (stripes whose repeat was not found), candidates (per-candidate
periods / phase / overlap / cut_ratio, or the quilting info, and each one's tile_fraction), tile_fraction ((fx, fy) of candidate 0: its extent in crop pixels over the
crop's size, which inference.tile_scale needs).

Print: the print is separated from its fabric: a smooth background colour model (a quadratic fit over the
crop's border and the pixels that look like it), the colour distance to it thresholded with Otsu, cleaned by
morphology, soft-edged; the second candidate also takes in the large parts the print encloses (a white face
inside a cartoon on a white shirt, which has the shirt's colour), where the first shows the garment through
them (an outlined logo, a ring); the print is put on black encoded for the print-alpha rules of inference.print_alpha
(see encode_print): g = t + (1 - t) * colour where opaque, t * alpha on the soft edge, t = 0.1.
"""

from __future__ import annotations

import math
from typing import Callable

import cv2
import numpy as np

from common.image_io import linear_to_srgb, srgb_to_linear

from ..delighting import delight
from ..extraction import CancelToken, ExtractionError, ProgressFn, no_progress
from ..flat_light import FLAT_WHITE, to_flat_light
from ..lattice import Lattice, combined_region, find_lattice, rectangular_cell, resize_periodic
from ..quilting import make_tileable, place_wrap_seam, quilting_confidence
from ..stripes import find_stripes, is_striped, stripe_tile
from ..surround import Surround
from ..tileability import periodic_smooth, wrap_seam_ratio
from ..woven import MIN_SHARE as WOVEN_MIN_SHARE
from ..woven import WovenCheck, woven_check

ENCLOSED_FILL_SHARE = 0.1  # an enclosed part of a print at least this share of it is print, not a gap
PRINT_LEVEL = 0.1        # the black level a print pixel starts from (the released rule's threshold)


def output_size(h: int, w: int, min_px: int = 128, max_px: int = 1024) -> tuple[int, int]:
    """Native size, scaled up so the shorter side is >= min_px and down so the longer is <= max_px (wins)."""
    s = 1.0
    if min(h, w) < min_px:
        s = min_px / min(h, w)
    if max(h, w) * s > max_px:
        s = max_px / max(h, w)
    return max(1, int(round(h * s))), max(1, int(round(w * s)))


STOCHASTIC_SIGMA = 0.05            # the finer delighting of a stochastic fabric, in crop sizes
STOCHASTIC_MAX_CHROMA = 0.03       # slow chroma variation (log units) a stochastic fabric may show
STOCHASTIC_MAX_UNEVENNESS = 0.12   # how unevenly its fine texture may spread over the crop
STOCHASTIC_MAX_MIDBAND = 0.2       # log-luminance std between the fine grain and the shading's scale


def is_stochastic(img: np.ndarray) -> bool:
    """A stochastic fabric (pile, velvet, heather, a plain weave): one dye, so its slow variation is in
    luminance alone; a fine texture of even strength across the crop; and little structure between the
    grain's scale (2 px) and the shading's (0.05 of the crop). Multiplicative shading changes none of these:
    it leaves chroma alone, it does not move the log-luminance's fine band, and it is smooth. An irregular
    print fails at least one (a leopard's spots change chroma, a zebra's sharp black and white fill the
    middle band), so it keeps the pattern-safe delighting."""
    h, w = img.shape[:2]
    if min(h, w) < 48:
        return False
    lin = srgb_to_linear(np.asarray(img, np.float32)[..., :3])
    log_l = np.log(np.maximum(lin.mean(axis=2), 1e-4))
    fine = log_l - cv2.GaussianBlur(log_l, (0, 0), 2.0)
    blocks = [fine[i * h // 4:(i + 1) * h // 4, j * w // 4:(j + 1) * w // 4].std() for i in range(4) for j in range(4)]
    unevenness = float(np.std(blocks) / max(float(np.mean(blocks)), 1e-6))
    chroma = np.log(np.maximum(lin, 1e-4)) - log_l[..., None]
    slow = 0.05 * min(h, w)
    slow_chroma = float(cv2.GaussianBlur(chroma, (0, 0), slow).reshape(-1, 3).std(axis=0).max())
    middle = float((cv2.GaussianBlur(log_l, (0, 0), 2.0) - cv2.GaussianBlur(log_l, (0, 0), slow)).std())
    return (unevenness < STOCHASTIC_MAX_UNEVENNESS and slow_chroma < STOCHASTIC_MAX_CHROMA
            and middle < STOCHASTIC_MAX_MIDBAND)


# The periodic sample's cuts through the photo's fabric beyond the crop: above this (the difference across
# the cut over the crop's neighbour difference; about 1 where the cut cannot be seen) the margin is another
# fabric or shading, and the smooth field closes the wrap-around instead.
SURROUND_MAX_CUT_RATIO = 2.0
SEAM_TO_CLOSE = 1.0     # a tile whose wrap seam ratio is above this has the smooth field carrying it removed


def _once(surround, crop_shape):
    """surround (a Surround, a function that makes one, or None) as a function that makes it at most once and
    checks that it is this crop's."""
    if surround is None:
        return None
    made: list = []

    def get() -> Surround | None:
        if not made:
            s = surround() if callable(surround) else surround
            if s is not None and s.image.shape[:2] != (crop_shape[0] + s.margin, crop_shape[1] + s.margin):
                raise ValueError(f"the surround is {s.image.shape[1]}x{s.image.shape[0]} px, not the "
                                 f"{crop_shape[1]}x{crop_shape[0]} crop plus its {s.margin} px margin")
            made.append(s)
        return made[0]
    return get


def level_slope(image: np.ndarray, h: int, w: int) -> np.ndarray:
    """The plane (per channel, zero mean over the top-left h x w) least-squares fitted to that part of the
    image, evaluated over all of it: a slope of light, which a whole number of periods of a pattern does not
    have."""
    img = np.asarray(image, np.float32)
    ys, xs = np.mgrid[0:img.shape[0], 0:img.shape[1]].astype(np.float32)
    xs -= (w - 1) / 2.0
    ys -= (h - 1) / 2.0
    design = np.stack([xs[:h, :w].ravel(), ys[:h, :w].ravel(), np.ones(h * w, np.float32)], axis=1)
    coef, *_ = np.linalg.lstsq(design, img[:h, :w].reshape(h * w, -1), rcond=None)
    return (xs[:, :, None] * coef[0] + ys[:, :, None] * coef[1]).astype(np.float32)


def close_wrap_seam(tile: np.ndarray) -> np.ndarray:
    """A tile with a residual seam (a lattice cut across fold drift; levels that the flat light's shoulder
    compresses unevenly on the two sides of the border) has its smooth component (Moisan) taken away: a
    field that is flat away from the border and closes the jump across it. Tiles that already tile pass
    unchanged."""
    if wrap_seam_ratio(tile) <= SEAM_TO_CLOSE:
        return tile
    return np.clip(periodic_smooth(tile)[0], 0.0, 1.0).astype(np.float32)


class AnalyticBackend:
    name = "analytic"

    def __init__(self, min_tile_px: int = 64, min_out_px: int = 128, max_out_px: int = 1024,
                 lattice_confidence: float = 0.5, place_seams: bool = False, delighter=None,
                 photo_white: float = FLAT_WHITE):
        """delighter: a callable sRGB crop → delit crop (compact.learned_delighting.LearnedDelighter);
        None: inference.delighting's analytic estimate. photo_white: the level at which the photo shows a
        white diffuse surface; texture tiles are put in the flat render's light with it
        (inference.flat_light). The default, FLAT_WHITE, keeps the photo's exposure; flatten's own
        photo_white replaces it for one crop (extract passes the photo's estimate)."""
        self.delighter = delighter
        self.photo_white = float(photo_white)
        self.delighting = getattr(delighter, "name", "custom") if delighter is not None else "analytic"
        self.min_tile_px = int(min_tile_px)
        self.min_out_px = int(min_out_px)
        self.max_out_px = int(max_out_px)
        self.lattice_confidence = float(lattice_confidence)
        self.place_seams = bool(place_seams)     # roll each tile so its border lies on its quietest lines

    # ------------------------------------------------------------------ entry point
    def flatten(self, crop: np.ndarray, *, kind: str = "texture", samples: int = 3, seed: int = 0,
                steps: int = 20, guidance: float = 1.5, progress: ProgressFn = no_progress,
                cancel: CancelToken | None = None, photo_white: float | None = None,
                surround: Surround | Callable[[], Surround | None] | None = None,
                garment: np.ndarray | None = None) -> tuple[list[np.ndarray], dict]:
        """steps and guidance are a diffusion backend's; they do not apply here and are ignored.
        photo_white: this crop's, in place of the backend's. surround: the crop with the photo's fabric past
        two of its edges (inference.surround), which the periodic sample closes its wrap-around with, or a
        function that makes it (called once, and only where a periodic sample is made). garment: for a print,
        the garment mask in the crop's frame (HxW bool): what lies off the garment (the backdrop past a box
        drawn over the garment's edge) is never print."""
        cancel = cancel or CancelToken()
        cancel.raise_if_cancelled()
        if kind not in ("texture", "print"):
            raise ExtractionError(f"unknown kind '{kind}' (choose texture or print)")
        img = np.clip(np.nan_to_num(np.asarray(crop, np.float32)), 0.0, 1.0)
        if img.ndim == 2:
            img = np.repeat(img[:, :, None], 3, axis=2)
        img = img[:, :, :3]
        if garment is not None and np.shape(garment)[:2] != img.shape[:2]:
            garment = None                # a mask of another frame says nothing about these pixels
        if min(img.shape[:2]) < 32:       # too small to cut seams in: work on an upscaled copy
            surround = None
            s = 32.0 / min(img.shape[:2])
            img = cv2.resize(img, (max(32, round(img.shape[1] * s)), max(32, round(img.shape[0] * s))),
                             interpolation=cv2.INTER_CUBIC).clip(0, 1)
            if garment is not None:
                garment = cv2.resize(np.asarray(garment, np.uint8), (img.shape[1], img.shape[0]),
                                     interpolation=cv2.INTER_NEAREST)
        samples = max(1, int(samples))
        white = self.photo_white if photo_white is None else float(photo_white)
        if kind == "print":
            candidates, details = self._print(img, samples, seed, progress, cancel, white,
                                              None if garment is None else np.asarray(garment, bool))
            details["photo_white"] = round(white, 4)
            return candidates, details
        tiles, details = self._texture(img, samples, seed, progress, cancel, _once(surround, img.shape))
        details["photo_white"] = round(white, 4)
        # A stripe tile, and a crop closed with the fabric beyond it, wrap around by construction: the pixels
        # either side of their border are neighbours on the fabric (the flat light is per pixel, so they
        # still are). Their border rows differ as any two neighbouring rows do, and the smooth field Moisan's
        # decomposition would build from that difference is a brightness ramp across the tile.
        wraps = [details["method"] == "stripes" or bool(extra.get("surround")) for extra in details["candidates"]]
        return [t if exact else close_wrap_seam(t)
                for t, exact in zip((to_flat_light(t, white) for t in tiles), wraps)], details

    # ------------------------------------------------------------------ textures
    def _texture(self, img, samples, seed, progress, cancel, surround=None):
        total = 2 + samples
        progress("delight", 0, total)
        delit = self.delighter(img) if self.delighter is not None else delight(img)
        cancel.raise_if_cancelled()
        progress("lattice", 1, total)
        # The repeat's geometry is looked for on the delit crop, and with a learned delighter also on the
        # analytic one: the network evens out the shading of relief patterns (a quilted check) along with the
        # folds, which can lower their contrast below the finders' confidence. Tiles are cut from `delit`.
        analytic_delit = None
        stripes = find_stripes(delit)
        if stripes is None and self.delighter is not None:
            analytic_delit = delight(img)
            stripes = find_stripes(analytic_delit)
        if stripes is not None:
            return self._stripes(delit, stripes, samples, seed, progress, total)
        lattice = find_lattice(delit, min_confidence=self.lattice_confidence)
        if lattice is None and self.delighter is not None:
            analytic_delit = delight(img) if analytic_delit is None else analytic_delit
            lattice = find_lattice(analytic_delit, min_confidence=self.lattice_confidence)
        cancel.raise_if_cancelled()
        # Folds bend a large crop's repeat more than its centre's: where the crop as a whole has none, its
        # centre may, and its cells are offered as the last sample (the whole crop stays the first).
        centre = None
        if lattice is None and samples >= 2:
            centre = find_lattice(_centre_window(delit), min_confidence=self.lattice_confidence)
        stochastic = lattice is None and self.delighter is None and is_stochastic(delit)
        if stochastic:
            # No repeat and no print-like structure: what varies slowly is shading (folds, crush), which
            # the pattern-safe delighting (sigma 0.15 of the crop) leaves mostly in place.
            delit = delight(delit, sigma=STOCHASTIC_SIGMA * min(delit.shape[:2]))

        def delit_surround(fabric):
            out = self.delighter(fabric.image) if self.delighter is not None else delight(fabric.image)
            if stochastic:
                out = delight(out, sigma=STOCHASTIC_SIGMA * min(delit.shape[:2]))
            return out

        candidates, scores, extras = [], [], []
        cache: dict = {}
        woven_cache: dict = {}
        for i in range(samples):
            progress("tile", 2 + i, total)
            if lattice is not None and i == samples - 1 and samples >= 3:
                # The crop may hold a bigger repeat than the lattice found (one over-check of a gingham):
                # the last sample is the whole crop made tileable.
                tile, score, extra = self._periodic_tile(delit, surround, delit_surround)
                score = min(score, 0.5 * lattice.confidence)
            elif lattice is not None:
                tile, score, extra = self._lattice_tile(delit, lattice, seed, i)
            elif centre is not None and i == samples - 1:
                tile, score, extra = self._lattice_tile(delit, centre, seed, 0)
                extra["repeat_from_centre"] = True
                score = min(score, 0.5 * centre.confidence)
            elif i == 0:
                tile, score, extra = self._periodic_tile(delit, surround, delit_surround)
            elif i == 1 and _woven(woven_cache, delit).share >= WOVEN_MIN_SHARE:
                # A woven check the crop holds about once: its warp and weft straightened, the folds' bends
                # taken out of its lines (the whole crop, first, keeps them).
                woven = _woven(woven_cache, delit)
                tile, score, extra = self._periodic_tile(woven.image)
                extra["woven"] = round(woven.share, 3)
                score = min(score, scores[0])
            else:
                tile, info = make_tileable(delit, seed=seed + i, cache=cache)
                score, extra = quilting_confidence(info["cut_ratio"]), info
            cancel.raise_if_cancelled()
            extra["tile_fraction"] = self._tile_fraction(delit, lattice or centre, extra, tile)
            if self.place_seams:
                tile, roll = place_wrap_seam(tile)
                extra["roll"] = [int(roll[0]), int(roll[1])]
            size = output_size(*tile.shape[:2], self.min_out_px, self.max_out_px)
            candidates.append(np.clip(resize_periodic(tile, size), 0.0, 1.0).astype(np.float32))
            scores.append(float(score))
            extras.append(extra)
        progress("tile", total, total)
        details = {
            "delighting": self.delighting,
            "confidence": float(max(scores)),
            "scores": scores,
            "method": "lattice" if lattice is not None else extras[0].get("method", "quilting"),
            "stochastic": bool(stochastic),
            # Stripes whose repeat was not found (the crop holds it under twice, or folds bend it too much):
            # the designer is told that a larger box may give straight stripes (candidate_notes).
            "striped": bool(lattice is None and is_striped(delit)),
            "lattice": lattice.as_list() if lattice is not None else None,
            "lattice_confidence": float(lattice.confidence) if lattice is not None else 0.0,
            "candidates": extras,
            "tile_fraction": extras[0]["tile_fraction"],
        }
        return candidates, details

    @staticmethod
    def _periodic_tile(img, surround=None, delit_surround=None):
        """The whole delit crop made tileable in place, at the crop's own extent: for a crop of about one repeat
        of an irregular print or a stochastic fabric this keeps the crop's content, which quilting rearranges
        (on the Cycles dev set it scores above quilting and above the crop itself).

        With the photo's fabric beyond the crop (surround(), made on the first call; delit_surround delights it
        as the crop was), the
        tile's first columns and rows are cut, by a minimum-error boundary, between the crop's own and the
        fabric that follows its last column and row (inference.surround): its seams run where fabric meets
        the same fabric. Without it, or where no cut agrees well enough (SURROUND_MAX_CUT_RATIO), the smooth
        component that closes the wrap-around seam is taken away (tileability.periodic_smooth), which leaves
        every pixel where it is but smears patterns cut at the border."""
        periodic, smooth = periodic_smooth(img)
        spread = float(np.std(img)) + 1e-6
        score = float(np.clip(1.0 - 2.0 * float(np.std(smooth)) / spread, 0.2, 0.9))
        surround = surround() if surround is not None else None
        if surround is not None:
            h, w = img.shape[:2]
            m = surround.margin
            # A slope of light across the crop (shading the delighting left) would make the strip of the
            # fabric past the box a band of another level where it meets the crop's near edge: the plane
            # fitted to the crop's levels, taken out of the crop and the margin alike, keeps the margin
            # continuing the crop's far edge. On a print with no such light the plane is the pattern's own
            # and would make that step instead, so the cut with it and the cut without compete: the one
            # whose seam agrees better is kept.
            fabric = delit_surround(surround)
            cuts = [make_tileable(f, tile_size=(h, w), offset=(0, 0), overlap=m)
                    for f in (fabric - level_slope(fabric, h, w), fabric)]
            tile, info = min(cuts, key=lambda c: c[1]["cut_ratio"])
            if info["cut_ratio"] <= SURROUND_MAX_CUT_RATIO:
                return (np.clip(surround.unflip(tile), 0.0, 1.0).astype(np.float32), score,
                        {"method": "periodic", "surround": True, "cut_ratio": round(float(info["cut_ratio"]), 3),
                         "slope_taken_out": tile is cuts[0][0]})
        return np.clip(periodic, 0.0, 1.0).astype(np.float32), score, {"method": "periodic", "surround": False}

    def _stripes(self, img, stripes, samples, seed, progress, total):
        """Stripes: the crop's repeats registered onto one period and rebuilt as a tile that repeats exactly
        (inference.stripes); further candidates are the same tile at other phases."""
        tile, info = stripe_tile(img, stripes)
        h, w = img.shape[:2]
        fraction = [float(tile.shape[1] / w), float(tile.shape[0] / h)]
        size = output_size(*tile.shape[:2], self.min_out_px, self.max_out_px)
        rng = np.random.default_rng(seed)
        candidates, extras = [], []
        for i in range(samples):
            progress("tile", 2 + i, total)
            shift = (0, 0) if i == 0 else (int(rng.integers(tile.shape[0])), int(rng.integers(tile.shape[1])))
            t = np.roll(tile, shift, axis=(0, 1))
            candidates.append(np.clip(resize_periodic(t, size), 0.0, 1.0).astype(np.float32))
            extras.append({**info, "roll": list(shift), "tile_fraction": fraction})
        progress("tile", total, total)
        confidence = float(np.clip(stripes.explained * stripes.coherence, 0.0, 1.0))
        details = {"delighting": self.delighting,
                   "confidence": confidence, "scores": [confidence] * samples, "method": "stripes", "lattice": None,
                   "lattice_confidence": 0.0, "stripes": {k: v for k, v in info.items() if k != "tile_px"},
                   "candidates": extras, "tile_fraction": fraction}
        return candidates, details

    @staticmethod
    def _tile_fraction(crop, lattice, info, tile) -> list:
        """(fx, fy): the tile's extent in crop pixels over the crop's size (for the physical tile scale)."""
        h, w = crop.shape[:2]
        if lattice is not None and "periods" in info:
            u, v, _ = rectangular_cell(lattice)
            ext_x, ext_y = info["periods"][0] * np.hypot(*u), info["periods"][1] * np.hypot(*v)
        else:
            ext_y, ext_x = tile.shape[:2]
        return [float(ext_x / w), float(ext_y / h)]

    def _periods(self, img, lattice: Lattice) -> tuple[int, int]:
        """Whole cells per side so the tile is >= min_tile_px, as many as fit in the crop."""
        u, v, _ = rectangular_cell(lattice)
        lu, lv = float(np.hypot(*u)), float(np.hypot(*v))
        k1 = max(1, math.ceil(self.min_tile_px / max(lu, 1e-6)))
        k2 = max(1, math.ceil(self.min_tile_px / max(lv, 1e-6)))
        h, w = img.shape[:2]
        while k1 > 1 or k2 > 1:
            span = np.abs(k1 * u) + np.abs(k2 * v)
            if span[0] <= w - 2 and span[1] <= h - 2:
                break
            if k1 * lu >= k2 * lv and k1 > 1:
                k1 -= 1
            elif k2 > 1:
                k2 -= 1
            else:
                k1 -= 1
        return k1, k2

    def _lattice_tile(self, img, lattice: Lattice, seed: int, index: int):
        k1, k2 = self._periods(img, lattice)
        rng = np.random.default_rng(seed + index)
        phase = (0.0, 0.0) if index == 0 and seed == 0 else tuple(rng.uniform(-0.5, 0.5, 2))
        u, v, _ = rectangular_cell(lattice)
        side = min(k1 * np.hypot(*u), k2 * np.hypot(*v))
        overlap = int(np.clip(round(0.25 * side), 4, 32))
        # Every copy of the tile that the crop holds, registered and combined by their median: noise, a blemish
        # and the shading left in one repeat do not survive it.
        region, (th, tw), extra, copies = combined_region(img, lattice, (k1, k2), phase, extra=overlap)
        info = {"periods": [k1, k2], "phase": [float(phase[0]), float(phase[1])], "overlap": int(extra),
                "copies_combined": int(copies)}
        if extra >= 5:
            # The next period's first rows/columns are next to the tile's last ones: cut the wrap seam where
            # they agree with the tile's own first ones (identical for an exact repeat, so nothing changes).
            tile, q = make_tileable(region, tile_size=(th, tw), overlap=extra, offset=(0, 0), feather=1)
            info["cut_ratio"] = q["cut_ratio"]
            factor = float(np.clip((3.0 - q["cut_ratio"]) / 1.8, 0.3, 1.0))
        else:
            tile = region[:th, :tw]
            factor = 1.0
        return tile, lattice.confidence * factor, info

    # ------------------------------------------------------------------ prints
    def _print(self, img, samples, seed, progress, cancel, photo_white: float = FLAT_WHITE, garment=None):
        """The print's candidates on black, its colour in the flat render's light (photo_white, as a texture's
        is), so that a white logo and the fabric it was printed on keep their levels side by side. garment
        (HxW bool or None): the pixels of the garment; the others are left out of the fabric's model and are
        never print."""
        total = 2 + samples
        progress("segment", 0, total)
        h, w = img.shape[:2]
        lab = cv2.cvtColor(img, cv2.COLOR_RGB2Lab)
        lin = srgb_to_linear(img)
        border = max(2, int(round(0.04 * min(h, w))))
        frame = np.zeros((h, w), bool)
        frame[:border], frame[-border:], frame[:, :border], frame[:, -border:] = True, True, True, True
        on = np.ones((h, w), bool) if garment is None or garment.mean() < 0.5 else garment
        if (frame & on).sum() >= 12:
            frame &= on
        # Background model: start from the border median, then fit a smooth (quadratic) field to every pixel
        # close to it, twice, so a light gradient across the fabric does not read as print.
        bg_lab = np.median(lab[frame], axis=0)
        dist = np.linalg.norm(lab - bg_lab, axis=2)
        model_lab = np.broadcast_to(bg_lab, lab.shape)
        model_lin = np.broadcast_to(np.median(lin[frame], axis=0), lin.shape)
        for _ in range(2):
            near = dist < max(6.0, np.percentile(dist[frame], 75))
            near |= frame & (dist < np.percentile(dist[frame], 90))
            near &= on
            if near.sum() >= 12:
                model_lab = _fit_quadratic(lab, near)
                model_lin = np.clip(_fit_quadratic(lin, near), 1e-4, None)
            dist = np.linalg.norm(lab - model_lab, axis=2)
        dist = np.where(on, dist, 0.0).astype(np.float32)      # the backdrop is not print
        cancel.raise_if_cancelled()
        progress("segment", 1, total)
        # Otsu on the distance (8-bit, scaled to a high percentile), never below a just-visible difference.
        top = max(float(np.percentile(dist, 99.5)), 1e-3)
        d8 = np.clip(dist / top * 255.0, 0, 255).astype(np.uint8)
        otsu, _ = cv2.threshold(d8, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
        base_t = max(float(otsu) / 255.0 * top, 8.0)
        separability = _otsu_separability(dist, base_t)
        # Print colour, with the fabric's shading (the background model's luminance) divided out.
        y_model = model_lin @ np.array([0.2126, 0.7152, 0.0722], np.float32)
        shade = (y_model / max(float(y_model.mean()), 1e-4))[:, :, None]
        colour = to_flat_light(linear_to_srgb(np.clip(lin / np.clip(shade, 0.2, 5.0), 0.0, 1.0)), photo_white)
        rng = np.random.default_rng(seed)
        candidates, fractions, thresholds = [], [], []
        for i in range(samples):
            # candidate 1 is candidate 0 with the large parts the print encloses made opaque (light-on-light
            # prints); the others vary the threshold and the edge
            factor = 1.0 if i <= 1 else float(rng.uniform(0.8, 1.25))
            soft = 0.5 if i <= 1 else float(rng.uniform(0.35, 0.7))
            t = base_t * factor
            alpha = _print_alpha(dist, t, soft, min_area=max(4, int(5e-4 * h * w)), fill_enclosed=i == 1)
            unmixed, alpha = _unmixed_edge(colour, alpha, dist)
            cancel.raise_if_cancelled()
            progress("segment", 2 + i, total)
            size = output_size(h, w, self.min_out_px, self.max_out_px)
            g = encode_print(*_print_at_size(unmixed, alpha, size))
            candidates.append(np.clip(g, 0.0, 1.0).astype(np.float32))
            fractions.append(float((alpha > 0.5).mean()))
            thresholds.append(float(t))
        fraction = fractions[0]
        confidence = separability if 0.001 < fraction < 0.95 else 0.0
        details = {
            "confidence": float(confidence),
            "method": "print",
            "lattice": None,
            "background_rgb": [float(c) for c in linear_to_srgb(np.median(model_lin.reshape(-1, 3), axis=0))],
            "foreground_fraction": fractions,
            "thresholds": thresholds,
            "print_level": PRINT_LEVEL,
        }
        return candidates, details


def _unmixed_edge(colour: np.ndarray, alpha: np.ndarray, dist: np.ndarray, reach_px: float = 2.0
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The print's outermost opaque ring, unmixed: a photo's pixel on a print's edge is part print and part
    fabric, so its colour lies between the two (a grey outline round a white logo on a navy shirt). Each such
    pixel, within reach_px of the print's core (the mask eroded by one pixel), takes the core's nearest
    colour, and the share of the print it holds as its alpha: its colour distance from the fabric over the
    core's. Where a stroke has no core that near (a hairline), it is left as it is."""
    from scipy import ndimage
    inside = alpha >= 0.999
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3))
    core = cv2.erode(inside.astype(np.uint8), kernel).astype(bool)
    if not core.any():
        return colour, alpha
    away, (iy, ix) = ndimage.distance_transform_edt(~core, return_indices=True)
    ring = inside & ~core & (away <= reach_px)
    share = np.clip(dist / np.maximum(dist[iy, ix], 1e-6), 0.0, 1.0)
    alpha = np.where(ring, np.minimum(share, 0.999), alpha).astype(np.float32)
    colour = np.where(ring[:, :, None], colour[iy, ix], colour).astype(np.float32)
    return colour, alpha


def _print_at_size(colour: np.ndarray, alpha: np.ndarray, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """(colour, alpha) resampled to size = (h, w), each on its own: the colour first spread from the opaque
    pixels over the rest (print_alpha.dilate_colour), so that no black or ground colour is blended into the
    print's edge. Resampling the print once encoded on black instead puts values between black and the print
    colour at its edge, which the alpha rule reads as opaque: a dark outline round a white logo."""
    h, w = alpha.shape
    if size == (h, w):
        return colour, alpha
    from ..print_alpha import dilate_colour
    shrink = size[0] < h
    spread = dilate_colour(colour, alpha >= 0.999)
    colour = cv2.resize(spread, (size[1], size[0]), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_CUBIC)
    alpha = cv2.resize(alpha, (size[1], size[0]), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)
    return np.clip(colour, 0.0, 1.0).astype(np.float32), np.clip(alpha, 0.0, 1.0).astype(np.float32)


def encode_print(colour: np.ndarray, alpha: np.ndarray, level: float = PRINT_LEVEL) -> np.ndarray:
    """A print as a generated print on black: opaque pixels (alpha >= 0.999) are level + (1 - level) * colour
    (so every channel is >= level and both alpha rules read alpha 1 and the colour back exactly); the soft edge
    is grey below the level, level * alpha (the 'paper' rule reads alpha back exactly, the 'released' one
    1.2 alpha - 0.2, a slightly harder edge), with its colour left for print_alpha's dilation to fill in.
    Multiplying the colour by alpha instead would put a dark, opaque ring around the print."""
    opaque = alpha >= 0.999
    g = np.where(opaque[:, :, None], level + (1.0 - level) * colour,
                 (level * np.clip(alpha, 0.0, 1.0))[:, :, None])
    return g.astype(np.float32)


def _fit_quadratic(values: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Least-squares quadratic surface per channel over the masked pixels, evaluated everywhere."""
    h, w = mask.shape
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    yy, xx = yy / max(h - 1, 1) - 0.5, xx / max(w - 1, 1) - 0.5
    basis = np.stack([np.ones_like(xx), xx, yy, xx * xx, xx * yy, yy * yy], axis=-1)
    sel = basis[mask]
    step = max(1, len(sel) // 20000)              # a subsample is plenty for six coefficients
    coef, *_ = np.linalg.lstsq(sel[::step].astype(np.float64), values[mask][::step].astype(np.float64),
                               rcond=None)
    return (basis.reshape(-1, 6) @ coef.astype(np.float32)).reshape(h, w, -1).astype(np.float32)


def _otsu_separability(dist: np.ndarray, t: float) -> float:
    """Between-class over total variance of the distance split at t, in [0, 1]."""
    fg = dist > t
    p = fg.mean()
    if p <= 0 or p >= 1 or dist.var() < 1e-12:
        return 0.0
    m1, m0 = dist[fg].mean(), dist[~fg].mean()
    return float(np.clip(p * (1 - p) * (m1 - m0) ** 2 / dist.var(), 0.0, 1.0))


def _woven(cache: dict, delit: np.ndarray) -> WovenCheck:
    """The crop's warp-and-weft rebuild, made once per flatten (cache is that flatten's)."""
    if "woven" not in cache:
        cache["woven"] = woven_check(delit)
    return cache["woven"]


CENTRE_SHARE = 0.6       # the crop's centre window, as a share of each side, where a bent repeat is looked for


def _centre_window(image: np.ndarray, share: float = CENTRE_SHARE) -> np.ndarray:
    h, w = image.shape[:2]
    ch, cw = max(16, int(round(h * share))), max(16, int(round(w * share)))
    y0, x0 = max(0, (h - ch) // 2), max(0, (w - cw) // 2)
    return image[y0:y0 + ch, x0:x0 + cw]


def _print_alpha(dist: np.ndarray, t: float, soft: float, min_area: int, fill_enclosed: bool = False) -> np.ndarray:
    """Binary mask (distance > t) opened, closed, small specks dropped, opaque; with fill_enclosed, every large
    part the print encloses (not connected to the crop's border) made opaque too: a white face inside a
    cartoon's outline on a white shirt has the ground's colour, and only its being enclosed says it belongs to
    the print (but so does the garment seen through a ring or an outlined logo, which is why it is a choice,
    not the rule: filled by default, the synthetic print test split scores lower). Around the mask a soft edge: a ramp over [t (1 - soft), t (1 + soft)] in the one-pixel ring outside
    it, slightly blurred (alpha <= 0.95)."""
    mask = (dist > t).astype(np.uint8)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3))
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, kernel)
    mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, kernel)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    keep = np.zeros(n, bool)
    keep[1:] = stats[1:, cv2.CC_STAT_AREA] >= min_area
    mask = keep[labels].astype(np.uint8)
    if fill_enclosed and mask.any():
        n, labels, stats, _ = cv2.connectedComponentsWithStats((1 - mask).astype(np.uint8), connectivity=4)
        border = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
        enclosed = np.ones(n, bool)
        enclosed[border] = False
        # only a large enclosed part is the print's own ground-coloured fill (a face inside an outline); a
        # small one is a gap in it (a letter's counter, the hole of a ring) that shows the garment
        whole = float(mask.sum() + stats[enclosed, cv2.CC_STAT_AREA].sum())
        enclosed &= stats[:, cv2.CC_STAT_AREA] >= ENCLOSED_FILL_SHARE * whole
        mask = np.where(mask.astype(bool) | enclosed[labels], 1, 0).astype(np.uint8)
    inside = mask.astype(bool)
    grown = cv2.dilate(mask, kernel).astype(bool)
    ramp = np.clip((dist - t * (1 - soft)) / max(2 * soft * t, 1e-6), 0.0, 1.0)
    edge = cv2.GaussianBlur(np.where(inside, 1.0, np.where(grown, ramp, 0.0)).astype(np.float32), (0, 0), 0.6)
    # the print itself stays opaque; the soft edge lies outside it
    return np.where(inside, 1.0, np.minimum(edge, 0.95)).astype(np.float32)
