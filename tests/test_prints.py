"""Procedural print/logo generator: contract of the RGBA output, variety, and the training helpers."""

import json

import cv2
import numpy as np
import pytest

from inference.synth import prints as P
from inference.synth.prints import PrintArt, ensure_visible_on, generate_print, luma, print_on_black

SEEDS = range(50)


@pytest.fixture(scope="module")
def arts():
    return {s: generate_print(s, 256) for s in SEEDS}


def test_deterministic_per_seed():
    a, b = generate_print(7), generate_print(7)
    assert isinstance(a, PrintArt)
    assert np.array_equal(a.rgba, b.rgba) and a.kind == b.kind and a.params == b.params
    c = generate_print(8)
    assert not (c.rgba.shape == a.rgba.shape and np.array_equal(c.rgba, a.rgba))


def test_default_size_dtype_and_range():
    art = generate_print(3)
    assert art.rgba.shape == (512, 512, 4) and art.rgba.dtype == np.float32
    assert np.isfinite(art.rgba).all()
    assert art.rgba.min() >= 0.0 and art.rgba.max() <= 1.0
    assert generate_print(3, 96).rgba.shape == (96, 96, 4)


def test_alpha_zero_on_border_and_one_inside(arts):
    for s, art in arts.items():
        a = art.rgba[..., 3]
        border = np.concatenate([a[0], a[-1], a[:, 0], a[:, -1]])
        assert (border == 0.0).all(), s
        assert a.min() >= 0.0 and a.max() <= 1.0, s
        assert (a == 1.0).sum() > 50, s           # solid ink is exactly opaque
        assert (a == 0.0).mean() > 0.05, s        # and there is transparent canvas around it
        # anti-aliased edges exist but are a minority of the inked pixels (alpha is near-binary)
        partial = ((a > 0) & (a < 1)).sum()
        assert 0 < partial < 0.6 * (a > 0).sum(), s


def test_art_fits_the_margin_and_touches_it(arts):
    for s, art in arts.items():
        a = art.rgba[..., 3]
        ys, xs = np.nonzero(a)
        n = a.shape[0]
        span = max(ys.max() - ys.min(), xs.max() - xs.min()) + 1
        # the art is scaled so its longer side fills the canvas minus a 3-8 % margin on each side
        assert 0.8 * n <= span <= n - 2, s
        cy, cx = (ys.min() + ys.max()) / 2, (xs.min() + xs.max()) / 2
        assert abs(cy - (n - 1) / 2) < 0.06 * n and abs(cx - (n - 1) / 2) < 0.06 * n, s


def test_params_json_and_kinds(arts):
    kinds = {art.kind for art in arts.values()}
    assert len(kinds) >= 4, kinds
    assert kinds <= set(P.KINDS)
    for s, art in arts.items():
        back = json.loads(json.dumps(art.params))
        assert back["kind"] == art.kind and back["seed"] == s
        assert all(len(c) == 3 and all(0 <= v <= 1 for v in c) for c in back["palette"])
    assert any(len(art.params["palette"]) == 1 for art in arts.values())     # monochrome prints
    assert any(len(art.params["palette"]) >= 3 for art in arts.values())     # multi-colour prints
    assert any(art.params["texts"] for art in arts.values() if art.kind == "badge")


def _colour_components(art):
    r = art.rgba
    opaque = r[..., 3] > 0.5
    pal = np.array(art.params["palette"], np.float32)
    idx = np.argmin(((r[..., None, :3] - pal[None, None]) ** 2).sum(-1), -1)
    n = 0
    for k in range(len(pal)):
        n += cv2.connectedComponents((opaque & (idx == k)).astype(np.uint8))[0] - 1
    return n


def test_text_prints_have_letter_structure(arts):
    texts = [art for art in arts.values() if art.kind == "text"]
    assert len(texts) >= 5
    for art in texts:
        assert art.params["texts"] and all(isinstance(t, str) and t for t in art.params["texts"])
        assert _colour_components(art) >= 3, art.params


def test_print_on_black_is_colour_times_alpha(arts):
    for art in list(arts.values())[:10]:
        pob = print_on_black(art.rgba)
        assert pob.shape == art.rgba.shape[:2] + (3,) and pob.dtype == np.float32
        assert np.array_equal(pob, art.rgba[..., :3] * art.rgba[..., 3:4])
        assert (pob[art.rgba[..., 3] == 0] == 0).all()


def test_transparent_colour_is_bled_not_black():
    # straight alpha: colour under alpha 0 is undefined; it is filled from the nearby ink
    for s in SEEDS:
        art = generate_print(s, 128)
        if art.params["palette_name"] == "mono_white":
            r = art.rgba
            assert np.allclose(r[..., :3][r[..., 3] == 0], 1.0, atol=1e-4)
            return
    raise AssertionError("no white print among the seeds: pick seeds that give one")


