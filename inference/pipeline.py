"""The one extraction call the app's worker thread, the CLI and the evaluation harness share:
photo + region + options → flat tileable candidates, PBR maps, an RGBA print, a physical tile size.

Steps (each timed, each followed by a cancellation check):
  1. read and check the photo; 2. rectify the region (box or perspective quad); 3. flatten with the chosen
  backend (n candidates); 4. prints: alpha by the chosen rule, trimmed; textures: PBR maps of the chosen
  candidate; 5. tile size in cm from the garment silhouette (paper appendix C.3).
Nothing here touches GL; nothing is written to disk (the CLI and the app write results atomically).
"""

from __future__ import annotations

import threading
import time
from dataclasses import replace
from pathlib import Path
from typing import Optional

import numpy as np

from .extraction import (COMPACT_RELIEF, CancelToken, ExtractionError, Extraction, ExtractOptions, ProgressFn,
                         TileScale, no_progress)
from .region import Region, rectify

MAX_PHOTO_PIXELS = 50_000_000       # common.image_io.MAX_PIXELS: the pixel budget of one image

_backends: dict[tuple, object] = {}
_backends_lock = threading.Lock()


def get_backend(options: ExtractOptions):
    """Backends are kept once made: the official and compact ones hold loaded networks."""
    key = (options.backend, options.checkpoint, options.device,
           (options.delighting, _fixed_photo_white(options)) if options.backend == "analytic" else None)
    with _backends_lock:
        backend = _backends.get(key)
        if backend is None:
            if options.backend == "analytic":
                from .backends.analytic import AnalyticBackend
                backend = AnalyticBackend(delighter=_delighter(options), photo_white=_fixed_photo_white(options))
            elif options.backend == "official":
                from .backends.official import OfficialBackend
                backend = OfficialBackend(options.checkpoint, device=options.device)
            elif options.backend == "compact":
                try:
                    from .backends.compact import CompactBackend
                except ImportError as exc:
                    raise ExtractionError("the compact backend's models are not part of this build yet "
                                          "(use --backend analytic)") from exc
                backend = CompactBackend(options.checkpoint, device=options.device)
            else:
                raise ExtractionError(f"unknown backend '{options.backend}'")
            _backends[key] = backend
    return backend


def _delighter(options: ExtractOptions):
    """The learned delighter that options ask for, or None for the analytic one."""
    if options.delighting == "analytic":
        return None
    from .backends.compact import MODELS_DIR, is_installed      # no torch: only the model card is looked at
    folder = options.checkpoint or MODELS_DIR
    if not is_installed("delight", folder):
        if options.delighting == "auto":
            return None
        raise ExtractionError(f"no delighting model in {folder} (train one with `fabricdiffusion train delight "
                              f"... --ship assets/models`, or use --delighting analytic)")
    from .compact.learned_delighting import LearnedDelighter     # numpy: no torch at run time
    from .compact.weights import WeightsError
    try:
        return LearnedDelighter(folder)
    except WeightsError as exc:
        raise ExtractionError(str(exc)) from exc


def warm_up(options: ExtractOptions) -> threading.Thread:
    """Start loading, on a daemon thread, what an extraction with these options will need: the backend (the
    learned delighter with it) and the compact PBR estimator, torch with them. A cold run then overlaps that
    with reading and rectifying the photo; get_backend and the model cache hand the same objects to extract."""
    def load():
        try:
            get_backend(options)
            if options.pbr and options.kind == "texture" and options.pbr_estimator in ("auto", "compact"):
                from .backends.compact import _device, pbr_runs_in_torch, is_installed, load_compact, load_pbr_numpy
                if is_installed("pbr", None):
                    if pbr_runs_in_torch(options.device):
                        load_compact("pbr", None, _device(options.device))
                    else:
                        load_pbr_numpy(None)
        except Exception:            # extract itself reports whatever fails here, in its own words
            pass
    thread = threading.Thread(target=load, name="warm-up", daemon=True)
    thread.start()
    return thread


