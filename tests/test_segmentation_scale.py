"""Garment mask (inference.segmentation) and proportion-aware tile size (inference.tile_scale).

Checked on the rendered sample photos, whose JSON sidecars give the crop, the tile size in cm, the tile's
size in pixels at the crop and the garment's pixel share. The garment width "at the crop's rows" that the
silhouette method needs is measured from the tee mesh itself: the mesh is projected with the sidecar's
camera and, at rows through the crop, rays through the silhouette's left and right edge pixels hit the
cloth; their separation along the camera's horizontal axis is the width the silhouette spans.

Run with -s to see the measured scale errors.
"""

import json
import time

import cv2
import numpy as np
import pytest

from conftest import ASSETS, PHOTOS, TEST_DATA

pytestmark = pytest.mark.slow          # GrabCut on three full photos: make test-fast leaves it out
from inference.extraction import ExtractionError
from inference.region import Region, parse_box, parse_quad
from inference.segmentation import GarmentSegmenter, garment_mask
from inference.tile_scale import (DEFAULT_GARMENT_WIDTH_CM, estimate_tile_scale, silhouette_heights,
                                  silhouette_widths)

TEE_MESH = ASSETS / "garments" / "gpg_tee" / "tee_sim.obj"
NAMES = ("sample_tee_check", "sample_print_tee", "sample_suit_knit_close")
TEES = ("sample_tee_check", "sample_print_tee")


def _read(name):
    from common.image_io import read_image
    folder = PHOTOS if (PHOTOS / f"{name}.png").is_file() else TEST_DATA / "photos"
    meta = json.loads((folder / f"{name}.json").read_text())
    return read_image(folder / f"{name}.png"), meta


@pytest.fixture(scope="module")
def photos():
    """name -> (image, meta, mask, seconds)"""
    out = {}
    for name in NAMES:
        image, meta = _read(name)
        t0 = time.perf_counter()
        mask = garment_mask(image)
        out[name] = (image, meta, mask, time.perf_counter() - t0)
    return out


# ---- the tee mesh seen through the sidecar's camera (Blender conventions) -----------------------------

class _Camera:
    def __init__(self, meta):
        cam = meta["camera"]
        self.w, self.h = meta["size"]
        self.longer = max(self.w, self.h)
        self.loc = np.asarray(cam["location_dm"], float) * 0.1                 # metres
        look = np.asarray(cam["look_dir"], float)
        self.look = look / np.linalg.norm(look)
        right = np.cross(self.look, [0.0, 0.0, 1.0])                           # Blender: Z up, no roll
        self.right = right / np.linalg.norm(right)
        self.up = np.cross(self.right, self.look)
        self.f = cam["lens_mm"] / cam["sensor_mm"] * self.longer               # sensor fit on the longer side
        self.sx, self.sy = cam["shift_x"] * self.longer, cam["shift_y"] * self.longer

    def project(self, x):
        d = x - self.loc
        z = d @ self.look
        return np.stack([self.w / 2 + self.f * (d @ self.right) / z - self.sx,
                         self.h / 2 - self.f * (d @ self.up) / z + self.sy], axis=1)

    def ray(self, px, py):
        xc = (px - self.w / 2 + self.sx) / self.f
        yc = -(py - self.h / 2 - self.sy) / self.f
        d = self.look + xc * self.right + yc * self.up
        return d / np.linalg.norm(d)


def _first_hit(origin, d, v0, e1, e2):
    """Nearest ray-triangle intersection (Moller-Trumbore over all triangles), or None."""
    p = np.cross(d, e2)
    det = (e1 * p).sum(1)
    ok = np.abs(det) > 1e-12
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    t0 = origin - v0
    u = (t0 * p).sum(1) * inv
    q = np.cross(t0, e1)
    v = (q * d).sum(1) * inv
    t = (e2 * q).sum(1) * inv
    good = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
    if not good.any():
        return None
    return origin + t[good].min() * d


