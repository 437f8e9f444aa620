"""The fabric beyond a box (inference.surround) and the periodic sample that closes its wrap-around with it."""

import cv2
import numpy as np

from inference.backends.analytic import AnalyticBackend
from inference.region import Region, rectify
from inference.surround import MARGIN_SHARE, region_surround


def grain(h, w, seed=0):
    """An even fabric grain: blurred noise around mid-grey, three channels."""
    rng = np.random.default_rng(seed)
    g = cv2.GaussianBlur(rng.normal(0.0, 1.0, (h, w)).astype(np.float32), (0, 0), 1.5)
    g = 0.5 + 0.12 * g / g.std()
    return np.repeat(np.clip(g, 0, 1)[:, :, None], 3, axis=2).astype(np.float32)


def spots(period=96, count=14, seed=0):
    """One period of an irregular print: dark blobs on a light ground, drawn on the torus."""
    rng = np.random.default_rng(seed)
    tile = np.full((period, period, 3), (0.85, 0.75, 0.55), np.float32)
    ys, xs = np.mgrid[0:period, 0:period]
    for _ in range(count):
        cy, cx, r = rng.uniform(0, period), rng.uniform(0, period), rng.uniform(6, 13)
        dy = (ys - cy + period / 2) % period - period / 2
        dx = (xs - cx + period / 2) % period - period / 2
        tile[dx ** 2 + dy ** 2 < r ** 2] = (0.35, 0.2, 0.1)
    return tile


def test_a_surround_holds_the_crop_and_the_fabric_past_its_far_edges():
    photo = grain(200, 300)
    box = Region.box(40, 30, 96, 80)
    crop = rectify(photo, box)
    s = region_surround(photo, box, crop.shape)
    m = int(round(MARGIN_SHARE * 80))
    assert s is not None and s.margin == m and not s.flip_x and not s.flip_y
    assert s.image.shape == (80 + m, 96 + m, 3)
    np.testing.assert_allclose(s.image[:80, :96], crop, atol=1e-6)
    np.testing.assert_allclose(s.image, photo[30:30 + 80 + m, 40:40 + 96 + m], atol=1e-6)


def test_where_the_photo_ends_the_margin_is_taken_from_the_other_side():
    photo = grain(200, 300)
    box = Region.box(300 - 96, 200 - 80, 96, 80)          # the photo's bottom-right corner
    s = region_surround(photo, box, (80, 96))
    assert s is not None and s.flip_x and s.flip_y
    m = s.margin
    np.testing.assert_allclose(s.unflip(s.image), photo[200 - 80 - m:, 300 - 96 - m:], atol=1e-6)
    np.testing.assert_allclose(s.image[:80, :96], rectify(photo, box)[::-1, ::-1], atol=1e-6)


def test_a_crease_or_another_garment_past_the_box_is_not_taken():
    photo = grain(200, 300)
    photo[112:115, :] = 0.05                                # a crease just below the box
    box = Region.box(40, 30, 96, 80)
    s = region_surround(photo, box, (80, 96))
    assert s is not None and s.flip_y                        # the fabric above the box instead
    photo[20:27, :] = 0.05                                  # and one above it too: no margin on that axis
    assert region_surround(photo, box, (80, 96)) is None
    clean = grain(200, 300)
    mask = np.ones((200, 300), bool)
    mask[:, 136:] = False                                   # the garment ends at the box's right edge ...
    mask[:, :40] = False                                    # ... and at its left edge
    assert region_surround(clean, box, (80, 96), garment_mask=mask) is None
    assert region_surround(clean, Region.box(0, 0, 300, 200), (200, 300)) is None    # no room beyond it
    corner = np.ones((200, 300), np.uint8) * 255                                     # a 0/255 mask
    corner[110:, 136:] = 0                                  # the garment ends at the corner beyond the box
    assert region_surround(clean, box, (80, 96), garment_mask=corner) is None
    corner[:, :] = 255
    corner[:, 140:] = 0                                     # a mask that covers a third of the right margin
    s = region_surround(clean, box, (80, 96), garment_mask=corner)
    assert s is not None and s.flip_x
    # a mask of another image is not used (and does not fail the extraction)
    assert region_surround(clean, box, (80, 96), garment_mask=np.ones((20, 30), bool)) is not None


def test_a_quad_grown_across_its_horizon_is_refused():
    photo = grain(240, 320, seed=3)
    steep = Region.from_quad([(150, 40), (153, 40), (300, 230), (10, 230)])   # a 3 px top over a 290 px bottom
    s = region_surround(photo, steep, rectify(photo, steep).shape)
    assert s is None or np.isfinite(s.image).all()