def backend_unavailable(name: str, kind: str = "texture", checkpoint=None) -> Optional[str]:
    """None when the backend can run a capture of this kind with this checkpoint folder, else why not, in
    one line (the app shows it beside the backend's name instead of offering a run that fails)."""
    if name == "analytic":
        return None
    if name == "compact":
        try:
            from .backends.compact import is_installed
        except ImportError:
            return "needs torch, which this installation lacks"
        model = "texture" if kind == "texture" else "print"
        if not is_installed(model, checkpoint or None):
            where = f"'{checkpoint}'" if checkpoint else "assets/models"
            return (f"no compact {model} model in {where} (train one with `fabricdiffusion train {model} ... "
                    "--ship assets/models`)")
        return None
    if name == "official":
        import importlib.util
        if importlib.util.find_spec("diffusers") is None:
            return "needs the diffusers package, which this installation lacks"
        from .backends.official import check_pipeline_folder, find_pipeline_folder
        try:
            check_pipeline_folder(find_pipeline_folder(checkpoint, kind))
        except ExtractionError as exc:
            return str(exc).splitlines()[0]
        return None
    return f"unknown backend '{name}'"


def load_photo(photo) -> np.ndarray:
    """A path or an array → HxWx3 float32 sRGB in [0, 1], EXIF orientation applied, with clear messages
    for what cannot be a photo."""
    from common.image_io import ImageReadError, read_image, read_image_info, to_rgb
    if isinstance(photo, (str, Path)):
        try:
            info = read_image_info(photo)
        except ImageReadError as exc:
            raise ExtractionError(str(exc)) from exc
        if info.width * info.height > MAX_PHOTO_PIXELS:
            raise ExtractionError(f"{photo}: {info.width}x{info.height} is too large to extract from "
                                  f"(limit {MAX_PHOTO_PIXELS // 1_000_000} MP); downscale it first")
        try:
            pixels = read_image(photo)
        except ImageReadError as exc:
            raise ExtractionError(str(exc)) from exc
    else:
        pixels = np.asarray(photo)
        if pixels.dtype == np.uint8:
            pixels = pixels.astype(np.float32) / 255.0
        elif pixels.dtype == np.uint16:
            pixels = pixels.astype(np.float32) / 65535.0
    if pixels.ndim not in (2, 3) or min(pixels.shape[:2]) < 2:
        raise ExtractionError(f"expected an image, got an array of shape {pixels.shape}")
    rgb = to_rgb(np.asarray(pixels, np.float32))
    if not np.isfinite(rgb).all():
        rgb = np.nan_to_num(rgb, nan=0.0, posinf=1.0, neginf=0.0)
    return np.clip(rgb, 0.0, 1.0).astype(np.float32)