@pytest.fixture(scope="module")
def tee_truth(photos):
    """name -> dict(silhouette=projected mesh mask, width_cm=mesh width at the crop rows, frontal_cm=...)"""
    from renderer.garment import load_garment
    garment = load_garment(TEE_MESH)            # pattern-spec sidecar: 1 unit = 1/300 m
    p = garment.positions.astype(np.float64)
    world = np.stack([p[:, 0], -p[:, 2], p[:, 1]], axis=1)     # OBJ Y-up -> Blender Z-up, placed as in the file
    faces = garment.faces.astype(np.int64)
    v0, e1, e2 = world[faces[:, 0]], world[faces[:, 1]] - world[faces[:, 0]], world[faces[:, 2]] - world[faces[:, 0]]
    out = {}
    for name in TEES:
        _, meta, _, _ = photos[name]
        cam = _Camera(meta)
        uv = cam.project(world)
        sil = np.zeros((cam.h, cam.w), np.uint8)
        for tri in np.round(uv[faces] * 16).astype(np.int32):
            cv2.fillConvexPoly(sil, tri, 1, shift=4)
        x, y, w, h = meta["crop_box_xywh"]
        widths = []
        for row in range(y, y + h, 8):
            xs = np.nonzero(sil[row])[0]
            a = _first_hit(cam.loc, cam.ray(xs.min() + 1.0, row + 0.5), v0, e1, e2)
            b = _first_hit(cam.loc, cam.ray(xs.max() + 0.0, row + 0.5), v0, e1, e2)
            if a is not None and b is not None:
                widths.append(100.0 * abs((b - a) @ cam.right))
        # the same rows measured straight across the garment's front (world X), as a frontal view would show
        band = (uv[:, 1] >= y) & (uv[:, 1] < y + h)
        zlo, zhi = world[band, 2].min(), world[band, 2].max()
        at = (world[:, 2] >= zlo) & (world[:, 2] <= zhi)
        frontal = 100.0 * float(np.ptp(world[at, 0]))
        out[name] = dict(silhouette=sil.astype(bool), width_cm=float(np.median(widths)), frontal_cm=frontal)
    return out


# ---- the mask ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", NAMES)
def test_mask_covers_the_garment(photos, name):
    image, meta, mask, _ = photos[name]
    assert mask.shape == image.shape[:2] and mask.dtype == bool
    frac = float(mask.mean())
    assert frac == pytest.approx(meta["garment_pixel_fraction"], rel=0.10), (frac, meta["garment_pixel_fraction"])
    x, y, w, h = meta["crop_box_xywh"]
    assert mask[y:y + h, x:x + w].mean() > 0.995


@pytest.mark.parametrize("name", TEES)
def test_mask_matches_projected_mesh(photos, tee_truth, name):
    _, _, mask, _ = photos[name]
    sil = tee_truth[name]["silhouette"]
    iou = (mask & sil).sum() / (mask | sil).sum()
    assert iou > 0.95, iou
    # the silhouette widths at the crop rows agree within 2%
    meta = photos[name][1]
    r = Region.box(*meta["crop_box_xywh"])
    ours, truth = silhouette_widths(mask, r).median_px, silhouette_widths(sil, r).median_px
    assert ours == pytest.approx(truth, rel=0.02)


def test_print_stays_inside_the_mask(photos):
    _, meta, mask, _ = photos["sample_print_tee"]
    x, y, w, h = meta["print"]["bbox_xywh"]
    assert mask[y:y + h, x:x + w].all()


def test_garment_running_off_the_photo(photos):
    _, meta, mask, _ = photos["sample_suit_knit_close"]
    assert mask[100:600, -1].all()             # the suit fills the upper right edge...
    assert mask[-1].mean() > 0.7               # ...and most of the bottom edge
    assert not mask[0, :20].any()              # the grey backdrop at the top-left stays background
    assert not mask[700:1100, :60].any()       # and so does the backdrop beside the arm
    r = Region.box(*meta["crop_box_xywh"])
    assert silhouette_widths(mask, r).truncated_share > 0.5



def test_box_seed_agrees_with_automatic(photos):
    image, _, auto, _ = photos["sample_print_tee"]
    ys, xs = np.nonzero(auto)
    box = (xs.min() - 30, ys.min() - 30, xs.max() - xs.min() + 60, ys.max() - ys.min() + 60)
    seg = GarmentSegmenter(image, seed_box=box)
    boxed = seg.run()
    assert seg.info.seed == "box"
    assert (boxed & auto).sum() / (boxed | auto).sum() > 0.98
    # nothing outside the box can be garment
    assert not boxed[:, : box[0]].any()


def _synthetic_scene():
    rng = np.random.default_rng(3)
    img = np.full((400, 500, 3), 0.8, np.float32)
    img[60:360, 150:350] = (0.15, 0.2, 0.45)            # the garment
    img[250:330, 30:110] = (0.16, 0.21, 0.44)           # a bag of the same colour, apart from it
    img += rng.normal(0, 0.01, img.shape).astype(np.float32)
    return np.clip(img, 0, 1)


