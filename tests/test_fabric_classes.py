"""Fabric classes the analytic backend must handle, each on a synthetic case: stripes (any angle, bent by
folds) become a tile of their own stripes that repeats exactly; fine ribs whose phase drifts are registered;
plaids, checks and prints are not taken for stripes; an irregular print keeps its content instead of being
quilted; white inside a print on a white shirt stays opaque; a stochastic pile loses its fold shading and keeps
its grain, while prints keep the pattern-safe delighting."""

import math

import numpy as np
import pytest

from common.image_io import linear_to_srgb, srgb_to_linear
from inference.backends.analytic import AnalyticBackend
from inference.delighting import delight
from inference.evaluation import metrics
from inference.evaluation.photo_cases import best_phase, tile_frame
from inference.quilting import make_tileable
from inference.stripes import find_stripes, stripe_tile
from inference.tileability import wrap_seam_ratio

GREEN, DARK, CREAM = np.float32([0.35, 0.6, 0.45]), np.float32([0.12, 0.2, 0.16]), np.float32([0.85, 0.8, 0.7])


def stripe_profile(t):
    """One period: a wide dark stripe and a thin cream one on green (t in cycles)."""
    t = t % 1.0
    out = np.broadcast_to(GREEN, t.shape + (3,)).copy()
    out[(t > 0.1) & (t < 0.35)] = DARK
    out[(t > 0.6) & (t < 0.68)] = CREAM
    return out


def striped_crop(size=256, period=41.0, angle_deg=30.0, fold_px=3.0, shading=0.35, seed=0):
    """Stripes whose normal points angle_deg from +x, displaced along the normal by a smooth fold field,
    under smooth shading, with thread noise."""
    ys, xs = np.mgrid[0:size, 0:size].astype(np.float64) + 0.5
    a = math.radians(angle_deg)
    fold = fold_px * np.sin(2 * np.pi * xs / 190.0 + 0.4) * np.cos(2 * np.pi * ys / 230.0)
    s = (xs * math.cos(a) + ys * math.sin(a) + fold) / period
    rgb = stripe_profile(s)
    shade = 1.0 - shading * (xs / size) + 0.2 * shading * np.sin(ys / 40.0)
    lin = srgb_to_linear(rgb) * shade[:, :, None]
    noisy = linear_to_srgb(lin) + np.random.default_rng(seed).normal(0, 0.02, rgb.shape)
    return np.clip(noisy, 0, 1).astype(np.float32)


def ideal_score(tile, period, angle_deg, size=256):
    """SSIM of the tile shown over a frame against the ideal straight stripes, at the best phase."""
    ys, xs = np.mgrid[0:size, 0:size].astype(np.float64) + 0.5
    a = math.radians(angle_deg)
    ideal = stripe_profile((xs * math.cos(a) + ys * math.sin(a)) / period).astype(np.float32)
    period_px = (tile.shape[1], tile.shape[0])
    first = tile_frame(tile, period_px, size)
    shown = tile_frame(tile, period_px, size, offset=best_phase(first, ideal))
    # The delit tile keeps the crop's mean colour; compare the pattern, not the exposure.
    shown = shown * (ideal.mean((0, 1)) / np.maximum(shown.mean((0, 1)), 1e-6))
    return metrics.ssim(np.clip(shown, 0, 1), ideal)


@pytest.mark.parametrize("angle", [0.0, 30.0, 90.0, 135.0])
def test_stripes_are_found_at_any_angle_and_rebuilt_to_repeat_exactly(angle):
    crop = striped_crop(angle_deg=angle)
    found = find_stripes(delight(crop))
    assert found is not None
    assert abs(found.period_px - 41.0) / 41.0 < 0.02, found.period_px
    assert min(abs(found.angle_deg - angle % 180), 180 - abs(found.angle_deg - angle % 180)) < 1.5
    candidates, details = AnalyticBackend().flatten(crop, samples=2)
    assert details["method"] == "stripes"
    for tile in candidates:
        assert wrap_seam_ratio(tile) <= 1.10
    # the rebuilt tile is the straight stripes; quilting the same delit crop breaks them (why stripes exist)
    fx, fy = details["tile_fraction"]
    tile = np.asarray(candidates[0])
    from inference.lattice import resize_periodic
    native = resize_periodic(tile, (round(fy * crop.shape[0]), round(fx * crop.shape[1])))
    quilted, _ = make_tileable(delight(crop), seed=0)
    ours, theirs = ideal_score(native, 41.0, angle), ideal_score(quilted, 41.0, angle)
    assert ours > 0.7 and ours > theirs + 0.25, (ours, theirs)


