"""The captured region: parsing, corner ordering, validation and rectification (inference.region)."""

import itertools

import cv2
import numpy as np
import pytest

from inference.extraction import ExtractionError
from inference.region import Region, order_quad, output_size, parse_box, parse_quad, rectify

from conftest import checker


# ---- parsing -------------------------------------------------------------------------------------------

def test_parse_box_forms():
    r = parse_box("10,20,30,40")
    assert (r.kind, r.x, r.y, r.w, r.h) == ("box", 10, 20, 30, 40)
    assert parse_box(" 10 20, 30  40 ").bounds() == (10, 20, 40, 60)
    assert r.width_px == 30 and r.height_px == 40


@pytest.mark.parametrize("text, words", [
    ("1,2,3", "4 numbers"),
    ("1,2,3,4,5", "4 numbers"),
    ("", "4 numbers"),
    ("a,2,3,4", "not a number"),
    ("nan,0,10,10", "finite"),
    ("0,0,inf,10", "finite"),
    ("0,0,0,10", "no area"),
    ("0,0,10,-5", "no area"),
    ("0,0,1,10", "too thin"),
])
def test_parse_box_errors(text, words):
    with pytest.raises(ExtractionError, match=words):
        parse_box(text)


def test_box_constructor_rejects_nan():
    with pytest.raises(ExtractionError, match="finite"):
        Region.box(float("nan"), 0, 10, 10)


PERSPECTIVE_QUAD = [(112.0, 64.0), (520.0, 90.0), (560.0, 410.0), (70.0, 380.0)]   # TL, TR, BR, BL


def test_quad_any_order_gives_tl_tr_br_bl():
    for perm in itertools.permutations(PERSPECTIVE_QUAD):
        text = ",".join(f"{x},{y}" for x, y in perm)
        r = parse_quad(text)
        assert r.kind == "quad"
        np.testing.assert_allclose(r.corners(), PERSPECTIVE_QUAD)


def test_quad_rotated_square_starts_up_left():
    # a square rotated by 30 degrees: the corner up-left of the centre comes first, then clockwise
    c, s = np.cos(np.radians(30)), np.sin(np.radians(30))
    base = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float) * 50
    pts = base @ np.array([[c, s], [-s, c]]) + 200
    r = Region.from_quad(pts[[2, 0, 3, 1]])
    got = r.corners()
    centre = got.mean(axis=0)
    first = got[0] - centre
    assert first[0] < 0 and first[1] < 0
    # clockwise on screen (y down): positive shoelace sum
    x, y = got[:, 0], got[:, 1]
    assert np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)) > 0
    assert r.width_px == pytest.approx(100.0) and r.height_px == pytest.approx(100.0)


def test_quad_mean_edge_lengths():
    r = Region.from_quad(PERSPECTIVE_QUAD)
    top = np.hypot(520 - 112, 90 - 64)
    bottom = np.hypot(560 - 70, 410 - 380)
    left = np.hypot(112 - 70, 64 - 380)
    right = np.hypot(560 - 520, 410 - 90)
    assert r.width_px == pytest.approx((top + bottom) / 2)
    assert r.height_px == pytest.approx((left + right) / 2)


@pytest.mark.parametrize("text, words", [
    ("0,0,10,0,20,0,30,0", "zero area|degenerate|coincide"),          # collinear
    ("0,0,100,0,100,0,0,100", "degenerate"),                          # repeated corner
    ("0,0,100,0,50,30,50,100", "not convex"),                         # one corner inside the others
    ("5,5,5,5,5,5,5,5", "coincide"),
    ("0,0,100,0,100,nan,0,100", "finite"),
    ("0,0,100,0,100,100", "8 numbers"),
    ("0,0,100,0,100,100,0,100,5", "8 numbers"),
])
def test_quad_errors(text, words):
    with pytest.raises(ExtractionError, match=words):
        parse_quad(text)


