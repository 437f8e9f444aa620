"""Renders the paper's training pairs (section 3.2) with the project's own renderer.

A texture pair is (x, x0): x a crop of a frontal render of a deformed garment wearing the fabric tiled in
its panels' centimetre space, lit by a white-balanced environment map at a random rotation and exposure, the
crop fully on the garment and about one tile wide on screen; x0 the same fabric, one tile exactly, on a flat
plane under a single point light above its centre, seen straight down by an orthographic camera.
A print pair is (x, print): x a crop around a print placed on a plain-coloured garment, the target the
print's own RGBA art (not a render).

Crops are not cut from a big render: the garment is drawn once into a small geometry buffer (coverage,
panel, facing, world position) to choose where a crop may go and how many pixels one tile spans there, then
only the crop's window is rendered at the pair size, so every pair has full resolution.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from renderer.camera import Camera, orbit_camera, top_down_camera
from renderer.environment import Environment, eval_sh9_irradiance, load_environment
from renderer.garment import Garment, load_garment
from renderer.ibl import ImageBasedLighting
from renderer.material import Material, PanelLook, PrintDecal, TilingTransform
from renderer.primitives import make_plane
from renderer.render_settings import PunctualLight, RenderSettings
from renderer.scene_renderer import GarmentRenderer, GeometryBuffer
from renderer.tiling import panel_cm

from . import pseudo_brdf
from .deformation import deform_garment
from .fabric_sources import FabricSample, FabricSources, resize_map, target_maps
from .prints import ensure_visible_on, generate_print, print_on_black
from .splits import GarmentSource, Split

LUMINANCE = np.array([0.2126, 0.7152, 0.0722])
OVERVIEW_REDUCTION = 4     # the framing overview is rendered at 1/4 of the layout side


@dataclass(frozen=True)
class PairConfig:
    size: int = 256                       # x and x0 side, as the paper
    gbuffer_size: int = 256               # the layout pass (same size as the pairs: no target switches)
    crops_per_scene: int = 4              # pairs drawn from one garment/fabric/light set-up
    tile_cm: tuple[float, float] = (3.0, 16.0)       # log-uniform physical tile size
    crop_tile_ratio: tuple[float, float] = (0.85, 1.15)   # crop side over the on-screen tile side
    min_facing: float = 0.45              # cos(normal, view) everywhere in the crop: no grazing views
    min_crop_px: float = 14.0             # in the layout pass; smaller crops lack coverage detail
    max_crop_fraction: float = 0.6        # of the layout frame
    max_overlap: float = 0.25             # intersection over union between crops of one scene
    azimuth_jitter_deg: float = 30.0
    elevation_deg: tuple[float, float] = (-8.0, 15.0)
    white_radiance: float = 0.72          # a white diffuse fabric facing the camera renders at about this
    exposure_jitter_stops: tuple[float, float] = (-0.6, 0.4)
    deformation_strength: tuple[float, float] = (0.3, 1.3)
    plane_light_height: float = 4.0       # point light above the plane centre, in tile widths (3% fall-off)
    plane_radiance: float = 0.85          # white diffuse under the plane light renders at about this
    print_size_cm: tuple[float, float] = (5.0, 18.0)
    print_crop_margin: tuple[float, float] = (1.12, 1.45)   # crop side over the print's longer side
    tone_mapper: str = "neutral"
    min_panel_fraction: float = 0.95      # of a crop on the panel at its centre: seams only at the edges
    environment_saturation: float = 0.25  # the paper lights with white environments; keep a trace of colour
    orientation_jitter_deg: float = 4.0   # fabric/print up vs screen up in x
    crop_background: tuple[float, float, float] = (0.18, 0.18, 0.18)   # never visible: crops lie on cloth
    max_zoom: float = 8.0                 # the layout view frames at least 1/zoom of the garment's view
    feature_px: tuple[float, float] = (36.0, 110.0)   # a tile (or print) spans this much of the layout
    # Per-pixel passes of each texture crop, in the crop's own frame, stored beside x: 'albedo' (the base
    # colour the shader sampled, sRGB), which makes delighting a pixel-aligned supervised problem; 'tiles'
    # (the tile coordinates the shader sampled, fract(u), fract(v) in red and green), which makes the crop's
    # map onto the tile, folds and perspective included, a supervised one.
    crop_passes: tuple[str, ...] = ()


@dataclass
class Pair:
    x: np.ndarray                          # size x size x 3 float32 sRGB: the distorted, lit crop
    meta: dict                             # JSON-serialisable
    target_key: str                        # which Target this pair maps to (shared within a scene)
    passes: dict[str, np.ndarray] = field(default_factory=dict)   # PairConfig.crop_passes, same frame as x


@dataclass
class Target:
    key: str
    images: dict[str, np.ndarray]          # texture: x0, albedo, normal, roughness, metallic; print: print, print_on_black
    meta: dict = field(default_factory=dict)


@dataclass
class Scene:
    target: Target
    pairs: list[Pair]


@dataclass
class Layout:
    """What crop placement needs from one layout pass, computed once per garment set-up."""
    gbuffer: GeometryBuffer
    valid: np.ndarray          # on the garment and facing the camera
    valid_sum: np.ndarray      # summed-area table of valid, (H+1)x(W+1): a box is checked in O(1)
    room: np.ndarray           # distance to the nearest invalid pixel (where a print has room)
    cm_per_px: np.ndarray      # cloth centimetres per layout pixel, NaN where unknown

    @classmethod
    def of(cls, gbuffer: GeometryBuffer, min_facing: float) -> "Layout":
        valid = gbuffer.coverage & (gbuffer.facing >= min_facing)
        valid_sum = np.pad(valid.astype(np.int32), ((1, 0), (1, 0))).cumsum(0).cumsum(1)
        room = cv2.distanceTransform(np.pad(valid, 1).astype(np.uint8), cv2.DIST_L2, 3)[1:-1, 1:-1]
        return cls(gbuffer, valid, valid_sum, room, _cm_per_pixel(gbuffer))


CROP_PASSES = ("albedo", "tiles")


class PairRenderer:
    """Owns two GarmentRenderers on one GL context (garment view and flat plane) and the caches a worker
    needs: loaded garments, prefiltered environments, fabric sources."""

    def __init__(self, ctx, split: Split, config: PairConfig = PairConfig()):
        unknown = sorted(set(config.crop_passes) - set(CROP_PASSES))
        if unknown:
            raise ValueError(f"unknown crop pass {unknown[0]!r} (choose from {', '.join(CROP_PASSES)})")
        self.ctx = ctx
        self.split = split
        self.config = config
        size = config.size
        # No multisampling: crops lie inside the garment, so there are no geometric edges to antialias
        # (textures are mipmapped), and on llvmpipe the 4x resolve costs more than the shading.
        # 8-bit output: the pairs are stored as 8-bit PNGs, so the GPU's own rounding replaces a float readback.
        self.garment_view = GarmentRenderer(ctx, size, size, samples=0, output_dtype="f1")
        self.plane_view = GarmentRenderer(ctx, size, size, samples=0, share_textures_with=self.garment_view,
                                          output_dtype="f1")
        self.plane_cm = 10.0
        self.plane_view.set_garment(make_plane(self.plane_cm / 100.0))
        self.fabrics = FabricSources(split)
        self._garments: dict[str, Garment] = {}
        self._lighting: dict[str, tuple[Environment, ImageBasedLighting]] = {}
        self._own_lighting = self.garment_view.ibl

    def release(self) -> None:
        for _, ibl in self._lighting.values():
            ibl.release()
        self._own_lighting.release()
        self.plane_view.ibl.release()
        self.garment_view.release()
        self.plane_view.release()

    # ---- caches ------------------------------------------------------------------------------------

    def _garment(self, source: GarmentSource) -> Garment:
        key = str(source.path)
        if key not in self._garments:
            self._garments[key] = load_garment(source.path, units=source.units)
        return self._garments[key]

    def _environment(self, path) -> tuple[Environment, ImageBasedLighting]:
        key = str(path)
        if key not in self._lighting:
            env = load_environment(path, white_balance=True)
            env = _desaturated(env, self.config.environment_saturation)   # the paper's white-light maps
            ibl = ImageBasedLighting(self.ctx, shared_with=self._own_lighting)
            ibl.set_environment(env)
            self._lighting[key] = (env, ibl)
        return self._lighting[key]

    # ---- texture pairs -----------------------------------------------------------------------------

    def texture_scene(self, rng: np.random.Generator, scene_key: str) -> Scene:
        cfg = self.config
        fabric = self.fabrics.draw(rng)
        target = self._flat_target(fabric, scene_key)
        tile_cm = float(np.exp(rng.uniform(np.log(cfg.tile_cm[0]), np.log(cfg.tile_cm[1]))))
        look = PanelLook(fabric.material, TilingTransform(tile_cm, tile_cm,
                                                          offset_cm=tuple(float(v) for v in rng.uniform(0, tile_cm, 2))))
        setup = self._garment_setup(rng, look, tile_cm)
        pairs = []
        boxes: list[tuple[float, float, float]] = []
        for _ in range(3 * cfg.crops_per_scene):           # some crops are refused (mirrored views)
            if len(pairs) == cfg.crops_per_scene:
                break
            box = self._find_crop(rng, setup["layout"], tile_cm, boxes)
            if box is None:
                break
            boxes.append(box)
            cx, cy = int(box[0] + box[2] / 2), int(box[1] + box[2] / 2)
            panel_index = int(setup["gbuffer"].panel[cy, cx])
            local = _screen_jacobian(setup["garment"], panel_index, setup["gbuffer"].position[cy, cx],
                                     setup["camera"], cfg.gbuffer_size)
            if local is None or np.linalg.det(local[0]) > 0:
                continue                                    # mirrored: x would show the fabric flipped
            up = np.linalg.solve(local[0], np.array([0.0, -1.0]))
            # Tile +V lies along cm (sin a, cos a) (tileCoordinates in pbr.glsl): point it up on screen.
            grain = setup["garment"].panels[panel_index].grain_deg
            rotation = float(np.degrees(np.arctan2(up[0], up[1])) - grain + rng.normal(0, cfg.orientation_jitter_deg))
            tiling = TilingTransform(tile_cm, tile_cm, rotation_deg=rotation, offset_cm=look.tiling.offset_cm)
            self.garment_view.set_look(panel_index, PanelLook(fabric.material, tiling))
            x, light, passes = self._render_crop(rng, setup, box)
            meta = {**setup["meta"], **light, "kind": "texture", "crop_index": len(pairs),
                    "crop_box_px": [round(v, 2) for v in box], "layout_size": cfg.gbuffer_size,
                    "tile_cm": round(tile_cm, 4), "panel": setup["garment"].panels[panel_index].name,
                    "material_id": fabric.material_id, "material_source": fabric.source,
                    "tiling": {"rotation_deg": round(rotation, 4),
                               "offset_cm": [float(v) for v in look.tiling.offset_cm]}}
            pairs.append(Pair(x, meta, target.key, passes))
        self.garment_view.forget_unused_textures()        # the previous scene's fabric (shared with the plane)
        return Scene(target, pairs)

    def _flat_target(self, fabric: FabricSample, key: str) -> Target:
        """x0: one tile on the plane, point light above the centre, orthographic top view."""
        cfg = self.config
        size_m = self.plane_cm / 100.0
        height = cfg.plane_light_height * size_m
        # Point light intensity so a white Lambertian surface at the centre has radiance plane_radiance:
        # L = albedo / pi * I / h^2.
        intensity = cfg.plane_radiance * np.pi * height ** 2
        settings = RenderSettings(tone_mapper=cfg.tone_mapper, ibl=False, background="color",
                                  background_color=(0.0, 0.0, 0.0),
                                  light=PunctualLight("point", position=(0.0, height, 0.0), intensity=intensity))
        self.plane_view.set_look_all(PanelLook(fabric.material, TilingTransform(self.plane_cm, self.plane_cm)))
        x0 = self.plane_view.render_image_u8(top_down_camera(size_m, height_m=2 * height), settings)
        images = {"x0": x0, **target_maps(fabric.material, cfg.size)}
        meta = {"material_id": fabric.material_id, "material_source": fabric.source, "material": fabric.meta,
                "plane_light": {"height_tiles": cfg.plane_light_height, "radiance_white": cfg.plane_radiance}}
        return Target(key, images, meta)

    # ---- garment set-up, crops ---------------------------------------------------------------------

    def _garment_setup(self, rng, look: PanelLook, feature_cm: float) -> dict:
        cfg = self.config
        source = self.split.garments[int(rng.integers(len(self.split.garments)))]
        deformation_seed = int(rng.integers(2 ** 31))
        strength = float(rng.uniform(*cfg.deformation_strength))
        garment = deform_garment(self._garment(source), deformation_seed, strength=strength)
        self.garment_view.set_garment(garment, look)
        back = bool(rng.random() < 0.3)
        azimuth = (180.0 if back else 0.0) + float(rng.uniform(-1, 1) * cfg.azimuth_jitter_deg)
        elevation = float(rng.uniform(*cfg.elevation_deg))
        camera = orbit_camera(*garment.bounds, azimuth_deg=azimuth, elevation_deg=elevation, yfov_deg=30.0,
                              margin=1.05)
        # Frame part of the garment, as product and street photos do (a top, a sleeve, the trousers):
        # zoom on a random covered point so that `feature_cm` (a tile, a print) spans feature_px pixels.
        # The overview needs only the median footprint and a covered point: a quarter of the layout's side.
        n = max(16, cfg.gbuffer_size // OVERVIEW_REDUCTION)
        full = self.garment_view.render_gbuffer(camera, n, n)
        ys, xs = np.nonzero(full.coverage)
        zoom = 1.0
        if len(xs):
            cm_per_px = np.nanmedian(_cm_per_pixel(full)[full.coverage]) * n / cfg.gbuffer_size
            wanted_px = float(rng.uniform(*cfg.feature_px))
            zoom = float(np.clip(wanted_px * cm_per_px / feature_cm, 1.0, cfg.max_zoom)) if np.isfinite(cm_per_px) else 1.0
        if zoom > 1.02:
            i = int(rng.integers(len(xs)))
            cx, cy = 2 * (xs[i] + 0.5) / n - 1, 1 - 2 * (ys[i] + 0.5) / n
            half = 1.0 / zoom
            cx, cy = np.clip(cx, -1 + half, 1 - half), np.clip(cy, -1 + half, 1 - half)
            camera = camera.subwindow(cx - half, cy - half, cx + half, cy + half)
        env_path = self.split.environments[int(rng.integers(len(self.split.environments)))]
        env, ibl = self._environment(env_path)
        self.garment_view.use_lighting(ibl)
        rotation = float(rng.uniform(0, 360))
        gbuffer = self.garment_view.render_gbuffer(camera, cfg.gbuffer_size, cfg.gbuffer_size)
        layout = Layout.of(gbuffer, cfg.min_facing)
        meta = {"garment": source.name, "deformation_seed": deformation_seed,
                "deformation_strength": round(strength, 4), "camera": {"azimuth_deg": round(azimuth, 3),
                "elevation_deg": round(elevation, 3), "yfov_deg": 30.0,
                "zoom": round(zoom, 4), "window": list(camera.window) if camera.window else None}, "environment": env_path.name,
                "env_rotation_deg": round(rotation, 3)}
        return {"garment": garment, "camera": camera, "env": env, "rotation": rotation, "gbuffer": gbuffer,
                "layout": layout, "meta": meta}

    def _find_crop(self, rng, layout: "Layout", tile_cm: float, taken, tries: int = 300):
        """A square (x, y, side) in layout pixels, all on the garment and facing the camera, about one tile
        wide on screen; None if the garment offers no such place."""
        cfg = self.config
        gb, sat, cm_per_px = layout.gbuffer, layout.valid_sum, layout.cm_per_px
        ys, xs = np.nonzero(layout.valid)
        if len(xs) == 0:
            return None
        n = gb.panel.shape[0]
        for _ in range(tries):
            i = int(rng.integers(len(xs)))
            cx, cy = xs[i] + 0.5, ys[i] + 0.5
            if not np.isfinite(cm_per_px[ys[i], xs[i]]):
                continue
            side = tile_cm / cm_per_px[ys[i], xs[i]] * rng.uniform(*cfg.crop_tile_ratio)
            if side < cfg.min_crop_px or side > cfg.max_crop_fraction * n:
                continue
            x0, y0 = cx - side / 2, cy - side / 2
            ix0, iy0 = int(np.floor(x0)), int(np.floor(y0))
            ix1, iy1 = int(np.ceil(x0 + side)), int(np.ceil(y0 + side))
            if ix0 < 0 or iy0 < 0 or ix1 > n or iy1 > n:
                continue
            inside = sat[iy1, ix1] - sat[iy0, ix1] - sat[iy1, ix0] + sat[iy0, ix0]
            if inside < (ix1 - ix0) * (iy1 - iy0):
                continue
            centre_panel = gb.panel[ys[i], xs[i]]
            if (gb.panel[iy0:iy1, ix0:ix1] == centre_panel).mean() < cfg.min_panel_fraction:
                continue
            box = (float(x0), float(y0), float(side))
            if any(_iou(box, other) > cfg.max_overlap for other in taken):
                continue
            return box
        return None

    def _render_crop(self, rng, setup: dict, box) -> tuple[np.ndarray, dict, dict]:
        cfg = self.config
        n = cfg.gbuffer_size
        x0, y0, side = box
        window = (2 * x0 / n - 1, 1 - 2 * (y0 + side) / n, 2 * (x0 + side) / n - 1, 1 - 2 * y0 / n)
        camera: Camera = setup["camera"].subwindow(*window)
        # Auto-exposure on the crop centre: irradiance at its normal from the rotated environment.
        gb: GeometryBuffer = setup["gbuffer"]
        normal = gb.normal[int(y0 + side / 2), int(x0 + side / 2)]
        a = np.radians(setup["rotation"])
        c, s = np.cos(a), np.sin(a)
        d = np.array([c * normal[0] - s * normal[2], normal[1], s * normal[0] + c * normal[2]])
        white = float(eval_sh9_irradiance(setup["env"].sh_irradiance, d) @ LUMINANCE)
        jitter = float(rng.uniform(*cfg.exposure_jitter_stops))
        exposure = float(np.log2(cfg.white_radiance / max(white, 1e-4))) + jitter
        settings = RenderSettings(tone_mapper=cfg.tone_mapper, env_rotation_deg=setup["rotation"],
                                  env_exposure=exposure, background="color",
                                  background_color=cfg.crop_background)
        if cfg.crop_passes:               # drawn with the crop, into targets beside it
            passes = self.garment_view.render_passes_u8(camera, settings, ("lit", *cfg.crop_passes))
            x = passes.pop("lit")
        else:
            x, passes = self.garment_view.render_image_u8(camera, settings), {}
        return x, {"env_exposure_stops": round(exposure, 4), "exposure_jitter_stops": round(jitter, 4)}, passes

    # ---- print pairs -------------------------------------------------------------------------------

    def print_scene(self, rng: np.random.Generator, scene_key: str) -> Scene:
        """A print on a plain-coloured garment; the target is the print's RGBA art."""
        cfg = self.config
        lo, hi = self.split.print_seeds
        print_seed = int(rng.integers(lo, hi))
        art = generate_print(print_seed, 512)
        background = _fabric_colour(rng)
        rgba, switched = ensure_visible_on(art.rgba, background)
        roughness, metallic = pseudo_brdf.print_roughness(rng), pseudo_brdf.print_metallic(rng)
        fabric_roughness = pseudo_brdf.textile_roughness(rng)
        relief = self.fabrics.draw_relief_normal(rng)    # weave/knit relief under the plain colour, or None
        base = Material("print ground", np.full((1, 1, 3), background, np.float32), normal=relief,
                        roughness=np.full((1, 1), fabric_roughness))
        tile_cm = float(rng.uniform(4.0, 12.0))
        look = PanelLook(base, TilingTransform(tile_cm, tile_cm))
        setup = self._garment_setup(rng, look, float(np.mean(cfg.print_size_cm)))
        garment = setup["garment"]

        decal = PrintDecal(rgba, (0.0, 0.0), (1.0, 1.0), roughness=roughness, metallic=metallic)
        ay, ax = np.nonzero(rgba[:, :, 3] > 0.02)
        h, w = rgba.shape[:2]
        art_box = (ax.min() / w, ay.min() / h, (ax.max() + 1) / w, (ay.max() + 1) / h) if len(ax) else (0, 0, 1, 1)
        placed = None
        for attempt in range(12):
            placed = self._place_print(rng, setup, decal, art_box, look)
            if placed is not None:
                break
        self.garment_view.forget_unused_textures()
        target = self._print_target(scene_key, rgba, art, print_seed, switched)
        if placed is None:
            return Scene(target, [])
        panel, decal, box, affine = placed
        x, light, _ = self._render_crop(rng, setup, box)
        meta = {**setup["meta"], **light, "kind": "print", "crop_box_px": [round(v, 2) for v in box],
                "layout_size": cfg.gbuffer_size, "panel": garment.panels[panel].name,
                "print_seed": print_seed, "print_kind": art.kind, "print_size_cm": [float(v) for v in decal.size_cm],
                "print_center_cm": [float(v) for v in decal.center_cm], "print_rotation_deg": decal.rotation_deg,
                "print_roughness": roughness, "print_metallic": metallic, "background_srgb": list(map(float, background)),
                "background_roughness": fabric_roughness, "switched_to_white": switched,
                "material_id": f"print:{print_seed}",
                "print_affine_target_to_crop": [[round(float(v), 6) for v in row] for row in affine]}
        return Scene(target, [Pair(x, meta, scene_key)])

    def _print_target(self, key, rgba, art, seed, switched) -> Target:
        size = self.config.size
        small = np.dstack([resize_map(rgba[:, :, :3] * rgba[:, :, 3:], size), resize_map(rgba[:, :, 3], size)])
        alpha = small[:, :, 3:]
        colour = np.where(alpha > 1e-4, small[:, :, :3] / np.maximum(alpha, 1e-4), 0.0)   # un-premultiply
        small = np.dstack([np.clip(colour, 0, 1), alpha]).astype(np.float32)
        return Target(key, {"print": small, "print_on_black": print_on_black(small)},
                      {"material_id": f"print:{seed}", "print_kind": art.kind, "params": art.params,
                       "switched_to_white": switched})

    def _place_print(self, rng, setup: dict, decal: PrintDecal, art_box: tuple, look: PanelLook):
        """Put the print on a visible panel at a random spot with room around it and return (panel, placed
        decal, square crop around it) when the crop lies fully on the garment. The print's footprint on
        screen comes from the panel's local screen Jacobian (no extra render); the crop margin covers
        the cloth's curvature over the print."""
        cfg = self.config
        layout: Layout = setup["layout"]
        gb, garment = layout.gbuffer, setup["garment"]
        valid, room, cm_per_px = layout.valid, layout.room, layout.cm_per_px
        margin = cfg.print_crop_margin[1] * np.sqrt(2)       # the crop and a rotated print must both fit
        with np.errstate(invalid="ignore"):
            max_cm = 2 * room / margin * cm_per_px
            ok = valid & (max_cm >= cfg.print_size_cm[0]) & (2 * room / margin >= cfg.min_crop_px)
        ys, xs = np.nonzero(ok)
        if len(xs) == 0:
            return None
        i = int(rng.integers(len(xs)))
        px, py = xs[i], ys[i]
        panel_index = int(gb.panel[py, px])
        panel = garment.panels[panel_index]
        local = _screen_jacobian(garment, panel_index, gb.position[py, px], setup["camera"], cfg.gbuffer_size)
        if local is None:
            return None
        jacobian, vertex_screen, vertex_cm = local
        if np.linalg.det(jacobian) > 0:
            return None                  # mirrored on screen (cm is y-up, screen y-down): text would read backwards
        centre_screen = np.array([px + 0.5, py + 0.5])
        centre_cm = vertex_cm + np.linalg.solve(jacobian, centre_screen - vertex_screen)
        up = np.linalg.solve(jacobian, np.array([0.0, -1.0]))
        # Print +y lies along cm (-sin a, cos a) for the turn a = rotation - grain (applyPrint in pbr.glsl,
        # renderer.tiling.print_angle): point it up on screen.
        angle = float(np.degrees(np.arctan2(-up[0], up[1])) + rng.normal(0, cfg.orientation_jitter_deg))
        longer = float(rng.uniform(cfg.print_size_cm[0], min(cfg.print_size_cm[1], max_cm[py, px])))
        placed = replace(decal, center_cm=(float(centre_cm[0]), float(centre_cm[1])), size_cm=(longer, longer),
                         rotation_deg=angle + panel.grain_deg)      # renderer.tiling.print_angle
        # Footprint: the art's box (canvas fractions, y down) → panel cm → screen.
        u0, v0, u1, v1 = art_box
        corners = np.array([[u0, v0], [u1, v0], [u1, v1], [u0, v1]])
        local_cm = np.c_[(corners[:, 0] - 0.5) * longer, (0.5 - corners[:, 1]) * longer]
        a = np.radians(angle)
        rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        screen = centre_screen + (jacobian @ (rot @ local_cm.T)).T
        (bx0, by0), (bx1, by1) = screen.min(axis=0), screen.max(axis=0)
        n = cfg.gbuffer_size
        side = max(bx1 - bx0, by1 - by0) * float(rng.uniform(*cfg.print_crop_margin))
        cx, cy = (bx0 + bx1) / 2, (by0 + by1) / 2
        x0, y0 = cx - side / 2, cy - side / 2
        ix0, iy0, ix1, iy1 = int(np.floor(x0)), int(np.floor(y0)), int(np.ceil(x0 + side)), int(np.ceil(y0 + side))
        if side < cfg.min_crop_px or ix0 < 0 or iy0 < 0 or ix1 > n or iy1 > n:
            return None
        if not valid[iy0:iy1, ix0:ix1].all():
            return None
        self.garment_view.set_look(panel_index, PanelLook(look.material, look.tiling, [placed]))
        # Target canvas pixel (size² grid, y down) → crop pixel, to first order (the Jacobian at the print's
        # centre; the cloth's curvature over the print is left out): for targets in the crop's frame.
        s_px, k = float(cfg.size), cfg.size / side
        d_lin = np.diag([longer / s_px, -longer / s_px])
        d_off = np.array([longer * (0.5 / s_px - 0.5), longer * (0.5 - 0.5 / s_px)])
        linear = k * jacobian @ rot @ d_lin
        offset = k * (centre_screen + jacobian @ rot @ d_off - np.array([x0, y0])) - 0.5
        affine = np.c_[linear, offset]
        return panel_index, placed, (float(x0), float(y0), float(side)), affine


