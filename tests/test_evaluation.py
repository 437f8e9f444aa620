"""The evaluation harness on a tiny held-out split: the tables come out, identical images score perfectly,
and the metrics order things the right way."""

import cv2
import numpy as np
import pytest

from conftest import SYNTH_DATA

pytestmark = pytest.mark.slow          # renders, trains, or runs the CLI and the app: make test-fast leaves it out



def test_metrics_sanity():
    from inference.evaluation import metrics
    rng = np.random.default_rng(0)
    a = rng.random((256, 256, 3)).astype(np.float32)
    smooth = np.full((256, 256, 3), 0.5, np.float32)
    assert metrics.ssim(a, a) == pytest.approx(1.0, abs=1e-5)
    assert metrics.ms_ssim(a, a) == pytest.approx(1.0, abs=1e-5)
    assert metrics.flip(a, a) == pytest.approx(0.0, abs=1e-6)
    assert metrics.flip(a, smooth) > 0.1 and metrics.ssim(a, smooth) < 0.1
    ps = metrics.PortillaSimoncelliDistance()
    stats = ps.statistics([a, a, smooth + 0.05 * rng.random((256, 256, 3)).astype(np.float32)])
    assert ps.distance(stats[1], stats[0]) == pytest.approx(0.0, abs=1e-6)
    assert ps.distance(stats[2], stats[0]) > 0.1
    assert metrics.detail_ratio(np.roll(a, (40, 7), (0, 1)), a) == pytest.approx(0.0, abs=1e-6)   # phase-blind
    blurred = cv2.GaussianBlur(a, (0, 0), 1.5)
    assert metrics.detail_ratio(blurred, a) < -1.0 < 1.0 < metrics.detail_ratio(a, blurred)
    assert metrics.detail_ratio(smooth, a) < -3
    assert metrics.detail_ratio(a[:, :, :1], a[:, :, 0]) == pytest.approx(0.0, abs=1e-6)       # grey, any layout
    assert metrics.detail_ratio(smooth + 1e-3 * a, smooth) == pytest.approx(0.0, abs=1e-6)  # under the floor


def test_cyclic_alignment_undoes_a_shift_and_ranks_the_true_tile_first():
    """A tile at another phase is the same texture: aligned, it scores as itself; unaligned, the flat mean
    colour outscores it (why the harness reports both)."""
    from inference.evaluation import metrics
    cells = np.random.default_rng(3).random((32, 32, 3)).astype(np.float32)
    tile = 0.4 + 0.2 * np.kron(cells, np.ones((8, 8, 1), np.float32))      # 8 px blocks, any phase is a tile
    shifted = np.roll(tile, (71, -40), axis=(0, 1))
    mean = np.broadcast_to(tile.reshape(-1, 3).mean(axis=0), tile.shape).astype(np.float32)
    assert np.array_equal(metrics.align_cyclic(shifted, tile), tile)
    assert metrics.ssim(metrics.align_cyclic(shifted, tile), tile) == pytest.approx(1.0, abs=1e-5)
    assert metrics.ssim(mean, tile) > metrics.ssim(shifted, tile)
    with pytest.raises(ValueError, match="one size"):
        metrics.align_cyclic(tile[:100], tile)


def test_harness_tables_on_a_tiny_test_split(tmp_path):
    from inference.evaluation.harness import evaluate
    from inference.synth.builder import build
    build(tmp_path, pairs=4, kind="texture", split="test", workers=1, seed=0, data_root=SYNTH_DATA,
          pairs_per_shard=4, show_progress=False, contact_sheet=False)
    report = evaluate(tmp_path, ("identity", "analytic", "periodic", "mean-colour"), ("flat prior", "analytic"),
                      show_progress=False)
    text = report.markdown()
    assert "| identity |" in text and "| analytic |" in text and "PBR maps" in text and "aligned SSIM" in text
    for scores in report.flatten:                      # aligning can only help the luminance correlation
        assert len(scores.values["ssim_aligned"]) == 4
        assert scores.mean("ssim_aligned") >= scores.mean("ssim") - 0.05
    periodic, mean = report.flatten[2], report.flatten[3]
    assert periodic.mean("seam") < report.flatten[0].mean("seam")
    assert mean.mean("seam") == pytest.approx(1.0)
    for scores in report.flatten:
        assert len(scores.values["ssim"]) == 4
        assert -1 <= scores.mean("ssim") <= 1 and 0 <= scores.mean("flip") <= 1
        assert scores.mean("ps") >= 0
    assert mean.mean("detail") < -1 < report.flatten[0].mean("detail")    # the flat colour has no detail
    analytic = report.flatten[1]
    assert analytic.mean("seam") < report.flatten[0].mean("seam")     # the analytic output tiles, the crop not
    d = report.to_dict()
    assert set(d["pbr"]) == {"flat prior", "analytic"}
    # --skip: pairs [skip, limit) only, the per-pair scores those of the full run's
    tail = evaluate(tmp_path, ("identity",), (), skip=2, with_ps=False, show_progress=False)
    assert tail.pairs == 2 and tail.flatten[0].values["ssim"] == report.flatten[0].values["ssim"][2:]
    with pytest.raises(ValueError, match="skip"):
        evaluate(tmp_path, ("identity",), (), skip=4, limit=4, show_progress=False)