def test_strokes_remove_and_add():
    img = _synthetic_scene()
    seg = GarmentSegmenter(img, max_side=320)
    first = seg.run()
    assert first[300, 70] and first[200, 250]            # both blobs kept (the bag is over 10% of the garment)
    # a background stroke over the bag removes it; a foreground stroke keeps a backdrop-coloured patch
    second = seg.refine([([(40, 260), (100, 320), (40, 320), (100, 260)], 12, False),
                         ([(420, 100)], 10, True)])
    assert not second[250:330, 30:110].any()
    assert second[200, 250]
    assert second[100, 420]
    one_shot = garment_mask(img, strokes=[([(70, 290)], 45, False)], max_side=320)
    assert not one_shot[250:330, 30:110].any() and one_shot[200, 250]


def test_foreground_stroke_claims_a_backdrop_coloured_part():
    # a pale part (nearly the backdrop's colour, so the automatic seed calls it background) far from the
    # garment, outside the window GrabCut first works on: a stroke along it must bring the whole part in,
    # not just the painted pixels (the first pass must not have frozen it as definite background)
    rng = np.random.default_rng(5)
    img = np.full((400, 500, 3), 0.80, np.float32)
    img[150:350, 60:200] = (0.15, 0.2, 0.45)
    img[40:140, 340:470] = (0.79, 0.785, 0.78)
    img = np.clip(img + rng.normal(0, 0.004, img.shape).astype(np.float32), 0, 1)
    seg = GarmentSegmenter(img, max_side=320)
    first = seg.run()
    assert first[250, 130] and first[40:140, 340:470].mean() < 0.05
    second = seg.refine([([(360, 90), (450, 90)], 30, True)])   # covers the part's middle 60%
    assert second[45:135, 345:465].mean() > 0.95, second[40:140, 340:470].mean()
    assert second[250, 130] and not second[200:300, 300:480].any()


@pytest.mark.parametrize("kwargs, words", [
    (dict(seed_box=(10, 10, 0, 5)), "positive size"),
    (dict(seed_box=(900, 900, 10, 10)), "outside"),
    (dict(seed_box="abc"), r"\(x, y, w, h\)"),
    (dict(strokes=[([(1, 1)], -2, True)]), "positive radius"),
    (dict(strokes=[(1, 2)]), "points, radius"),
    (dict(iterations=0), "iterations"),
])
def test_segmentation_errors(kwargs, words):
    with pytest.raises(ExtractionError, match=words):
        garment_mask(_synthetic_scene(), max_side=128, **kwargs)


# ---- tile scale on synthetic masks ---------------------------------------------------------------

def test_scale_ratio_on_a_rectangle():
    mask = np.zeros((400, 600), bool)
    mask[50:350, 100:500] = True                         # 400 px wide garment
    r = parse_box("200,100,100,50")
    ts = estimate_tile_scale(mask, r, garment_width_cm=40.0)
    assert ts.method == "silhouette" and ts.garment_width_cm == 40.0
    assert ts.width_cm == pytest.approx(10.0) and ts.height_cm == pytest.approx(5.0)
    # only the given-width and view terms remain when every row has the same width
    assert ts.sigma_cm == pytest.approx(10.0 * np.hypot(0.05, 0.08), rel=1e-6)
    half = estimate_tile_scale(mask, r, garment_width_cm=40.0, tile_fraction=(0.5, 0.25))
    assert (half.width_cm, half.height_cm) == pytest.approx((5.0, 1.25))
    default = estimate_tile_scale(mask, r)
    assert default.garment_width_cm == DEFAULT_GARMENT_WIDTH_CM
    assert default.sigma_cm > 2.5 * ts.sigma_cm                # the unknown prior dominates
    tall = estimate_tile_scale(mask, r, garment_width_cm=40.0, garment_height_cm=60.0)
    assert tall.height_cm == pytest.approx(50 * 60.0 / 300)
    near = estimate_tile_scale(mask, r, garment_width_cm=40.0, focal_px=2000.0)
    assert near.width_cm == pytest.approx(10.0 * (1 - 0.4 * 400 / 2000))   # front nearer than the edges
    assert near.sigma_cm < ts.sigma_cm