def test_quad_from_points_wrong_count_and_nan():
    with pytest.raises(ExtractionError, match="exactly 4"):
        Region.from_quad([(0, 0), (1, 0), (1, 1)])
    with pytest.raises(ExtractionError, match="finite"):
        Region.from_quad([(0, 0), (10, 0), (10, np.nan), (0, 10)])


def test_bow_tie_order_is_untangled():
    # TL, BR, TR, BL would self-intersect if taken in the given order
    r = parse_quad("0,0, 100,100, 100,0, 0,100")
    np.testing.assert_allclose(r.corners(), [(0, 0), (100, 0), (100, 100), (0, 100)])


def test_order_quad_is_exposed():
    np.testing.assert_allclose(order_quad(np.array([(10, 10), (0, 0), (10, 0), (0, 10)], float)),
                               [(0, 0), (10, 0), (10, 10), (0, 10)])


# ---- validation against the image --------------------------------------------------------------------

def test_box_inside_validates():
    r = parse_box("0,0,640,480")
    assert r.validate(640, 480) is r


@pytest.mark.parametrize("text, words", [
    ("600,100,100,100", "extends 60.0 px outside the 640x480"),
    ("-20,0,100,100", "extends 20.0 px outside"),
    ("700,100,50,50", "entirely outside"),
    ("0,-200,50,50", "entirely outside"),
])
def test_box_outside_rejected(text, words):
    with pytest.raises(ExtractionError, match=words):
        parse_box(text).validate(640, 480)


def test_quad_outside_rejected():
    r = parse_quad("-10,0, 100,0, 100,100, 0,100")
    with pytest.raises(ExtractionError, match="quad .* outside"):
        r.validate(640, 480)
    with pytest.raises(ExtractionError, match="outside"):
        rectify(np.zeros((480, 640, 3), np.float32), r)


def test_half_pixel_tolerance():
    parse_box("0,0,640.4,480").validate(640, 480)


def test_clipped_to_small_overshoot_and_refusals():
    clipped, msg = parse_box("600,100,50,50").clipped_to(640, 480)
    assert (clipped.x, clipped.y, clipped.w, clipped.h) == (600, 100, 40, 50)
    assert "clipped" in msg and "20.0%" in msg
    same, msg = parse_box("10,10,50,50").clipped_to(640, 480)
    assert msg == "" and same.w == 50
    with pytest.raises(ExtractionError, match="outside"):
        parse_box("620,100,50,50").clipped_to(640, 480)       # 60% outside: not the crop the user meant
    with pytest.raises(ExtractionError, match="entirely outside"):
        parse_box("700,100,50,50").clipped_to(640, 480)


# ---- helpers for the tile-scale code ------------------------------------------------------------------

def test_bounds_rows_and_widths_at_rows():
    box = parse_box("10,20,30,5")
    assert box.bounds() == (10, 20, 40, 25)
    np.testing.assert_array_equal(box.rows(), [20, 21, 22, 23, 24])
    xl, xr = box.width_px_at_rows([19, 20, 24, 25])
    assert np.isnan(xl[0]) and np.isnan(xl[3])
    np.testing.assert_allclose(xr[1:3] - xl[1:3], 30)

    diamond = parse_quad("50,0, 100,50, 50,100, 0,50")
    xl, xr = diamond.width_px_at_rows([0, 49, 99])
    np.testing.assert_allclose(xr - xl, [1.0, 99.0, 1.0])
    assert diamond.rows(image_height=60)[-1] == 59


# ---- rectification -----------------------------------------------------------------------------------

def _warped_checker(quad, size=(640, 480), tile=240, squares=8, blur=1.5):
    """A smooth checker of tile x tile px warped into a size canvas so its corners land on quad."""
    src = checker(tile, squares, a=(0.1, 0.2, 0.3), b=(0.9, 0.8, 0.7))
    src = cv2.GaussianBlur(src, (0, 0), blur)
    s = np.array([[-0.5, -0.5], [tile - 0.5, -0.5], [tile - 0.5, tile - 0.5], [-0.5, tile - 0.5]], np.float32)
    d = np.asarray(quad, np.float32) - 0.5
    m = cv2.getPerspectiveTransform(s, d)
    canvas = cv2.warpPerspective(src, m, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                                 borderValue=(0.5, 0.5, 0.5))
    return src, canvas