def test_a_quad_is_grown_through_its_own_perspective():
    photo = grain(240, 320, seed=2)
    quad = Region.from_quad([(60, 40), (170, 50), (175, 150), (55, 140)])
    crop = rectify(photo, quad)
    s = region_surround(photo, quad, crop.shape)
    assert s is not None
    inner = s.image[:crop.shape[0], :crop.shape[1]]
    # The same fabric at the same place (up to resampling).
    assert float(np.abs(inner - crop)[4:-4, 4:-4].mean()) < 0.02


def _off_a_plane(diff: np.ndarray) -> float:
    """Mean absolute residual of an image (HxWxC) from its least-squares plane per channel."""
    h, w = diff.shape[:2]
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    design = np.stack([xs.ravel(), ys.ravel(), np.ones(h * w, np.float32)], axis=1)
    flat = diff.reshape(h * w, -1)
    coef, *_ = np.linalg.lstsq(design, flat, rcond=None)
    return float(np.abs(flat - design @ coef).mean())


def test_the_periodic_sample_closes_its_wrap_with_the_fabric_beyond_the_box():
    """A fabric's grain under a slope of light: with the fabric past the box, the periodic sample keeps the
    crop's pixels where they are, up to that slope, beyond the strips where the cut runs, and its edges are
    joined by the cut, the slope taken out; closed by the smooth field instead, the crop is bent all over."""
    photo = grain(450, 600, seed=4)
    light = 0.7 + 0.9 * np.arange(600, dtype=np.float32) / 600
    photo = np.clip(photo * light[None, :, None], 0, 1).astype(np.float32)
    box = Region.box(170, 130, 128, 128)
    crop = rectify(photo, box)
    s = region_surround(photo, box, crop.shape)
    assert s is not None and not (s.flip_x or s.flip_y)
    backend = AnalyticBackend(delighter=lambda img: img)     # the test's own light is all there is
    with_fabric, details = backend.flatten(crop, samples=1, surround=s)
    alone, _ = backend.flatten(crop, samples=1)
    assert details["method"] == "periodic" and details["candidates"][0]["surround"]
    m = s.margin
    assert with_fabric[0].shape == crop.shape                # at its own size: no resampling in the way
    ours = with_fabric[0][m:, m:] - crop[m:, m:]
    smooth = alone[0][m:, m:] - crop[m:, m:]
    assert _off_a_plane(ours) < 0.003, _off_a_plane(ours)
    assert _off_a_plane(smooth) > 2 * _off_a_plane(ours), (_off_a_plane(smooth), _off_a_plane(ours))

    def slope(img):            # the change of level from the tile's left edge to its right
        columns = np.asarray(img, np.float32).mean(axis=(0, 2))
        return float(np.polyfit(np.arange(len(columns)), columns, 1)[0] * len(columns))
    # the margin continues the bright side: left in, the light's slope would meet the dark side at the cut
    assert abs(slope(with_fabric[0])) < 0.25 * slope(crop), (slope(with_fabric[0]), slope(crop))
    from inference.candidate_notes import candidate_notes
    assert candidate_notes(details)[0] == "the whole crop made tileable; its edges joined with the fabric past the box"


def test_a_print_whose_repeat_is_the_box_comes_back_as_that_repeat():
    """No light and no noise: the plane fitted to the crop is the print's own content, so the cut without it
    wins, and the periodic sample is the repeat itself (the smooth field would bend it at its border)."""
    period = 96
    photo = np.tile(spots(period), (3, 4, 1))
    box = Region.box(70, 50, period, period)
    crop = rectify(photo, box)
    s = region_surround(photo, box, crop.shape)
    backend = AnalyticBackend(delighter=lambda img: img)
    with_fabric, details = backend.flatten(crop, samples=1, surround=s)
    alone, _ = backend.flatten(crop, samples=1)
    assert details["candidates"][0]["surround"] and not details["candidates"][0]["slope_taken_out"]
    from inference.lattice import resize_periodic
    repeat = resize_periodic(crop, with_fabric[0].shape[:2])
    np.testing.assert_allclose(with_fabric[0], repeat, atol=1e-4)
    assert float(np.abs(alone[0] - repeat).max()) > 0.05


def test_extract_joins_the_fabric_past_the_box_unless_told_not_to():
    from dataclasses import replace
    from inference.extraction import ExtractOptions
    from inference.pipeline import extract
    photo = grain(300, 400, seed=5)
    box = Region.box(120, 90, 128, 128)
    options = ExtractOptions(samples=1, pbr=False, delighting="analytic")
    joined = extract(photo, box, options, estimate_scale=False)
    alone = extract(photo, box, replace(options, fabric_beyond=False), estimate_scale=False)
    assert joined.info["candidates"][0]["surround"] and not alone.info["candidates"][0]["surround"]