def test_scale_uses_the_rows_of_the_region_not_the_bounding_box():
    # a T: 600 px sleeves over rows 0-99, a 300 px torso below
    mask = np.zeros((500, 700), bool)
    mask[20:120, 50:650] = True
    mask[120:480, 200:500] = True
    low = estimate_tile_scale(mask, parse_box("300,300,60,60"), garment_width_cm=30.0)
    assert low.width_cm == pytest.approx(60 * 30.0 / 300)
    high = silhouette_widths(mask, parse_box("300,40,60,60"))
    assert high.median_px == 600
    # rows across the armpit: the IQR of the widths raises the uncertainty
    mixed = estimate_tile_scale(mask, parse_box("300,80,60,80"), garment_width_cm=30.0)
    assert mixed.sigma_cm / mixed.width_cm > 0.2


def test_run_extent_ignores_a_separate_arm():
    mask = np.zeros((300, 600), bool)
    mask[:, 200:400] = True            # torso, 200 px
    mask[50:250, 60:120] = True        # an arm hanging apart
    r = parse_box("250,100,50,50")
    assert silhouette_widths(mask, r, extent="span").median_px == 340
    assert silhouette_widths(mask, r, extent="run").median_px == 200


def test_quad_region_and_truncation_and_default():
    mask = np.zeros((400, 600), bool)
    mask[:, 100:500] = True
    q = parse_quad("200,100, 300,110, 305,200, 195,190")
    ts = estimate_tile_scale(mask, q, garment_width_cm=40.0)
    assert ts.width_cm == pytest.approx(q.width_px / 10.0)
    assert ts.height_cm == pytest.approx(q.height_px / 10.0)
    cut = np.zeros((400, 600), bool)
    cut[:, 100:] = True                # runs off the right edge
    tr = estimate_tile_scale(cut, parse_box("200,100,50,50"), garment_width_cm=40.0)
    assert tr.method == "silhouette_truncated" and tr.sigma_cm > 0.45 * tr.width_cm
    none = np.zeros((400, 600), bool)
    none[300:, :] = True
    d = estimate_tile_scale(none, parse_box("200,100,60,50"))
    assert d.method == "default" and d.width_cm == pytest.approx(60 * 40.0 / 600)
    assert d.sigma_cm >= d.width_cm
    heights = silhouette_heights(mask, parse_box("200,100,10,10"))
    assert (heights == 400).all()


@pytest.mark.parametrize("kwargs, words", [
    (dict(tile_fraction=(0.0, 1.0)), "tile_fraction"),
    (dict(tile_fraction=(float("nan"), 1.0)), "tile_fraction"),
    (dict(tile_fraction="x"), "tile_fraction"),
    (dict(garment_width_cm=-3), "garment width"),
    (dict(garment_width_cm=float("inf")), "garment width"),
    (dict(extent="bbox"), "extent"),
    (dict(focal_px=0), "focal length"),
])
def test_scale_errors(kwargs, words):
    mask = np.ones((100, 100), bool)
    with pytest.raises(ExtractionError, match=words):
        estimate_tile_scale(mask, parse_box("10,10,20,20"), **kwargs)
    with pytest.raises(ExtractionError, match="outside"):
        estimate_tile_scale(mask, parse_box("90,10,20,20"))


# ---- tile scale on the sample photos --------------------------------------------------------------

def _crop_scale(meta, mask, width_cm, focal=False):
    x, y, w, h = meta["crop_box_xywh"]
    frac = meta["crop_tile_px_at_centre"] / w              # the tile's share of the crop
    cam = meta["camera"]
    focal_px = cam["lens_mm"] / cam["sensor_mm"] * max(meta["size"]) if focal else None
    return estimate_tile_scale(mask, Region.box(x, y, w, h), garment_width_cm=width_cm,
                               tile_fraction=(frac, frac), focal_px=focal_px)