def extract(photo, region: Region, options: ExtractOptions = ExtractOptions(), *,
            progress: ProgressFn = no_progress, cancel: Optional[CancelToken] = None,
            garment_mask: Optional[np.ndarray] = None, garment_width_cm: Optional[float] = None,
            estimate_scale: bool = True, garment_profile=None) -> Extraction:
    """garment_profile: the 3D garment's silhouette profile (inference.garment_profile), when the garment is
    known: the tile size then comes from matching it to the photo's silhouette instead of a width prior."""
    cancel = cancel or CancelToken()
    timings: dict[str, float] = {}
    t = time.perf_counter()

    # 1. The photo.
    progress("read", 0, 1)
    image = load_photo(photo)
    region.validate(image.shape[1], image.shape[0])
    if options.neutral is not None:
        from .white_balance import white_balanced
        image = white_balanced(image, options.neutral)
    timings["read"] = time.perf_counter() - t
    cancel.raise_if_cancelled()

    # 2. The region, rectified upright.
    t = time.perf_counter()
    crop = rectify(image, region, max_side=options.max_crop_px)
    if min(crop.shape[:2]) < MIN_CROP_SIDE:
        raise ExtractionError(f"the region is too thin to make a texture from: {crop.shape[1]}x{crop.shape[0]} px "
                              f"once rectified and fitted in {options.max_crop_px} px (at least {MIN_CROP_SIDE} px "
                              "on its short side); drag a wider box")
    timings["rectify"] = time.perf_counter() - t
    cancel.raise_if_cancelled()

    # 2b. The garment mask the tile size is read from: it needs only the photo, so it is made before the
    # flatten, while a cold process may still be loading torch and the models (warm_up) on another core.
    if estimate_scale and garment_mask is None and _why_no_tile_scale(image) is None:
        t = time.perf_counter()
        progress("segment", 0, 1)
        from .segmentation import garment_mask as segment
        garment_mask = segment(image, seed_box=None)
        timings["segment"] = time.perf_counter() - t
        cancel.raise_if_cancelled()

    # 3. Flatten (the analytic backend's texture in the flat render's light, from the photo's exposure).
    t = time.perf_counter()
    backend = get_backend(options)
    light = {}
    if options.backend in ("analytic", "compact") and options.kind == "texture":
        light["photo_white"], photo_white_from = _photo_white(options, image, region, crop, garment_mask)
    elif options.backend == "analytic" and options.kind == "print":
        # The garment's level from the fabric around the print: the crop's border, which the print's
        # background model starts from too (the print's own colours would pick other things of its colour).
        light["photo_white"], photo_white_from = _photo_white(options, image, region, _border_pixels(crop),
                                                              garment_mask)
        garment_in_crop = _mask_in_crop(garment_mask, region, crop.shape[:2])
        if garment_in_crop is not None:
            light["garment"] = garment_in_crop
    if options.backend == "analytic" and options.kind == "texture" and options.fabric_beyond:
        # The fabric past the box, for the sample that keeps the crop in place to close its wrap-around with
        # (made only where such a sample is: stripes and a lattice's first samples do not need it).
        from .surround import region_surround
        light["surround"] = lambda: region_surround(image, region, crop.shape, garment_mask)
    candidates, details = backend.flatten(crop, kind=options.kind, samples=options.samples, seed=options.seed,
                                          steps=options.steps, guidance=options.guidance, progress=progress,
                                          cancel=cancel, **light)
    if light:
        details["photo_white_from"] = photo_white_from
    if not candidates:
        raise ExtractionError(f"the {options.backend} backend returned no candidates")
    timings["flatten"] = time.perf_counter() - t
    cancel.raise_if_cancelled()
    result = Extraction(candidates=[np.clip(np.asarray(c, np.float32), 0, 1) for c in candidates],
                        confidence=float(details.get("confidence") or 0.0), crop=crop, info=dict(details))
    result.info["backend"] = options.backend
    if options.neutral is not None:
        result.info["neutral"] = [round(float(v), 5) for v in options.neutral]

    # 4. Print alpha, or PBR maps.
    t = time.perf_counter()
    if options.kind == "print":
        from .print_alpha import print_from_generated
        progress("alpha", 0, 1)
        result.print_rgba = print_from_generated(result.texture, rule=options.alpha_rule,
                                                 threshold=options.alpha_threshold)
        timings["alpha"] = time.perf_counter() - t
    elif options.pbr:
        progress("pbr", 0, 1)
        result.pbr = estimate_pbr(result.texture, options, photo_white=result.info.get("photo_white"))
        timings["pbr"] = time.perf_counter() - t
    cancel.raise_if_cancelled()

    # 5. Physical tile size from the garment silhouette.
    if estimate_scale:
        t = time.perf_counter()
        progress("scale", 0, 1)
        skipped = _why_no_tile_scale(image)
        if skipped is None:
            result.tile_scale = suggest_tile_scale(image, region, details, garment_mask, garment_width_cm,
                                                   garment_profile, result.info)
            skipped = _implausible(result.tile_scale)
        if skipped is not None:
            result.tile_scale = None
            result.info["tile_scale_skipped"] = skipped
        else:
            result.info["candidate_tile_cm"] = candidate_tile_sizes(result.tile_scale, details,
                                                                    len(result.candidates))
        timings["scale"] = time.perf_counter() - t
    result.timings = timings
    progress("done", 1, 1)
    return result


def _fixed_photo_white(options: ExtractOptions) -> float:
    """The photo_white a backend is made with: the option's, or PHOTO_WHITE where it is read per photo."""
    from .flat_light import PHOTO_WHITE
    return PHOTO_WHITE if options.photo_white is None else float(options.photo_white)


def _mask_in_crop(garment_mask, region: Region, shape) -> Optional[np.ndarray]:
    """The garment mask seen in the crop's frame (HxW bool of the crop's shape), or None where there is no
    mask of this photo or it covers under flat_light.MIN_BOX_ON_MASK of the box (it is then of something
    else). Only the region's bounds are read from the photo-sized mask."""
    from . import flat_light
    if garment_mask is None or np.ndim(garment_mask) != 2:
        return None
    if flat_light.box_share_on_mask(garment_mask, region.corners()) < flat_light.MIN_BOX_ON_MASK:
        return None
    mh, mw = np.shape(garment_mask)
    c = region.corners()
    x0, y0 = max(0, int(np.floor(c[:, 0].min()))), max(0, int(np.floor(c[:, 1].min())))
    x1, y1 = min(mw, int(np.ceil(c[:, 0].max())) + 1), min(mh, int(np.ceil(c[:, 1].max())) + 1)
    part = np.asarray(garment_mask[y0:y1, x0:x1], np.float32)
    local = Region.from_quad(c - [x0, y0])
    seen = rectify(part, local, max_side=max(shape))
    if seen.ndim == 3:
        seen = seen[:, :, 0]
    if seen.shape[:2] != tuple(shape):
        import cv2
        seen = cv2.resize(seen, (shape[1], shape[0]), interpolation=cv2.INTER_LINEAR)
    return seen > 0.5