def uneven_profile(t):
    """One repeat of two dark stripes spaced unevenly (0.4 and 0.6 of it) on green (t in cycles)."""
    t = t % 1.0
    out = np.broadcast_to(GREEN, t.shape + (3,)).copy()
    out[((t > 0.05) & (t < 0.2)) | ((t > 0.45) & (t < 0.6))] = DARK
    return out


def test_wide_unevenly_spaced_stripes_are_found_at_their_repeat():
    """A crop that holds about two repeats of wide, unevenly spaced diagonal stripes (a box over one tile of a
    bold stripe), lightly bent and shaded: the Fourier peak of such a crop is the second harmonic, whose
    straight profile cannot hold the uneven spacing. The repeat is found, and its tile shows both stripes."""
    size, period, angle = 140, 90.0, 45.0
    ys, xs = np.mgrid[0:size, 0:size].astype(np.float64) + 0.5
    a = math.radians(angle)
    s = (xs * math.cos(a) + ys * math.sin(a) + 1.5 * np.sin(2 * np.pi * xs / 210.0)) / period
    shade = 1.0 - 0.25 * (ys / size)
    lin = srgb_to_linear(uneven_profile(s)) * shade[:, :, None]
    crop = np.clip(linear_to_srgb(lin) + np.random.default_rng(2).normal(0, 0.015, lin.shape), 0, 1)
    crop = crop.astype(np.float32)
    found = find_stripes(delight(crop))
    assert found is not None
    assert abs(found.period_px - period) / period < 0.03, found.period_px
    candidates, details = AnalyticBackend().flatten(crop, samples=1)
    assert details["method"] == "stripes"
    fx, fy = details["tile_fraction"]
    from inference.lattice import resize_periodic
    native = resize_periodic(np.asarray(candidates[0]), (round(fy * size), round(fx * size)))
    ys, xs = np.mgrid[0:256, 0:256].astype(np.float64) + 0.5
    ideal = uneven_profile((xs * math.cos(a) + ys * math.sin(a)) / period).astype(np.float32)
    first = tile_frame(native, (native.shape[1], native.shape[0]), 256)
    shown = tile_frame(native, (native.shape[1], native.shape[0]), 256, offset=best_phase(first, ideal))
    shown = shown * (ideal.mean((0, 1)) / np.maximum(shown.mean((0, 1)), 1e-6))
    assert metrics.ssim(np.clip(shown, 0, 1), ideal) > 0.7


def test_fine_ribs_whose_phase_drifts_are_registered():
    """Corduroy-like ribs, 5 px apart, shifted by folds by several periods over the crop: no straight profile
    fits, the locally registered one does, and the tile shows ribs of the right spacing."""
    size, period = 256, 5.0
    ys, xs = np.mgrid[0:size, 0:size].astype(np.float64) + 0.5
    drift = 9.0 * np.sin(2 * np.pi * xs / 300.0) + 6.0 * np.sin(2 * np.pi * ys / 170.0 + 1.0)
    grey = 0.5 + 0.25 * np.cos(2 * np.pi * (ys + drift) / period)
    crop = np.repeat(grey[:, :, None], 3, axis=2).astype(np.float32)
    found = find_stripes(crop)
    assert found is not None and found.lag is not None
    assert abs(found.period_px - period) / period < 0.06       # the drift also stretches the ribs ~4% on average
    tile, info = stripe_tile(crop, found)
    assert info["registered"]
    h, w = tile.shape[:2]            # it repeats exactly: the same profile rendered twice as large is 2x2 tiles
    twice, _ = stripe_tile(crop, found, size=(2 * w, 2 * h))
    np.testing.assert_allclose(twice, np.tile(tile, (2, 2, 1)), atol=1e-4)
    column = tile[:, 0, 0] - tile[:, 0, 0].mean()
    spectrum = np.abs(np.fft.rfft(column))
    peak = int(np.argmax(spectrum[1:])) + 1
    assert abs(tile.shape[0] / peak - period) / period < 0.08
    assert float(tile.std()) > 0.1                    # the ribs keep their contrast after registration