@pytest.mark.parametrize("name", TEES)
def test_tile_size_on_the_tees(photos, tee_truth, name):
    _, meta, mask, _ = photos[name]
    truth = meta["tile_cm"]
    width = tee_truth[name]["width_cm"]
    assert 25.0 < width < 35.0                   # torso seen at ~30 degrees, well under the 59.9 cm bbox
    good = _crop_scale(meta, mask, width)
    default = _crop_scale(meta, mask, None)
    frontal = _crop_scale(meta, mask, tee_truth[name]["frontal_cm"])
    good_f = _crop_scale(meta, mask, width, focal=True)
    default_f = _crop_scale(meta, mask, None, focal=True)
    err = lambda ts: ts.width_cm / truth - 1.0
    print(f"\n{name}: tile {truth} cm; mesh width at crop rows {width:.1f} cm -> {good.width_cm:.2f} cm "
          f"({100 * err(good):+.1f}%, sigma {good.sigma_cm:.2f}); with focal_px {good_f.width_cm:.2f} cm "
          f"({100 * err(good_f):+.1f}%, sigma {good_f.sigma_cm:.2f}); frontal width "
          f"{tee_truth[name]['frontal_cm']:.1f} cm -> {frontal.width_cm:.2f} ({100 * err(frontal):+.1f}%); "
          f"default {DEFAULT_GARMENT_WIDTH_CM:g} cm -> {default.width_cm:.2f} ({100 * err(default):+.1f}%, "
          f"sigma {default.sigma_cm:.2f}); default + focal_px {default_f.width_cm:.2f} ({100 * err(default_f):+.1f}%)")
    assert good.method == default.method == "silhouette"
    assert good.width_cm == pytest.approx(good.height_cm)
    # with the right width the remaining error is the perspective bias (the front is nearer than the
    # silhouette's edges): measured about +10% here
    assert abs(err(good)) < 0.15
    # the reported uncertainty is honest: the error lies within 2 sigma, with and without the width
    assert abs(good.width_cm - truth) < 2.0 * good.sigma_cm
    assert abs(default.width_cm - truth) < 2.5 * default.sigma_cm
    # the focal length removes most of that bias
    assert abs(err(good_f)) < 0.06 and abs(err(good_f)) < abs(err(good))
    assert abs(good_f.width_cm - truth) < 2.0 * good_f.sigma_cm


def test_tile_size_on_the_close_up(photos):
    _, meta, mask, _ = photos["sample_suit_knit_close"]
    ts = _crop_scale(meta, mask, None)
    print(f"\nsample_suit_knit_close: tile {meta['tile_cm']} cm; default width -> {ts.width_cm:.2f} cm "
          f"({100 * (ts.width_cm / meta['tile_cm'] - 1):+.1f}%), method {ts.method}, sigma {ts.sigma_cm:.2f}")
    # the suit runs off the photo at the crop's rows: the silhouette is only a lower bound, and says so
    assert ts.method == "silhouette_truncated"
    assert ts.sigma_cm > 0.45 * ts.width_cm


# ---- the garment in hand (inference.garment_profile) --------------------------------------------------

def _tee_like_mesh():
    """A flat-ish tee: a torso box 50 cm wide and 70 cm tall with two sleeves 20 cm long reaching out from
    its top 18 cm, as triangles (metres, Y up, facing +Z)."""
    import trimesh
    parts = [trimesh.creation.box((0.50, 0.70, 0.20)),
             trimesh.creation.box((0.20, 0.18, 0.12)).apply_translation((0.35, 0.26, 0)),
             trimesh.creation.box((0.20, 0.18, 0.12)).apply_translation((-0.35, 0.26, 0))]
    parts = [p.subdivide().subdivide() for p in parts]
    mesh = trimesh.util.concatenate(parts)
    return np.asarray(mesh.vertices, np.float32), np.asarray(mesh.faces, np.int64)


def _silhouette(positions, faces, px_per_cm, yaw_deg, top_row, size=(900, 700)):
    """The mesh's orthographic silhouette: turned yaw_deg about Y, px_per_cm, its top at top_row, centred."""
    a = np.radians(yaw_deg)
    p = np.asarray(positions, np.float64) * 100
    x = p[:, 0] * np.cos(a) + p[:, 2] * np.sin(a)
    u = size[1] / 2 + x * px_per_cm
    v = top_row + (p[:, 1].max() - p[:, 1]) * px_per_cm
    mask = np.zeros(size, np.uint8)
    pts = np.stack([u, v], -1)[faces].round().astype(np.int32)
    cv2.fillPoly(mask, list(pts), 1)
    return mask.astype(bool)