def test_textures_can_be_scored_at_their_tiles_extent(tmp_path):
    """--at-tile-extent: a tile covering (fx, fy) of the crop is resized to that fraction of the pair size and
    repeated over the frame from its origin (what the garment shows over the crop's extent); a tile of the
    whole crop is scored as before; the seam ratio stays the tile's own, and the report says which it is."""
    from inference.evaluation.harness import at_extent_image, evaluate
    from inference.synth.builder import build
    tile = np.random.default_rng(0).random((64, 64, 3)).astype(np.float32)
    shown = at_extent_image(tile, (0.5, 0.25), 128)
    assert shown.shape == (128, 128, 3)
    from inference.lattice import resize_periodic
    assert np.allclose(shown[:32, :64], np.clip(resize_periodic(tile, (32, 64)), 0, 1), atol=1e-5)
    assert np.array_equal(shown[:32, :64], shown[32:64, 64:])
    assert np.array_equal(shown[:, :64], np.tile(shown[:32, :64], (4, 1, 1)))
    assert np.allclose(at_extent_image(tile, (1.0, 1.0), 64), tile, atol=1e-5)
    wide = at_extent_image(tile, (1.5, 0.7), 64)          # a tile wider than the crop: its first 2/3 shows
    assert wide.shape == (64, 64, 3)
    build(tmp_path, pairs=3, kind="texture", split="test", workers=1, seed=0, data_root=SYNTH_DATA,
          pairs_per_shard=3, show_progress=False, contact_sheet=False)
    plain = evaluate(tmp_path, ("identity", "analytic"), (), with_ps=False, show_progress=False)
    extent = evaluate(tmp_path, ("identity", "analytic"), (), with_ps=False, show_progress=False, at_extent=True)
    assert extent.at_extent and not plain.at_extent and "--at-tile-extent" in extent.markdown()
    assert extent.to_dict()["at_tile_extent"] is True
    assert np.allclose(extent.flatten[0].values["ssim"], plain.flatten[0].values["ssim"], atol=1e-5)
    assert extent.flatten[1].values["seam"] == plain.flatten[1].values["seam"]
    assert extent.flatten[1].values["ssim"] != plain.flatten[1].values["ssim"]   # its tiles cover part of the crop


def test_print_tables_score_in_the_crops_frame_too(tmp_path):
    """Print pairs that carry their target-to-crop map get in-frame columns; the analytic print, which is
    cut out where the crop has it and never rectified, scores far better there than against the upright
    target."""
    from inference.evaluation.harness import evaluate
    from inference.synth.builder import build
    build(tmp_path, pairs=3, kind="print", split="test", workers=1, seed=0, data_root=SYNTH_DATA,
          pairs_per_shard=3, show_progress=False, contact_sheet=False)
    report = evaluate(tmp_path, ("identity", "analytic"), (), with_ps=False, show_progress=False)
    assert "in-frame SSIM" in report.markdown() and "aligned SSIM" not in report.markdown()
    analytic = report.flatten[1]
    assert len(analytic.values["ssim_in_frame"]) == 3 and "ssim_aligned" not in analytic.values
    assert analytic.mean("ssim_in_frame") > analytic.mean("ssim") + 0.05