def _border_pixels(crop: np.ndarray, share: float = 0.04) -> np.ndarray:
    """Nx1x3: the pixels of the crop's outer ring, share of its shorter side wide (at least 2 px)."""
    h, w = crop.shape[:2]
    b = max(2, int(round(share * min(h, w))))
    ring = np.ones((h, w), bool)
    ring[b:h - b, b:w - b] = False
    return np.asarray(crop, np.float32)[ring][:, None, :3]


def _photo_white(options: ExtractOptions, image: np.ndarray, region: Region, crop: np.ndarray,
                 garment_mask) -> tuple[float, str]:
    """(photo_white for this crop, where it came from: 'option', 'garment' or 'default'). The garment's level
    is read only where its mask covers at least flat_light.MIN_BOX_ON_MASK of the box."""
    from . import flat_light
    if options.photo_white is not None:
        return float(options.photo_white), "option"
    if garment_mask is None or np.shape(garment_mask) != image.shape[:2]:
        return flat_light.PHOTO_WHITE, "default"
    if flat_light.box_share_on_mask(garment_mask, region.corners()) < flat_light.MIN_BOX_ON_MASK:
        return flat_light.PHOTO_WHITE, "default"          # the mask is of something else than the box's garment
    level = flat_light.garment_lit_level(image, garment_mask, crop)
    if level is None:
        return flat_light.PHOTO_WHITE, "default"
    return flat_light.crop_photo_white(crop, level), "garment"


AUTO_ROUGHNESS_FROM = "compact"     # `auto`: roughness from the compact estimator, every other map analytic


def estimate_pbr(texture: np.ndarray, options: ExtractOptions, photo_white: Optional[float] = None):
    """PBR maps of a flat texture, by options.pbr_estimator: 'analytic', 'compact', or 'auto', which takes
    each map from the estimator that wins it on the Cycles dev set (docs/evaluation.md): albedo and metallic
    from the analytic estimator, roughness from the compact estimator when its weights are installed, and the
    normal map from the compact estimator where it refines the analytic one (PBRConfig.normal_base; the height
    then integrates it), else from the analytic estimator (whose normals have relief where a compact
    estimator trained to a flat map has none). The compact weights come from the
    compact backend's checkpoint folder when that backend is chosen and the folder holds a PBR estimator,
    else from assets/models. photo_white: the level the texture was put in the flat light with
    (Extraction.info["photo_white"]): the analytic relief is read from the texture at the photo's levels, whose
    highlights the flat light's shoulder has not compressed."""
    from .flat_light import to_photo_light
    from .pbr_analytic import estimate_pbr as analytic_pbr
    relief = to_photo_light(texture, float(photo_white)) if photo_white else None
    if options.pbr_estimator == "analytic":
        return analytic_pbr(texture, normal_strength=options.normal_strength, relief_srgb=relief)
    compact = _compact_pbr(texture, options, required=options.pbr_estimator == "compact")
    if options.pbr_estimator == "compact":
        return compact
    maps = analytic_pbr(texture, normal_strength=options.normal_strength, relief_srgb=relief)
    if compact is not None and compact.estimator == COMPACT_RELIEF:
        height = _height_of(compact.normal, maps, options.normal_strength)
        maps = replace(maps, normal=compact.normal, roughness=compact.roughness, height=height,
                       estimator="auto: analytic albedo, compact normal and roughness")
    elif compact is not None:
        maps = replace(maps, roughness=compact.roughness, estimator="auto: analytic, compact roughness")
    else:
        maps = replace(maps, estimator="auto: analytic")
    return maps


