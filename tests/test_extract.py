"""The one extraction call and the `extract` command: sample photos in, texture sets out; every kind of bad
input gets one clear line and exit status 2 and leaves no files; cancelling leaves nothing behind."""

import json
import subprocess
import sys

import numpy as np
import pytest

from conftest import PHOTOS, ROOT

pytestmark = pytest.mark.slow          # renders, trains, or runs the CLI and the app: make test-fast leaves it out



def _cli(*args, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "app.cli", "extract", *map(str, args)], cwd=cwd, capture_output=True,
                          text=True, timeout=180)


def test_texture_extraction_writes_a_tileable_set(tmp_path):
    from inference.tileability import wrap_seam_ratio
    from common.image_io import read_image
    meta = json.loads((PHOTOS / "sample_tee_check.json").read_text())
    x, y, w, h = meta["crop_box_xywh"]
    out = tmp_path / "check"
    r = _cli(PHOTOS / "sample_tee_check.png", "--box", f"{x},{y},{w},{h}", "-o", out)
    assert r.returncode == 0, r.stderr
    names = {p.name for p in out.iterdir()}
    assert {"texture.png", "texture_1.png", "texture_2.png", "albedo.png", "normal.png", "roughness.png",
            "metallic.png", "meta.json"} <= names
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]          # no staging left
    for name in ("texture.png", "albedo.png", "normal.png", "roughness.png"):
        image = read_image(out / name).astype(np.float64)
        image = image[:, :, None] if image.ndim == 2 else image
        # A nearly flat map (the compact estimator's normals) has a ratio of noise over noise; a seam below
        # one 8-bit step cannot be seen, whatever the ratio.
        seam = np.concatenate([np.abs(image[0] - image[-1]).ravel(), np.abs(image[:, 0] - image[:, -1]).ravel()])
        assert wrap_seam_ratio(image) < 1.25 or seam.mean() < 1 / 255, name
    info = json.loads((out / "meta.json").read_text())
    assert info["tile_size_cm"]["width"] > 0 and info["tile_size_cm"]["sigma"] > 0
    assert info["info"]["method"] == "lattice"        # a grid check has a clear repeat


def test_quad_and_print_extraction(tmp_path):
    from inference.extraction import ExtractOptions
    from inference.pipeline import extract
    from inference.region import Region
    meta = json.loads((PHOTOS / "sample_print_tee.json").read_text())
    bx, by, bw, bh = meta["print"]["bbox_xywh"]
    m = 12
    quad = Region.from_quad([(bx - m, by - m), (bx + bw + m, by - m - 2), (bx + bw + m, by + bh + m), (bx - m, by + bh + m)])
    stages = []
    result = extract(PHOTOS / "sample_print_tee.png", quad, ExtractOptions(kind="print"),
                     progress=lambda s, d, t: stages.append(s), estimate_scale=False)
    rgba = result.print_rgba
    assert rgba.shape[2] == 4 and rgba.shape[1] > 2 * rgba.shape[0]             # a wide word, trimmed
    ink = rgba[:, :, 3] > 0.5
    assert 0.1 < ink.mean() < 0.8
    assert rgba[:, :, :3][ink].mean() > 0.75                                     # white print
    assert rgba[0, :, 3].max() < 0.5 and rgba[-1, :, 3].max() < 0.5
    assert stages[0] == "read" and stages[-1] == "done"


def test_cancel_returns_promptly_and_writes_nothing(tmp_path):
    from inference.extraction import CancelToken, Cancelled, ExtractOptions
    from inference.pipeline import extract
    from inference.region import Region
    token = CancelToken()
    calls = []

    def progress(stage, done, total):
        calls.append(stage)
        if stage == "lattice":
            token.cancel()
    with pytest.raises(Cancelled):
        extract(PHOTOS / "sample_tee_check.png", Region.box(460, 620, 262, 262), ExtractOptions(),
                progress=progress, cancel=token)
    assert "pbr" not in calls and "done" not in calls


def _make_bad_inputs(folder):
    from PIL import Image
    rng = np.random.default_rng(0)
    pixels = (rng.random((300, 200, 3)) * 255).astype(np.uint8)
    Image.fromarray(pixels).convert("CMYK").save(folder / "cmyk.jpg")
    (folder / "garbage.png").write_bytes(b"\x89PNG\r\n\x1a\n not really")
    from common.image_io import write_image
    write_image(folder / "deep.png", rng.random((300, 200, 3)).astype(np.float32), bits=16)
    rotated = Image.fromarray(pixels)
    exif = rotated.getexif()
    exif[0x0112] = 6                                       # EXIF orientation: rotate 90° clockwise to view
    rotated.save(folder / "rotated.jpg", exif=exif.tobytes())
    Image.new("1", (20000, 20000)).save(folder / "huge.png")