def test_a_fine_stripe_tile_keeps_one_level_from_border_to_border():
    """Ribs 3.9 px apart, a little off horizontal: the stripe tile repeats exactly, so nothing may be added to
    close its wrap seam. Moisan's smooth field built from its border rows (which differ as any two
    neighbouring rows of ribs do) puts light and dark blotches over the tile."""
    import cv2
    size, period = 256, 3.9
    ys, xs = np.mgrid[0:size, 0:size].astype(np.float64) + 0.5
    grey = 0.55 + 0.2 * np.cos(2 * np.pi * (ys + 0.01 * xs) / period)
    crop = np.repeat(grey[:, :, None], 3, axis=2).astype(np.float32)
    candidates, details = AnalyticBackend().flatten(crop, samples=2)
    assert details["method"] == "stripes"
    for tile in candidates:
        g = np.asarray(tile, np.float32).mean(axis=2)
        h, w = g.shape
        low = cv2.GaussianBlur(np.tile(g, (3, 3)), (0, 0), 2 * period)[h:2 * h, w:2 * w]   # on the torus
        assert float(low.max() - low.min()) < 0.01          # was 0.21 with the seam closed
        assert float(g.std()) > 0.12                        # the ribs keep their contrast


def test_worn_corduroy_with_uneven_wales_is_found_at_its_period():
    """Fine wales whose brightness varies from wale to wale (worn pile), bent by folds and shaded: the locally
    registered profile fits less well than clean ribs do, and the period comes from the crop's Fourier peak,
    not from the step-quantised autocorrelation lag."""
    rng = np.random.default_rng(1)
    size, period = 216, 4.65
    ys, xs = np.mgrid[0:size, 0:size].astype(np.float64) + 0.5
    t = ys / period + 0.25 * np.sin(xs / 37.0) + 0.3 * np.sin(ys / 29.0)
    wale = np.floor(t).astype(int) - int(np.floor(t).min())
    amp = 0.6 + 0.8 * rng.random(wale.max() + 2)
    grey = 0.45 + 0.18 * amp[wale] * (0.5 + 0.5 * np.cos(2 * np.pi * t)) + 0.04 * rng.random((size, size))
    grey *= 0.75 + 0.25 * np.cos(xs / 70.0 + ys / 90.0)
    found = find_stripes(delight(np.repeat(grey[:, :, None], 3, axis=2).astype(np.float32)))
    assert found is not None and found.lag is not None
    assert abs(found.period_px - period) / period < 0.04
    assert abs(found.angle_deg - 90.0) < 2.0


@pytest.mark.parametrize("family", ["plaid", "gingham", "animal", "tweed"])
def test_two_dimensional_patterns_are_not_stripes(family):
    from inference.synth.textiles import generate_textile
    texture = np.asarray(generate_textile(family, 3, 256).albedo, np.float32)[:, :, :3]
    assert find_stripes(delight(texture)) is None


def test_plain_noise_is_not_stripes():
    noise = np.random.default_rng(1).random((200, 200, 3)).astype(np.float32)
    assert find_stripes(noise) is None
    assert find_stripes(np.full((64, 64, 3), 0.5, np.float32)) is None


def test_an_irregular_print_keeps_its_content():
    """A crop of about one repeat of an irregular print: the first candidate is the whole crop made tileable
    (its periodic component), which stays far closer to the crop than quilting's rearrangement, and tiles."""
    from inference.synth.textiles import generate_textile
    texture = np.asarray(generate_textile("animal", 7, 256).albedo, np.float32)[:, :, :3]
    candidates, details = AnalyticBackend().flatten(texture, samples=2)
    assert details["method"] == "periodic" and details["candidates"][1].get("method") != "periodic"
    assert details["tile_fraction"] == pytest.approx([1.0, 1.0])
    from inference.lattice import resize_periodic
    first = resize_periodic(candidates[0], texture.shape[:2])
    quilted = resize_periodic(candidates[1], texture.shape[:2])
    assert wrap_seam_ratio(candidates[0]) <= 1.10
    assert metrics.ssim(first, texture) > 0.8 > metrics.ssim(metrics.align_cyclic(quilted, texture), texture)