def _desaturated(env: Environment, saturation: float) -> Environment:
    from renderer.environment import environment_from_array
    grey = (env.radiance @ LUMINANCE.astype(np.float32))[:, :, None]
    radiance = grey + saturation * (env.radiance - grey)
    return environment_from_array(np.maximum(radiance, 0.0), env.name)


def _screen_jacobian(garment: Garment, panel_index: int, point: np.ndarray, camera: Camera, size: int):
    """d(screen px)/d(panel cm) at a surface point, from the triangle at the nearest vertex of the panel,
    with that vertex's screen position and panel-cm coordinate. Screen x right, y down; cm y up, so a
    proper (unmirrored) view has a negative determinant."""
    panel = garment.panels[panel_index]
    faces = garment.faces[panel.face_start:panel.face_start + panel.face_count].astype(np.int64)
    vertices = np.unique(faces)
    nearest = vertices[np.argmin(np.sum((garment.positions[vertices] - point) ** 2, axis=1))]
    touching = faces[(faces == nearest).any(axis=1)]
    if len(touching) == 0:
        return None
    tri = touching[0]
    tri = np.roll(tri, -int(np.nonzero(tri == nearest)[0][0]))        # nearest vertex first
    clip = np.c_[garment.positions[tri], np.ones(3)] @ camera.view_projection(1.0).T
    ndc = clip[:, :2] / clip[:, 3:4]
    screen = np.c_[(ndc[:, 0] + 1) / 2 * size, (1 - ndc[:, 1]) / 2 * size]
    cm = panel_cm(garment.uvs[tri], panel)
    d_screen, d_cm = (screen[1:] - screen[0]).T, (cm[1:] - cm[0]).T       # 2x2 each
    if abs(np.linalg.det(d_cm)) < 1e-12 or abs(np.linalg.det(d_screen)) < 1e-12:
        return None
    return d_screen @ np.linalg.inv(d_cm), screen[0], cm[0]