def test_rectify_perspective_checker_back_to_upright():
    src, photo = _warped_checker(PERSPECTIVE_QUAD)
    shuffled = [PERSPECTIVE_QUAD[i] for i in (2, 0, 3, 1)]
    r = Region.from_quad(shuffled)
    out = rectify(photo, r)
    assert out.dtype == np.float32 and out.shape[2] == 3
    assert (out.shape[1], out.shape[0]) == output_size(r)
    back = cv2.resize(out, (src.shape[1], src.shape[0]), interpolation=cv2.INTER_AREA)
    err = np.abs(back - src)
    # away from a 3 px frame (edge resampling), the checker comes back nearly exactly
    assert err[3:-3, 3:-3].mean() < 0.02, err[3:-3, 3:-3].mean()
    assert np.percentile(err[3:-3, 3:-3], 99) < 0.15
    # a wrong corner order would mirror or rotate it: the error would be of the order of the contrast
    wrong = np.abs(back[:, ::-1] - src)[3:-3, 3:-3].mean()
    assert wrong > 0.2


def test_rectify_size_follows_mean_edges_and_caps():
    r = Region.from_quad(PERSPECTIVE_QUAD)
    w, h = output_size(r, max_side=4096)
    assert (w, h) == (round(r.width_px), round(r.height_px))
    w2, h2 = output_size(r, max_side=128)
    assert max(w2, h2) == 128
    assert w2 / h2 == pytest.approx(r.width_px / r.height_px, rel=0.02)
    img = np.random.default_rng(0).random((480, 640, 3)).astype(np.float32)
    out = rectify(img, r, max_side=128)
    assert max(out.shape[:2]) == 128
    box = rectify(img, parse_box("100,50,400,200"), max_side=100)
    assert box.shape == (50, 100, 3)
    exact = rectify(img, parse_box("100,50,40,20"))
    np.testing.assert_array_equal(exact, img[50:70, 100:140])


def test_rectify_downscale_averages_instead_of_aliasing():
    # one-pixel stripes seen through a big quad and reduced ~8x: the result must be an even grey
    img = np.zeros((600, 800), np.float32)
    img[:, ::2] = 1.0
    r = parse_quad("20,30, 780,10, 790,590, 10,570")
    out = rectify(img, r, max_side=96)
    assert out.ndim == 2 and max(out.shape) == 96
    assert abs(float(out.mean()) - 0.5) < 0.03
    assert float(out[2:-2, 2:-2].std()) < 0.05
    # a quad larger than the intermediate cap goes through the low-pass branch
    big = np.zeros((2400, 3000), np.float32)
    big[::2] = 1.0
    r = parse_quad("10,40, 2990,10, 2980,2390, 20,2350")
    out = rectify(big, r, max_side=64)
    assert max(out.shape) == 64
    assert abs(float(out.mean()) - 0.5) < 0.03
    assert float(out[2:-2, 2:-2].std()) < 0.05


def test_rectify_many_channels_and_uint8():
    img = np.random.default_rng(1).random((100, 120, 6)).astype(np.float32)
    r = parse_quad("10,10, 100,12, 98,90, 12,88")
    out = rectify(img, r)
    assert out.shape[2] == 6
    first = rectify(np.ascontiguousarray(img[:, :, :3]), r)
    np.testing.assert_allclose(out[:, :, :3], first, atol=1e-6)
    u8 = rectify((img[:, :, :3] * 255).astype(np.uint8), r)
    assert u8.dtype == np.uint8


def test_rectify_bad_image():
    with pytest.raises(ExtractionError, match="shape"):
        rectify(np.zeros((0, 10, 3), np.float32), parse_box("0,0,5,5"))