def _black_print():
    for s in range(200):
        art = generate_print(s, 128)
        if art.params["palette_name"] == "mono_black":
            return art
    raise AssertionError("no black print in 200 seeds")


def test_black_print_switches_to_white_on_dark_fabric():
    art = _black_print()
    out, switched = ensure_visible_on(art.rgba, (0.1, 0.08, 0.12))
    assert switched
    assert np.array_equal(out[..., 3], art.rgba[..., 3])
    opaque = art.rgba[..., 3] >= 0.5
    assert luma(out[..., :3])[opaque].min() > 0.95
    assert out is not art.rgba and luma(art.rgba[..., :3])[opaque].max() < 0.1   # input untouched
    # an image as the background works too
    img = np.full((8, 8, 3), 0.05, np.float32)
    assert ensure_visible_on(art.rgba, img)[1]


def test_black_print_stays_black_on_light_fabric():
    art = _black_print()
    out, switched = ensure_visible_on(art.rgba, (0.8, 0.75, 0.7))
    assert not switched
    assert np.array_equal(out, art.rgba)


def test_light_print_on_dark_fabric_is_left_alone():
    rgba = np.zeros((32, 32, 4), np.float32)
    rgba[8:24, 8:24] = (0.9, 0.2, 0.2, 1.0)
    out, switched = ensure_visible_on(rgba, (0.05, 0.05, 0.05))
    assert not switched and np.array_equal(out, rgba)


def test_visibility_thresholds():
    assert P.DARK_PRINT_LUMA == 0.15 and P.DARK_BACKGROUND_LUMA == 0.25
    rgba = np.zeros((16, 16, 4), np.float32)
    rgba[4:12, 4:12, 3] = 1.0
    rgba[4:12, 4:12, :3] = 0.14                                    # just below the print threshold
    assert ensure_visible_on(rgba, (0.24, 0.24, 0.24))[1]
    assert not ensure_visible_on(rgba, (0.26, 0.26, 0.26))[1]      # background not dark
    rgba[4:12, 4:12, :3] = 0.16
    assert not ensure_visible_on(rgba, (0.0, 0.0, 0.0))[1]         # print not dark
    assert not ensure_visible_on(np.zeros((4, 4, 4), np.float32), (0, 0, 0))[1]   # empty print


@pytest.mark.parametrize("font", [
    {"backend": "cv2", "name": "sans", "wght": 700, "slant": 0.0},
    {"backend": "cv2", "name": "sans", "wght": 300, "slant": 0.2},
    {"backend": "hershey", "name": "FONT_HERSHEY_TRIPLEX", "italic": True, "thickness": 0.12, "slant": 0.0},
])
def test_opencv_text_backends_render(font):
    if font["backend"] == "cv2" and P._cv2_face() is None:
        pytest.skip("machine: OpenCV built without FontFace")
    patch, baseline = P._render_line("Hamburg", font, 60)
    assert patch.dtype == np.uint8 and patch.max() == 255
    assert 40 <= baseline <= patch.shape[0]
    assert patch.shape[1] > 2 * patch.shape[0]


def test_truetype_fonts_render_when_present():
    if not P.TTF_FONTS:
        pytest.skip("machine: no TrueType fonts installed")
    for path in P.TTF_FONTS[:4]:
        font = {"backend": "ttf", "name": "x", "path": path, "stroke": 0.0, "slant": 0.0}
        patch, baseline = P._render_line("Hamburg", font, 60)
        assert patch.max() == 255 and abs(baseline - 60) <= 4  # the cap height H is 60 px above it


def test_works_without_truetype_fonts(monkeypatch):
    monkeypatch.setattr(P, "TTF_FONTS", ())
    for s in range(12):
        art = generate_print(s, 128)
        assert all(f["backend"] != "ttf" for f in art.params["fonts"])
        assert (art.rgba[..., 3] == 1).any()


def test_hershey_sampling_path(monkeypatch):
    # on OpenCV 4 the Hershey faces are sampled; force that branch so it is exercised on OpenCV 5 too
    monkeypatch.setattr(P, "HERSHEY_AVAILABLE", True)
    monkeypatch.setattr(P, "TTF_FONTS", ())
    seen = set()
    for s in range(30):
        art = generate_print(s, 128)
        seen |= {f["backend"] for f in art.params["fonts"]}
        assert (art.rgba[..., 3] == 1).any() and (art.rgba[..., 3][0] == 0).all()
    assert seen == {"hershey"}