@pytest.mark.parametrize("yaw, top, tolerance", [(0, 60, 0.02), (30, 60, 0.02), (-20, -100, 0.05)])
def test_the_garments_own_profile_gives_pixels_per_cm(yaw, top, tolerance):
    """The silhouette of the mesh itself, at a known scale and turn, is matched back to within 2 %; where the
    photo cuts off its upper part (top=-100: the sleeves half show) scale and turn partly trade off, 5 %;
    another shape does not match."""
    from inference.garment_profile import fit_profile, garment_profile
    positions, faces = _tee_like_mesh()
    profile = garment_profile(positions, faces)
    assert profile.height_cm == pytest.approx(70.0, abs=0.5)
    assert profile.widths_cm[profile.yaws_deg.index(0)].max() == pytest.approx(90.0, abs=1.0)   # sleeve to sleeve
    mask = _silhouette(positions, faces, 9.0, yaw, top)
    fit = fit_profile(mask, profile)
    assert fit is not None and abs(fit.px_per_cm / 9.0 - 1) < tolerance, fit
    assert abs(fit.top_row - top) < 0.03 * 70 * 9.0
    disc = np.zeros((900, 700), np.uint8)
    cv2.circle(disc, (350, 450), 300, 1, -1)
    assert fit_profile(disc.astype(bool), profile) is None


def test_garment_tile_scale_and_a_mismatch_falls_back():
    """With a profile the tile size is region px / (pixels per cm) x its fraction, method 'garment'; when the
    photo does not show this garment the width prior is used and the result says why."""
    from inference.garment_profile import garment_profile
    from inference.pipeline import suggest_tile_scale
    positions, faces = _tee_like_mesh()
    profile = garment_profile(positions, faces)
    mask = _silhouette(positions, faces, 9.0, 0, 60)
    region = parse_box("300,300,90,90")
    info = {}
    scale = suggest_tile_scale(np.zeros((900, 700, 3), np.float32), region, {"tile_fraction": (0.5, 1.0)},
                               mask, garment_profile=profile, info=info)
    assert scale.method == "garment" and info["garment_fit"]["cost"] < 0.05
    assert scale.width_cm == pytest.approx(90 * 0.5 / 9.0, rel=0.03)
    assert scale.height_cm == pytest.approx(90 / 9.0, rel=0.03)
    assert scale.garment_width_cm == pytest.approx(50.0, abs=1.5)       # torso width at the region's rows
    disc = np.zeros((900, 700), np.uint8)
    cv2.circle(disc, (350, 450), 300, 1, -1)
    info = {}
    fallback = suggest_tile_scale(np.zeros((900, 700, 3), np.float32), region, {}, disc.astype(bool),
                                  garment_profile=profile, info=info)
    assert fallback.method != "garment" and "does not match" in info["garment_fit"]


def test_the_apps_default_sample_is_measured_with_its_garment(tmp_path):
    """The app's default photo and garment (the check tee, seen 32 degrees from the front): the tile size from
    the garment in hand is within 10 % of the truth, where the 40 cm width prior is 51 % off; the CLI takes the
    garment with --garment and records it."""
    import subprocess
    import sys
    meta = json.loads((PHOTOS / "sample_tee_check.json").read_text())
    x, y, w, h = meta["crop_box_xywh"]
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "app.cli", "extract", str(PHOTOS / "sample_tee_check.png"),
                        "--box", f"{x},{y},{w},{h}", "--garment", str(TEE_MESH), "--samples", "3", "-o", str(out),
                        "--glb", str(tmp_path / "tee.glb")],
                       capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr
    info = json.loads((out / "meta.json").read_text())
    fraction = info["info"]["tile_fraction"][0]
    truth = w * fraction * meta["tile_cm"] / meta["crop_tile_px_at_centre"]
    assert info["tile_size_cm"]["method"] == "garment"
    assert abs(info["tile_size_cm"]["width"] / truth - 1) < 0.10, (info["tile_size_cm"], truth)
    # each sample's own size: the third is the whole crop made tileable, the crop's width in cm
    sizes = info["info"]["candidate_tile_cm"]
    assert len(sizes) == 3 and sizes[0][0] == pytest.approx(info["tile_size_cm"]["width"], rel=1e-3)
    crop_cm = w * meta["tile_cm"] / meta["crop_tile_px_at_centre"]
    assert info["info"]["candidates"][2]["method"] == "periodic"
    assert abs(sizes[2][0] / crop_cm - 1) < 0.10, (sizes, crop_cm)
    # --glb: the garment wearing the texture at that size, in one go
    blob = (tmp_path / "tee.glb").read_bytes()
    assert blob[:4] == b"glTF" and len(blob) > 10_000
    tile = info["tile_size_cm"]["width"]
    gltf = json.loads(blob[20:20 + int.from_bytes(blob[12:16], "little")])
    assert any(abs(m.get("extras", {}).get("tile_cm", [0])[0] - tile) < 1e-3 for m in gltf["materials"])