@pytest.mark.parametrize("case,args,ok", [
    ("unreadable", ["garbage.png", "--box", "0,0,10,10"], False),
    ("missing", ["nothing_here.jpg", "--box", "0,0,10,10"], False),
    ("cmyk", ["cmyk.jpg", "--box", "10,10,120,120"], True),
    ("16-bit", ["deep.png", "--box", "10,10,120,120"], True),
    ("exif rotated: the viewed image is 300 wide", ["rotated.jpg", "--box", "150,10,140,140"], True),
    ("20000x20000", ["huge.png", "--box", "0,0,100,100"], False),
    ("box outside", ["deep.png", "--box", "150,250,100,100"], False),
    ("zero-area quad", ["deep.png", "--quad", "10,10,50,50,90,90,130,130"], False),
    ("malformed box", ["deep.png", "--box", "10,10,abc"], False),
    ("neutral outside the photo", ["deep.png", "--box", "10,10,120,120", "--neutral", "500,10"], False),
    ("malformed neutral", ["deep.png", "--box", "10,10,120,120", "--neutral", "12"], False),
])
def test_bad_input_gets_a_clear_message(tmp_path, case, args, ok):
    _make_bad_inputs(tmp_path)
    out = tmp_path / "out"
    r = _cli(*[str(tmp_path / a) if i == 0 else a for i, a in enumerate(args)], "--no-scale", "-o", out)
    assert "Traceback" not in r.stderr, r.stderr
    if ok:
        assert r.returncode == 0, r.stderr
        assert (out / "texture.png").is_file()
    else:
        assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
        ours = [line for line in r.stderr.splitlines() if line.startswith("fabricdiffusion")]
        assert len(ours) == 1 and "error" in ours[0]       # (libpng may add its own line before ours)
        assert not out.exists()


def test_unavailable_backends_say_why(tmp_path):
    """The analytic backend always runs; the compact one without its model and the official one without a
    pipeline folder each give one line saying what is missing (the app shows it beside their names)."""
    from inference.pipeline import backend_unavailable
    assert backend_unavailable("analytic") is None
    missing = backend_unavailable("compact", "texture", str(tmp_path))
    assert missing and "no compact texture model" in missing and "\\n" not in missing
    official = backend_unavailable("official", "texture", None)
    assert official and "checkpoint folder" in official and "\\n" not in official
    assert "no print model" in backend_unavailable("official", "print", str(tmp_path))
    assert backend_unavailable("matfusion").startswith("unknown backend")


def test_a_print_box_over_the_garments_edge_leaves_the_backdrop_out():
    """A print box drawn past the shirt's side takes in the backdrop: with the garment mask it is left out
    (not a bar of 'print' down the box's edge), without one it is what the crop shows."""
    import cv2
    from inference.extraction import ExtractOptions
    from inference.pipeline import extract
    from inference.region import Region
    photo = np.full((300, 400, 3), 0.8, np.float32)                 # a light grey backdrop
    photo[:, :300] = (0.1, 0.13, 0.28)                               # the shirt, its side at x = 300
    logo = np.zeros((300, 400), np.uint8)
    cv2.putText(logo, "FAB", (95, 170), cv2.FONT_HERSHEY_SIMPLEX, 2.4, 1, 9)
    photo[logo > 0] = (0.92, 0.92, 0.9)
    photo += np.random.default_rng(3).normal(0, 0.01, photo.shape).astype(np.float32)
    photo = np.clip(photo, 0, 1)
    mask = np.zeros((300, 400), bool)
    mask[:, :300] = True
    box = Region.box(80, 100, 260, 100)                              # x 80..340: 40 px of backdrop
    options = ExtractOptions(kind="print", pbr=False)
    with_mask = extract(photo, box, options, garment_mask=mask, estimate_scale=False).print_rgba
    without = extract(photo, box, options, estimate_scale=False).print_rgba
    # the backdrop reads as print without the mask: the print reaches the box's right edge, 40 px past the
    # logo; with it the print ends at the logo
    assert without.shape[1] > with_mask.shape[1] + 30
    opaque = with_mask[:, :, 3] > 0.99
    assert opaque.any() and np.median(with_mask[:, :, :3][opaque]) > 0.8