def test_white_inside_a_print_on_a_white_shirt_stays_opaque():
    """A cartoon-like print on a white shirt: a dark outline around a white face with coloured eyes. The face
    has the shirt's colour, so only its being enclosed says it is print: the second candidate keeps it opaque,
    the first shows the garment through it (as an outlined logo needs); the shirt around stays transparent."""
    from inference.print_alpha import alpha_and_colour
    shirt = np.full((200, 200, 3), 0.93, np.float32)
    ys, xs = np.mgrid[0:200, 0:200]
    r = np.hypot(xs - 100, ys - 100)
    img = shirt.copy()
    img[(r > 52) & (r < 60)] = (0.1, 0.1, 0.12)                       # the outline
    for cx in (82, 118):                                               # the eyes
        img[np.hypot(xs - cx, ys - 88) < 7] = (0.2, 0.35, 0.8)
    candidates, details = AnalyticBackend().flatten(img, kind="print", samples=2)
    open_, filled = (alpha_and_colour(c, rule="released")[0] for c in candidates)
    h, w = filled.shape[:2]
    centre, corner = (h // 2, w // 2 + 15), (3, 3)                    # the face's white, the shirt
    assert filled[centre] > 0.99 and open_[centre] < 0.01
    assert filled[corner] < 0.01 and open_[corner] < 0.01


def _velvet(size=256, seed=0, shading=0.5):
    """A wine-red pile (fine grain and a little crush, one dye) under fold shading of a period about half the
    crop, and the same pile unshaded."""
    import cv2
    rng = np.random.default_rng(seed)
    fine = cv2.GaussianBlur(rng.normal(0, 1, (size, size)).astype(np.float32), (0, 0), 1.2)
    crush = cv2.GaussianBlur(rng.normal(0, 1, (size, size)).astype(np.float32), (0, 0), 6)
    pile = np.float32([0.45, 0.08, 0.12]) * np.exp(0.22 * fine / fine.std() + 0.10 * crush / crush.std())[..., None]
    ys, xs = np.mgrid[0:size, 0:size].astype(np.float32)
    fold = np.sin(2 * np.pi * (xs * 0.8 + ys * 0.3) / 150 + 0.7) * np.cos(2 * np.pi * ys / 210)
    shade = np.exp(shading * fold + 0.25 * (xs / size - 0.5))[..., None]
    photo = linear_to_srgb(np.clip(pile * shade, 0, 1)).astype(np.float32)
    return photo, linear_to_srgb(np.clip(pile, 0, 1)).astype(np.float32)


def _slow_shading(img):
    """The std of the log-luminance at scales above a sixteenth of the image (what 2x2 tiling shows as blotches)."""
    import cv2
    from inference.lattice import resize_periodic
    img = resize_periodic(img, (256, 256))
    log_l = np.log(np.maximum(srgb_to_linear(img).mean(axis=2), 1e-4))
    return float(cv2.GaussianBlur(log_l, (0, 0), 16.0).std())


@pytest.mark.parametrize("seed", [0, 1])
def test_velvet_folds_are_taken_out_and_its_grain_kept(seed):
    """A stochastic pile under folds: the shading (a fifth in log luminance here) leaves the tile, the fine
    grain stays, and the tile repeats without a seam, where the pattern-safe delighting kept most of the folds."""
    photo, pile = _velvet(seed=seed)
    candidates, details = AnalyticBackend().flatten(photo, samples=2)
    tile = candidates[0]
    assert details["stochastic"] and details["method"] == "periodic"
    assert _slow_shading(tile) < 0.35 * _slow_shading(photo), (_slow_shading(tile), _slow_shading(photo))
    assert metrics.detail_ratio(tile, pile) > -0.3
    assert wrap_seam_ratio(tile) <= 1.10


def test_prints_keep_the_pattern_safe_delighting():
    """Zebra-like black and white bands and a leopard-like print are not taken for a stochastic fabric, so
    the finer delighting cannot flatten their large shapes."""
    import cv2
    from inference.backends.analytic import is_stochastic
    from inference.synth.textiles import generate_textile
    rng = np.random.default_rng(0)
    ys, xs = np.mgrid[0:256, 0:256].astype(np.float32)
    warp = cv2.GaussianBlur(rng.normal(0, 1, (256, 256)).astype(np.float32), (0, 0), 20) * 60
    zebra = np.repeat((0.08 + 0.82 * (np.sin((xs + warp) / 9.0) > 0.1))[..., None], 3, axis=2).astype(np.float32)
    animal = np.asarray(generate_textile("animal", 7, 256).albedo, np.float32)[:, :, :3]
    assert not is_stochastic(zebra) and not is_stochastic(animal)
    assert is_stochastic(_velvet()[0])


def gingham_crop(size=256, check=18, over_check=None, band=0.25, fold=0.0, seed=0):
    """Red-and-white gingham with a `check`-px repeat; with over_check, a navy over-check band (band of each
    over_check-px repeat) across both directions, under an optional smooth shading; thread noise."""
    ys, xs = np.mgrid[0:size, 0:size] + 0.5
    red, white = srgb_to_linear(np.float32([0.7, 0.15, 0.2])), srgb_to_linear(np.float32([0.95, 0.95, 0.93]))
    wx, wy = ((xs / check) % 1) < 0.5, ((ys / check) % 1) < 0.5
    lin = np.where((wx & wy)[..., None], red, np.where((wx ^ wy)[..., None], 0.5 * (red + white), white))
    if over_check:
        cover = ((((xs / over_check) % 1) < band) | (((ys / over_check) % 1) < band))[..., None]
        lin = np.where(cover, 0.5 * lin + 0.5 * srgb_to_linear(np.float32([0.1, 0.12, 0.35])), lin)
    shade = 1 - fold * (0.5 + 0.5 * np.sin(xs / size * 5 + ys / size * 2))
    out = linear_to_srgb(lin * shade[..., None]) + np.random.default_rng(seed).normal(0, 0.015, (size, size, 3))
    return np.clip(out, 0, 1).astype(np.float32)


@pytest.mark.parametrize("fold", [0.0, 0.4])
def test_a_check_under_an_over_check_tiles_at_the_whole_repeat(fold):
    """A gingham whose 18 px check carries a 90 px over-check, about three repeats in the crop: the lattice is
    the over-check's, not the small check's (which correlates well too), and the tile is one whole repeat. A
    plain gingham keeps its own 18 px repeat."""
    from inference.lattice import find_lattice
    lattice = find_lattice(delight(gingham_crop(over_check=90, fold=fold)))
    assert lattice.periods_px == pytest.approx((90.0, 90.0), rel=0.02)
    candidates, details = AnalyticBackend().flatten(gingham_crop(over_check=90, fold=fold), samples=3)
    assert details["method"] == "lattice"
    assert details["tile_fraction"] == pytest.approx([90 / 256, 90 / 256], rel=0.03)
    plain = find_lattice(delight(gingham_crop(fold=fold)))
    assert plain.periods_px == pytest.approx((18.0, 18.0), rel=0.02)


def _check(xs, ys, period):
    """A check of period px: two crossing bands and a small square, grey levels 0.25-0.93."""
    a, b = ((xs % period) < 14).astype(float), ((ys % period) < 14).astype(float)
    return 0.25 + 0.3 * a + 0.3 * b + 0.08 * ((xs % period) > 30) * ((ys % period) > 30)


def test_a_checks_repeats_are_registered_and_combined():
    """A 40 px check under thread noise, with a blemish over one repeat and folds that shift the repeats by
    up to 3 px: the lattice tile is the median of its registered copies, much closer to the clean check than
    one cut of it, which keeps the noise and, at some phases, the blemish."""
    from inference.lattice import combined_region, find_lattice, rectify_region
    size, period = 256, 40
    ys, xs = np.mgrid[0:size, 0:size].astype(np.float64) + 0.5
    drift = 2.0 * np.sin(2 * np.pi * xs / 300) + 1.5 * np.sin(2 * np.pi * ys / 230)
    grey = _check(xs + drift, ys + 0.7 * drift, period) + np.random.default_rng(0).normal(0, 0.06, (size, size))
    grey[100:124, 60:90] = 0.95
    crop = np.repeat(grey[:, :, None], 3, axis=2).astype(np.float32)
    lattice = find_lattice(crop)
    assert lattice.periods_px == pytest.approx((40.0, 40.0), rel=0.03)

    def closeness(tile):
        th, tw = tile.shape[:2]
        ty, tx = np.mgrid[0:th, 0:tw].astype(np.float64) + 0.5
        ideal = np.repeat(_check(tx * period / tw, ty * period / th, period)[:, :, None], 3, axis=2).astype(np.float32)
        first, truth = tile_frame(tile, (tw, th), 160), tile_frame(ideal, (tw, th), 160)
        shown = tile_frame(tile, (tw, th), 160, offset=best_phase(first, truth))
        return metrics.ssim(np.clip(shown, 0, 1), np.clip(truth, 0, 1))

    for phase in ((0.0, 0.0), (0.3, -0.2)):
        single, (th, tw), _ = rectify_region(crop, lattice, (1, 1), phase)
        combined, _, _, copies = combined_region(crop, lattice, (1, 1), phase)
        assert copies >= 10
        ours, one_cut = closeness(combined[:th, :tw]), closeness(single[:th, :tw])
        assert ours > 0.75 and ours > one_cut + 0.2, (phase, ours, one_cut)
    _, details = AnalyticBackend().flatten(crop, samples=1)
    assert details["method"] == "lattice" and details["candidates"][0]["copies_combined"] >= 5


def test_each_sample_says_what_it_is():
    """The notes the app shows on a sample's tooltip and the CLI prints: a lattice's tiles, and the whole crop
    offered for a repeat larger than the one found; stripes; quilting where no repeat is found."""
    from inference.candidate_notes import candidate_notes
    _, details = AnalyticBackend().flatten(gingham_crop(over_check=200), samples=3)
    notes = candidate_notes(details)
    assert len(notes) == 3 and "repeats of the pattern" in notes[0] and "another phase" in notes[1]
    assert notes[2].startswith("the whole crop made tileable: for a repeat larger")
    _, details = AnalyticBackend().flatten(striped_crop(), samples=2)
    assert candidate_notes(details)[0] == "one repeat of the stripes"
    noise = np.random.default_rng(2).random((128, 128, 3)).astype(np.float32)
    _, details = AnalyticBackend().flatten(noise, samples=2)
    assert candidate_notes(details)[0] == "the whole crop made tileable"
    assert candidate_notes(details)[1].startswith("patches of the crop quilted")
    assert not details["striped"]
    # stripes whose repeat the crop holds under twice: the whole crop, and the designer is told why
    ys, xs = np.mgrid[0:140, 0:140].astype(np.float64) + 0.5
    wide = uneven_profile((xs + ys) / math.sqrt(2) / 400.0).astype(np.float32)
    _, details = AnalyticBackend().flatten(wide, samples=1)
    assert details["method"] == "periodic" and details["striped"]
    assert candidate_notes(details)[0].startswith("the whole crop made tileable: striped, but no repeat")
    assert candidate_notes({}) == []



def test_a_check_bent_over_a_large_box_offers_the_cells_of_its_centre():
    """Over a large quad on the sample tee the torso's curve bends the quilted check so much that the crop as
    a whole shows no convincing repeat (lattice confidence 0.47); its centre does (0.58). The whole crop stays
    the first sample, and the last is whole cells of the repeat found in the centre, straight and seamless,
    where it was a quilted patch before."""
    from common.image_io import read_image
    from inference.candidate_notes import candidate_notes
    from inference.extraction import ExtractOptions
    from inference.pipeline import extract
    from inference.region import Region
    from conftest import PHOTOS
    photo = read_image(PHOTOS / "sample_tee_check.png")
    quad = Region.from_quad([(389, 596), (689, 566), (725, 865), (395, 910)])
    r = extract(photo, quad, ExtractOptions(pbr=False), estimate_scale=False)
    assert r.info["method"] == "periodic" and r.info["lattice"] is None
    last = r.info["candidates"][2]
    assert last.get("repeat_from_centre") and last["periods"] == [4, 4]
    cells = np.array(last["tile_fraction"]) * np.array(r.crop.shape[1::-1]) / 4
    assert np.all(np.abs(cells - 17.0) < 1.5), cells                   # the check's cells, about 17 px here
    assert wrap_seam_ratio(r.candidates[2]) < 1.3
    assert "centre" in candidate_notes(r.info)[2]


def _folded_plaid(n=240, seed=1):
    """A plaid woven of warp and weft stripes (I = (A(x) + B(y)) / 2, irregular widths), about one repeat,
    its rows shifted sideways and its columns up and down by folds of 4 px."""
    import cv2
    rng = np.random.default_rng(seed)
    def profile(n):
        p = np.zeros(n, np.float32)
        x = 0
        while x < n:
            w = int(rng.integers(4, 24))
            p[x:x + w] = rng.uniform(0.15, 0.85)
            x += w
        return p
    a, b = profile(n), profile(n)
    ys, xs = np.mgrid[0:n, 0:n].astype(np.float32)
    dx = 4 * np.sin(2 * np.pi * ys / 140)                  # rows shifted: the warp's lines bend
    dy = 4 * np.sin(2 * np.pi * xs / 170 + 1.0)            # columns shifted: the weft's lines bend
    warp = cv2.remap(np.tile(a, (n, 1)), xs + dx, ys, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT101)
    weft = cv2.remap(np.tile(b[:, None], (1, n)), xs, ys + dy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT101)
    img = 0.5 * (warp + weft)
    img = np.stack([img, 0.8 * img + 0.1, 0.6 * img + 0.3], axis=2)
    return np.clip(img + rng.normal(0, 0.005, img.shape), 0, 1).astype(np.float32)


def _max_row_shift(tile: np.ndarray) -> float:
    """How far (px) the rows' vertical lines wander: each row band's best shift against the mean row."""
    g = tile.mean(axis=2)
    g = g - g.mean(axis=1, keepdims=True)
    mean = g.mean(axis=0)
    worst = 0
    for y in range(0, g.shape[0] - 8, 8):
        row = g[y:y + 8].mean(axis=0)
        shifts = range(-8, 9)
        best = max(shifts, key=lambda s: float((np.roll(mean, s)[10:-10] * row[10:-10]).sum()))
        worst = max(worst, abs(best))
    return float(worst)


def test_a_folded_woven_plaid_is_offered_with_its_lines_straight():
    """A plaid the crop holds about once, bent by folds: its second sample is the crop's warp and weft
    straightened (the first, the whole crop, keeps the bends); a print or a pile is not a sum of a row and a
    column profile and keeps its quilted sample."""
    from inference.candidate_notes import candidate_notes
    from inference.woven import MIN_SHARE, woven_check
    crop = _folded_plaid()
    assert woven_check(crop).share > MIN_SHARE
    tiles, details = AnalyticBackend().flatten(crop, samples=3)
    assert details["method"] != "lattice" and details["candidates"][1].get("woven") is not None
    assert _max_row_shift(tiles[0]) >= 3                      # the crop's lines wander with the folds
    assert _max_row_shift(tiles[1]) <= 1                      # the woven sample's are straight
    assert "warp and weft" in candidate_notes(details)[1]
    rng = np.random.default_rng(5)
    import cv2
    pile = cv2.GaussianBlur(rng.random((240, 240)).astype(np.float32), (0, 0), 2.0)
    pile = np.repeat((0.3 + 0.4 * (pile - pile.min()) / np.ptp(pile))[:, :, None], 3, axis=2)
    assert woven_check(pile).share < MIN_SHARE
    _, details = AnalyticBackend().flatten(pile, samples=3)
    assert details["candidates"][1].get("woven") is None