def _photo_set(folder, tile, period=96, angle=0.0):
    """A photo set of one case: a flat grey 'garment' on a darker background, showing tile repeated every
    period px (turned angle degrees on screen), the box exactly one tile, and tile as the flat ground truth."""
    import json
    from common.image_io import write_image
    from inference.evaluation.photo_cases import tile_frame
    (folder / "photos").mkdir(parents=True)
    (folder / "flat").mkdir()
    (folder / "gt" / "m").mkdir(parents=True)
    photo = np.full((384, 320, 3), 0.2, np.float32)
    photo[40:360, 40:280] = tile_frame(tile, (period, period), 384, angle)[40:360, 40:280]
    write_image(folder / "photos" / "p.png", photo)
    write_image(folder / "flat" / "m.png", tile)
    write_image(folder / "gt" / "m" / "albedo.png", tile)
    write_image(folder / "gt" / "m" / "normal.png", np.tile(np.array([0.5, 0.5, 1.0], np.float32), (64, 64, 1)))
    write_image(folder / "gt" / "m" / "roughness.png", np.full((64, 64), 0.7, np.float32))
    case = {"id": "m_0", "photo": "photos/p.png", "box": [100, 120, period, period], "material": "m",
            "flat": "flat/m.png", "gt": {k: f"gt/m/{k}.png" for k in ("albedo", "normal", "roughness")},
            "tile_px": period, "tile_cm_local": 10.0, "uv_rotation_deg": angle, "uv_mirrored": False}
    (folder / "cases.json").write_text(json.dumps([case]))


def test_a_photo_set_is_scored_at_physical_scale_after_the_best_phase(tmp_path):
    """The crop of a box that holds exactly one tile, at any phase and turned as the photo shows it, scores
    as the tile itself; the mean colour scores low and has no detail; the table has every column."""
    from inference.evaluation.photo_cases import evaluate_photo_set
    cells = np.random.default_rng(4).random((32, 32, 3)).astype(np.float32)
    tile = 0.3 + 0.5 * np.kron(cells, np.ones((3, 3, 1), np.float32))
    for angle in (0.0, 90.0):
        folder = tmp_path / f"set{int(angle)}"
        _photo_set(folder, tile, angle=angle)
        report = evaluate_photo_set(folder, ("identity", "mean-colour"), ("flat prior", "analytic"),
                                    with_ps=False, show_progress=False)
        ident, mean = report.scores["identity"]["all"], report.scores["mean-colour"]["all"]
        assert ident.mean("ssim") > 0.9 and ident.mean("flip") < 0.1, angle
        assert ident.mean("de_raw") < 1.0 and abs(ident.mean("detail")) < 0.1
        assert mean.mean("ssim") < 0.5 < ident.mean("ssim") - 0.4 and mean.mean("detail") < -2
        flat_prior = report.pbr["flat prior"]["all"]
        assert flat_prior.mean("normal_deg") < 1.0 and flat_prior.mean("tilt_corr") == 0.0
    text = report.markdown()
    for column in ("ΔE exposure", "detail", "tile err", "tilt corr", "RMS tilt"):
        assert column in text


def test_normal_and_colour_scores():
    """A flat normal map scores 0 tilt correlation against relief, the relief itself 1; an exposure change
    leaves the exposure-matched ΔE near 0."""
    from inference.evaluation.photo_cases import mean_colour_delta_e, normal_scores
    yy, xx = np.mgrid[0:64, 0:64] / 64.0
    n = np.stack([0.3 * np.sin(2 * np.pi * 4 * xx), 0.2 * np.cos(2 * np.pi * 3 * yy), np.ones_like(xx)], -1)
    n /= np.linalg.norm(n, axis=2, keepdims=True)
    relief, flat = (n * 0.5 + 0.5).astype(np.float32), np.tile(np.float32([0.5, 0.5, 1.0]), (64, 64, 1))
    same, none = normal_scores(relief, relief), normal_scores(flat, relief)
    assert same["tilt_corr"] == pytest.approx(1.0) and same["normal_deg"] < 0.5
    assert none["tilt_corr"] == 0.0 and none["normal_deg"] > 5 and none["tilt_rms_ratio"] == 0.0
    assert normal_scores(relief, flat)["tilt_corr"] == 0.0
    colour = np.full((8, 8, 3), [0.6, 0.4, 0.3], np.float32)
    from common.image_io import linear_to_srgb, srgb_to_linear
    darker = linear_to_srgb(0.5 * srgb_to_linear(colour))
    assert mean_colour_delta_e(darker, colour) > 10
    assert mean_colour_delta_e(darker, colour, match_exposure=True) < 1.0