def _height_of(normal: np.ndarray, analytic, normal_strength: float) -> np.ndarray:
    """The height map of a refined normal map (integrated on the torus), at the analytic height's level and
    units, so that a displacement map and the normal map show the same relief."""
    from .pbr_analytic import height_from_normals, slope_scale_for
    height = height_from_normals(normal, slope_scale_for(normal.shape, max(float(normal_strength), 1e-3)))
    level = float(np.median(analytic.height)) if analytic.height is not None else 0.5
    return np.clip(height - float(np.median(height)) + level, 0.0, 1.0).astype(np.float32)


def _compact_pbr(texture: np.ndarray, options: ExtractOptions, required: bool):
    """The compact estimator's maps, or None where it is not installed (an error when required)."""
    try:
        from .backends.compact import estimate_pbr_compact, is_installed
    except ImportError:                     # no torch in this environment
        if required:
            raise
        return None
    folder = options.checkpoint if options.backend == "compact" else None
    folder = folder if folder and is_installed("pbr", folder) else None
    maps = estimate_pbr_compact(texture, replace(options, checkpoint=folder))
    if maps is None and required:
        raise ExtractionError("the compact PBR estimator's weights are not installed (assets/models/"
                              "pbr_estimator.json and .safetensors); choose the analytic estimator, or "
                              "train one with `fabricdiffusion train pbr`")
    return maps


MIN_CROP_SIDE = 8                  # px of the rectified crop: below this there is no texture to see
MIN_SCALE_PHOTO_SIDE = 32          # px: below this there is no silhouette to segment
TILE_CM_RANGE = (0.1, 500.0)       # a tile size outside it says the estimate failed, not the cloth


def _why_no_tile_scale(image: np.ndarray):
    if min(image.shape[:2]) < MIN_SCALE_PHOTO_SIDE:
        return (f"the photo is {image.shape[1]}x{image.shape[0]} px, too small to find the garment's silhouette; "
                "set the tile size by hand")
    return None


def _implausible(scale: TileScale):
    lo, hi = TILE_CM_RANGE
    if not (lo <= scale.width_cm <= hi and lo <= scale.height_cm <= hi):
        return (f"the silhouette gives a {scale.width_cm:.3g} x {scale.height_cm:.3g} cm tile, outside "
                f"{lo:g}-{hi:g} cm; set the tile size by hand")
    return None


def candidate_tile_sizes(scale: TileScale, details: dict, count: int) -> list:
    """[width, height, sigma] in cm for each candidate: the candidates of one crop share its pixels per cm,
    and each covers its own extent of the crop (details["candidates"][i]["tile_fraction"]), so picking
    another sample changes the tile's size with it."""
    base = details.get("tile_fraction") or (1.0, 1.0)
    extras = details.get("candidates") or []
    sizes = []
    for i in range(count):
        f = (extras[i].get("tile_fraction") if i < len(extras) and isinstance(extras[i], dict) else None) or base
        kx, ky = float(f[0]) / float(base[0]), float(f[1]) / float(base[1])
        sizes.append([round(scale.width_cm * kx, 3), round(scale.height_cm * ky, 3),
                      round(scale.sigma_cm * max(kx, ky), 3)])
    return sizes


def suggest_tile_scale(image: np.ndarray, region: Region, details: dict, garment_mask=None,
                       garment_width_cm=None, garment_profile=None, info: Optional[dict] = None) -> TileScale:
    """Tile size in cm for the chosen candidate, the candidate's extent as a fraction of the crop from the
    backend (a lattice cut can be one period of a bigger crop): from the garment in hand when its profile
    is given and matches the photo's silhouette, else the silhouette with a garment width (given or the
    default). info gets a note when a given garment does not match."""
    from .segmentation import garment_mask as segment
    from .tile_scale import estimate_tile_scale, garment_tile_scale
    mask = garment_mask if garment_mask is not None else segment(image, seed_box=None)
    fraction = details.get("tile_fraction", (1.0, 1.0))
    if garment_profile is not None:
        from .garment_profile import fit_profile
        fit = fit_profile(mask, garment_profile)
        if fit is not None:
            if info is not None:
                info["garment_fit"] = {"px_per_cm": round(fit.px_per_cm, 3), "yaw_deg": fit.yaw_deg,
                                       "cost": round(fit.cost, 3)}
            return garment_tile_scale(fit, garment_profile, region, tile_fraction=fraction)
        if info is not None:
            info["garment_fit"] = ("the photo's silhouette does not match the garment's (too little of it shows "
                                   "whole, or another shape); the tile size assumes a garment width instead")
    return estimate_tile_scale(mask, region, garment_width_cm=garment_width_cm, tile_fraction=fraction)