def _cm_per_pixel(gb: GeometryBuffer) -> np.ndarray:
    """Centimetres of cloth per layout pixel, from world-position differences between neighbours on the
    same panel (NaN where unknown)."""
    p, panel = gb.position, gb.panel
    same_x = (panel[:, 1:] == panel[:, :-1]) & (panel[:, 1:] >= 0)
    same_y = (panel[1:] == panel[:-1]) & (panel[1:] >= 0)
    dx = np.where(same_x, np.linalg.norm(p[:, 1:] - p[:, :-1], axis=2), np.nan)
    dy = np.where(same_y, np.linalg.norm(p[1:] - p[:-1], axis=2), np.nan)
    dx = np.pad(dx, ((0, 0), (0, 1)), constant_values=np.nan)
    dy = np.pad(dy, ((0, 1), (0, 0)), constant_values=np.nan)
    # A square crop should hold about one tile's area: the geometric mean of the two pixel footprints.
    step = np.where(np.isfinite(dx) & np.isfinite(dy), np.sqrt(dx * dy), np.where(np.isfinite(dx), dx, dy))
    return step * 100.0


def _iou(a, b) -> float:
    ax, ay, s = a
    bx, by, t = b
    w = max(0.0, min(ax + s, bx + t) - max(ax, bx))
    h = max(0.0, min(ay + s, by + t) - max(ay, by))
    inter = w * h
    return inter / (s * s + t * t - inter)


def _fabric_colour(rng) -> np.ndarray:
    """A plain garment colour in sRGB: greys, darks, pastels and saturated dyes."""
    import colorsys
    kind = rng.random()
    if kind < 0.3:
        v = rng.uniform(0.05, 0.95)
        return np.array([v, v, v], np.float32)
    h = rng.random()
    s = rng.uniform(0.15, 0.5) if kind < 0.65 else rng.uniform(0.5, 0.9)
    v = rng.uniform(0.15, 0.95)
    return np.array(colorsys.hsv_to_rgb(h, s, v), np.float32)
