"""The garment renderer: one garment, a look per panel, one environment, drawn into any framebuffer.

Used by the app's viewport (a window's framebuffer), the `render` command and the synthetic-data builder
(offscreen through EGL). Textures are uploaded once per material or print and cached by its uid; tiling,
print placement, lights and cameras are uniforms, so changing them costs nothing but a frame.
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass, replace

import cv2
import numpy as np

from .camera import Camera
from .environment import Environment, uniform_environment
from .garment import Garment
from .ibl import ImageBasedLighting, PrefilterConfig
from . import periodic_mipmaps
from .material import Material, PanelLook, PrintDecal
from .render_settings import BACKGROUNDS, DEBUG_VIEWS, LIGHT_KINDS, PAIRED_VIEWS, TONE_MAPPERS, RenderSettings
from .shader_library import load_program, set_uniform as _set
from .tiling import print_angle, tile_angle


SRGB8_ALPHA8 = 0x8C43
MAX_MATERIAL_TEXTURE = 4096  # larger maps are area-downsampled on upload: a viewport never needs more
GBUFFER_TARGETS_KEPT = 3     # geometry-buffer sizes kept allocated at once
MIPMAP_VARIANT_SIZES = ((4, 4), (4, 3), (3, 4), (3, 3))    # each side a power of two or not (prepare_mipmaps)

# Texture units, fixed for the whole program (set once, as moderngl-window examples do).
UNIT_ALBEDO, UNIT_NORMAL, UNIT_SPECULAR, UNIT_LUT, UNIT_SOURCE, UNIT_IRRADIANCE = 0, 1, 3, 4, 5, 10
UNIT_SHEEN_LUT = 11
UNIT_PRINTS = (6, 7, 8, 9)


@dataclass
class GeometryBuffer:
    """What the camera sees of the garment, per pixel (row 0 at the top)."""
    position: np.ndarray     # HxWx3 world position, metres
    normal: np.ndarray       # HxWx3 unit normal turned towards the camera
    facing: np.ndarray       # HxW cosine between normal and view ray (0 where empty)
    panel: np.ndarray        # HxW int32 panel index, -1 where no garment
    uv: np.ndarray | None = None   # HxWx2 garment UV (render_gbuffer(..., with_uv=True))

    @property
    def coverage(self) -> np.ndarray:
        return self.panel >= 0


@dataclass
class _MaterialTextures:
    albedo_roughness: object       # sRGB RGB albedo, linear A roughness
    normal_metallic: object        # RGB tangent-space normal, A metallic

    def release(self) -> None:
        self.albedo_roughness.release()
        self.normal_metallic.release()


@dataclass
class _Output:
    """One output image: its texture, a framebuffer to resolve MSAA into it, one to draw into it directly."""
    texture: object
    fbo_resolved: object
    fbo_direct: object

    def release(self) -> None:
        for obj in (self.fbo_direct, self.fbo_resolved, self.texture):
            obj.release()


@dataclass
class _Offscreen:
    color_ms: object
    depth_ms: object
    fbo_ms: object
    depth_direct: object
    outputs: tuple

    @staticmethod
    def make(ctx, width: int, height: int, samples: int, dtype: str) -> "_Offscreen":
        color_ms = ctx.renderbuffer((width, height), 4, samples=samples, dtype=dtype)
        depth_ms = ctx.depth_renderbuffer((width, height), samples=samples)
        fbo_ms = ctx.framebuffer(color_attachments=[color_ms], depth_attachment=depth_ms)
        depth_direct = ctx.depth_renderbuffer((width, height))
        outputs = []
        for _ in range(2):
            texture = ctx.texture((width, height), 4, dtype=dtype)
            outputs.append(_Output(texture, ctx.framebuffer(color_attachments=[texture]),
                                   ctx.framebuffer(color_attachments=[texture], depth_attachment=depth_direct)))
        return _Offscreen(color_ms, depth_ms, fbo_ms, depth_direct, tuple(outputs))

    def release(self) -> None:
        for output in self.outputs:
            output.release()
        for obj in (self.fbo_ms, self.color_ms, self.depth_ms, self.depth_direct):
            obj.release()


class GarmentRenderer:
    def __init__(self, ctx, width: int = 1280, height: int = 800, samples: int = 4,
                 prefilter: PrefilterConfig = PrefilterConfig(), share_textures_with: "GarmentRenderer | None" = None,
                 output_dtype: str = "f4"):
        self.ctx = ctx
        # The resolved image: float for measurements and EXR; 'f1' (RGBA8) for a display, which samples it
        # several times faster on software GL.
        self.output_dtype = output_dtype
        # PBR and background programs are built per combination of features in use (shader defines, as
        # glTF-Sample-Viewer does): software GL runs both sides of a uniform `if`, so a print slot, a light
        # or a debug view that is off must not be in the program at all.
        self._programs: dict[tuple, object] = {}
        self._solid_backgrounds: dict[tuple, tuple[float, float, float]] = {}
        self._program_vaos: dict[int, object] = {}
        self.unlit = load_program(ctx, "unlit.glsl")
        self.gbuffer = load_program(ctx, "gbuffer.glsl")
        self.ibl = ImageBasedLighting(ctx, prefilter,
                                      shared_with=share_textures_with.ibl if share_textures_with else None)
        # A fast frame's garment reads the prefiltered environment from its nearest level (another twentieth
        # of its shading on software GL; a fabric's high roughness reads it where the levels change slowly).
        # A sampler on the garment's unit does it, so the blurred background keeps its own blur.
        self._fast_env_sampler = ctx.sampler(repeat_x=True, repeat_y=False,
                                             filter=(ctx.LINEAR_MIPMAP_NEAREST, ctx.LINEAR))
        self._fast_frame = False
        self.ibl.set_environment(uniform_environment(1.0))
        self.max_texture_size = min(MAX_MATERIAL_TEXTURE, int(ctx.info["GL_MAX_TEXTURE_SIZE"]))
        # Anisotropic filtering sharpens fabric at grazing angles but costs ~4x per sample on llvmpipe:
        # off on software GL, 8x on hardware.
        self.anisotropy = 1.0 if "llvmpipe" in ctx.info.get("GL_RENDERER", "") else 8.0
        self.texture_uploads = 0          # counted so tests can prove a tiling change uploads nothing
        # Renderers on one context may share uploaded materials (the data builder's garment and plane views);
        # the owner frees them, and its forget_unused_textures() must see every look the sharers show.
        self._owns_material_textures = share_textures_with is None
        self._material_textures: dict[int, _MaterialTextures] = (
            {} if self._owns_material_textures else share_textures_with._material_textures)
        self._print_textures: dict[int, object] = {}
        self.garment: Garment | None = None
        self.looks: list[PanelLook] = []
        self._vbo = self._ibo = self._unlit_vao = self._gbuffer_vao = None
        # Geometry-buffer targets by (size, with_uv): the data builder alternates a small overview with the
        # layout pass, the app a 1x1 pick with the viewport. The oldest is freed beyond GBUFFER_TARGETS_KEPT.
        self._gbuffer_targets: dict[tuple, tuple] = {}
        self.samples = min(samples, ctx.max_samples)
        self._offscreen: _Offscreen | None = None
        self._paired: dict = {}            # render_passes_u8's framebuffers by their number of targets
        self._front = 0                    # which of the two output textures shows the last completed image
        self._bands_drawn = None           # (band, bands, multisample, scale) of an image drawn in part
        self.output_extent = (1.0, 1.0)    # the part of the output texture the last render_offscreen drew
        # lazy_mipmaps: new material textures get their mipmaps at the next full-quality render_offscreen
        # (the app's fast frames then stay short), not on upload.
        self.lazy_mipmaps = False
        self._mipmaps_pending: list = []
        self._periodic_sources: dict[int, tuple] = {}   # id(texture) → (its texels, sRGB) until its mipmaps are built
        self._mipmap_variants_left = [(f, size) for f in (SRGB8_ALPHA8, None) for size in MIPMAP_VARIANT_SIZES]
        self.resize(width, height)

    # ---- resources ---------------------------------------------------------------------------------

    def resize(self, width: int, height: int) -> None:
        """(Re)create the offscreen targets: multisampled colour + depth resolved into an output texture, and
        a single-sample depth buffer for drawing straight into one (render_offscreen(multisample=False)). Two
        output textures take turns: an image drawn in bands over several calls goes into the one not shown."""
        width, height = max(1, int(width)), max(1, int(height))
        if self._offscreen and self.size == (width, height):
            return
        self._release_paired()
        if self._offscreen:
            self._offscreen.release()
        self._offscreen = _Offscreen.make(self.ctx, width, height, self.samples, self.output_dtype)
        self._front = 0
        self._bands_drawn = None
        self.size = (width, height)

    def _release_paired(self) -> None:
        for fbo in self._paired.values():
            for target in fbo.color_attachments:
                target.release()
            fbo.release()
        self._paired = {}

    @property
    def output_texture(self):
        """The image of the last completed render_offscreen(), for the app to show or blit."""
        return self._offscreen.outputs[self._front].texture

    def _program(self, name: str, **defines):
        """The program for shaders/<name> with these feature defines, built once, texture units set."""
        key = (name, tuple(sorted(defines.items())))
        program = self._programs.get(key)
        if program is None:
            program = load_program(self.ctx, name, {k: str(int(v)) for k, v in defines.items()})
            units = {"u_albedoMap": UNIT_ALBEDO, "u_normalMap": UNIT_NORMAL,
                     "u_sourceEnv": UNIT_SOURCE, "u_specularEnv": UNIT_SPECULAR, "u_brdfLUT": UNIT_LUT,
                     "u_irradianceEnv": UNIT_IRRADIANCE, "u_sheenLUT": UNIT_SHEEN_LUT,
                     **{f"u_printMap{i}": unit for i, unit in enumerate(UNIT_PRINTS)}}
            for uniform, unit in units.items():
                if uniform in program:
                    program[uniform] = unit
            self._programs[key] = program
        return program

    def _pbr_vao(self, program):
        """The garment's vertex array for one PBR program variant (moderngl binds a VAO to a program)."""
        vao = self._program_vaos.get(program.glo)
        if vao is None:
            # A variant may compile an attribute out (the albedo debug view needs no tangents): skip its bytes.
            layout = (("in_position", 3), ("in_normal", 3), ("in_uv", 2), ("in_tangent", 4))
            fmt = " ".join(f"{n}f" if name in program else f"{n * 4}x" for name, n in layout)
            names = [name for name, _ in layout if name in program]
            vao = self.ctx.vertex_array(program, [(self._vbo, fmt, *names)], index_buffer=self._ibo,
                                        index_element_size=4)
            self._program_vaos[program.glo] = vao
        return vao

    def _release_vaos(self) -> None:
        for vao in self._program_vaos.values():
            vao.release()
        self._program_vaos.clear()

    def _texture(self, pixels: np.ndarray, srgb: bool, mipmaps: bool = True, repeat: bool = True):
        """uint8 texture from float [0, 1] pixels, downsampled when larger than the GPU should hold."""
        h, w, c = pixels.shape
        if max(h, w) > self.max_texture_size:
            s = self.max_texture_size / max(h, w)
            pixels = cv2.resize(pixels, (max(1, round(w * s)), max(1, round(h * s))), interpolation=cv2.INTER_AREA)
            if pixels.ndim == 2:
                pixels = pixels[:, :, None]
            h, w = pixels.shape[:2]
        if c == 3:  # RGB8 rows are not 4-byte aligned in general: pad to RGBA, the GPU wants it anyway
            pixels = np.concatenate([pixels, np.ones((h, w, 1), pixels.dtype)], axis=2)
        data = np.round(np.clip(pixels, 0, 1) * 255).astype(np.uint8)[::-1]   # bottom row first: v up
        tex = self.ctx.texture((w, h), 4, np.ascontiguousarray(data).tobytes(),
                               internal_format=SRGB8_ALPHA8 if srgb else None)
        tex.repeat_x = tex.repeat_y = repeat
        if mipmaps and repeat and max(w, h) <= periodic_mipmaps.MAX_SIDE:
            self._periodic_sources[id(tex)] = (data, srgb)     # a tile: its mipmaps filtered on the torus
        if mipmaps and self.lazy_mipmaps:
            self._mipmaps_pending.append(tex)       # bilinear until the next full-quality frame
        elif mipmaps:
            self._build_mipmaps(tex)
        self.texture_uploads += 1
        return tex

    def prepare_mipmaps(self, count: int | None = None) -> bool:
        """Build the mipmaps of tiny textures: each format the fabric maps use, with sides a power of two or
        not. llvmpipe compiles its mipmap generation once per such variant, on first use (0.07-0.15 s each),
        which would otherwise land in the first full-quality frame that shows a new material (lazy_mipmaps).
        count: at most this many variants now (None: all). Returns whether any are left."""
        while self._mipmap_variants_left and (count is None or count > 0):
            internal_format, size = self._mipmap_variants_left.pop()
            tex = self.ctx.texture(size, 4, bytes(4 * size[0] * size[1]), internal_format=internal_format)
            tex.build_mipmaps()
            tex.release()
            count = None if count is None else count - 1
        return bool(self._mipmap_variants_left)

    def _build_mipmaps(self, tex) -> None:
        tex.build_mipmaps()
        source = self._periodic_sources.pop(id(tex), None)
        if source is not None:
            for k, level in enumerate(periodic_mipmaps.mip_levels(*source), start=1):
                tex.write(np.ascontiguousarray(level).tobytes(), level=k)
        tex.filter = (self.ctx.LINEAR_MIPMAP_LINEAR, self.ctx.LINEAR)
        tex.anisotropy = min(self.anisotropy, self.ctx.max_anisotropy)

    def _filter_materials(self, fast: bool) -> None:
        """Trilinear sampling of the mipmapped fabric maps, or in a fast frame (no MSAA: the view moving)
        bilinear from the nearest level, about a tenth of such a frame's shading on software GL. The garment's
        reads of the prefiltered environment follow (render). Maps whose mipmaps wait (lazy_mipmaps) stay
        bilinear."""
        wanted = (self.ctx.LINEAR_MIPMAP_NEAREST if fast else self.ctx.LINEAR_MIPMAP_LINEAR, self.ctx.LINEAR)
        self._fast_frame = fast
        for look in self.looks:
            self._textures_for(look.material)          # a material new in this frame is uploaded first
        waiting = {id(t) for t in self._mipmaps_pending}
        for textures in self._material_textures.values():
            for tex in (textures.albedo_roughness, textures.normal_metallic):
                if id(tex) not in waiting and tex.filter != wanted:
                    tex.filter = wanted

    def build_pending_mipmaps(self) -> None:
        """The mipmaps lazy_mipmaps put off (of textures not released since)."""
        for tex in self._mipmaps_pending:
            if type(tex.mglo).__name__ != "InvalidObject":
                self._build_mipmaps(tex)
            else:
                self._periodic_sources.pop(id(tex), None)
        self._mipmaps_pending.clear()

    def _textures_for(self, material: Material) -> _MaterialTextures:
        """Two textures per material: sRGB albedo with roughness in its (linear) alpha, and the normal map with
        metallic in its alpha. Each fabric sample is then two texture fetches, not three: on software GL a
        fetch is about a tenth of a garment pixel's shading."""
        cached = self._material_textures.get(material.uid)
        if cached is not None:
            return cached
        normal_px = material.normal if material.normal is not None else np.array([[[0.5, 0.5, 1.0]]], np.float32)
        albedo = self._texture(_with_alpha(material.albedo, material.roughness), srgb=True)
        normal = self._texture(_with_alpha(normal_px, material.metallic), srgb=False)
        textures = _MaterialTextures(albedo, normal)
        self._material_textures[material.uid] = textures
        return textures

    def _texture_for_print(self, decal: PrintDecal):
        tex = self._print_textures.get(decal.uid)
        if tex is None:
            tex = self._texture(decal.rgba, srgb=True, repeat=False)
            self._print_textures[decal.uid] = tex
        return tex

    def forget_unused_textures(self) -> None:
        """Free the GPU copies of materials and prints no panel shows any more."""
        used = {look.material.uid for look in self.looks}
        for uid in list(self._material_textures):
            if uid not in used:
                self._material_textures.pop(uid).release()
        used_prints = {d.uid for look in self.looks for d in look.prints}
        for uid in list(self._print_textures):
            if uid not in used_prints:
                self._print_textures.pop(uid).release()

    # ---- scene -------------------------------------------------------------------------------------

    def set_garment(self, garment: Garment, default_look: PanelLook | None = None) -> None:
        if len(garment.faces) == 0:
            raise ValueError(f"garment '{garment.name}' has no triangles")
        self._release_vaos()
        for obj in (self._unlit_vao, self._gbuffer_vao, self._vbo, self._ibo):
            if obj is not None:
                obj.release()
        interleaved = np.concatenate([garment.positions, garment.normals, garment.uvs, garment.tangents],
                                     axis=1).astype(np.float32)
        self._vbo = self.ctx.buffer(interleaved.tobytes())
        self._ibo = self.ctx.buffer(garment.faces.astype(np.uint32).tobytes())
        unlit_attrs = [(self._vbo, "3f 3x4 2f 4x4", "in_position", "in_uv")]
        self._unlit_vao = self.ctx.vertex_array(self.unlit, unlit_attrs, index_buffer=self._ibo,
                                                index_element_size=4)
        self._gbuffer_vao = self.ctx.vertex_array(
            self.gbuffer, [(self._vbo, "3f 3f 2f 4x4", "in_position", "in_normal", "in_uv")],
            index_buffer=self._ibo, index_element_size=4)
        self.garment = garment
        self._panel_centroids = np.array([
            garment.positions[garment.faces[p.face_start:p.face_start + p.face_count].ravel()].mean(axis=0)
            if p.face_count else np.zeros(3) for p in garment.panels], float).reshape(-1, 3)
        look = default_look or PanelLook(Material.solid("default grey"))
        self.looks = [PanelLook(look.material, look.tiling, list(look.prints)) for _ in garment.panels]

    def set_look(self, panel: int | str, look: PanelLook) -> None:
        index = self.garment.panel_index(panel) if isinstance(panel, str) else int(panel)
        if len(look.prints) > PanelLook.MAX_PRINTS:
            raise ValueError(f"a panel holds at most {PanelLook.MAX_PRINTS} prints, got {len(look.prints)}")
        self.looks[index] = look

    def set_look_all(self, look: PanelLook) -> None:
        for i in range(len(self.looks)):
            self.set_look(i, PanelLook(look.material, look.tiling, list(look.prints)))

    def set_environment(self, env: Environment) -> None:
        self.ibl.set_environment(env)

    def use_lighting(self, ibl: ImageBasedLighting) -> None:
        """Switch to an environment prefiltered earlier (the data builder keeps one per HDRI: no refilter)."""
        self.ibl = ibl

    # ---- drawing -----------------------------------------------------------------------------------

    def render(self, fbo, camera: Camera, settings: RenderSettings, viewport: tuple[int, int, int, int] | None = None,
               unlit: bool = False, paired_view: int | None = None) -> None:
        """Draw background and garment into fbo (a window's screen or any framebuffer). paired_view: a view of
        PAIRED_VIEWS in place of settings.debug_view, for an fbo with its two colour targets."""
        ctx = self.ctx
        fbo.use()
        if viewport is not None:
            fbo.viewport = viewport
        vx, vy, vw, vh = fbo.viewport
        aspect = vw / max(vh, 1)
        view_projection = camera.view_projection(aspect)
        ctx.disable(ctx.BLEND | ctx.CULL_FACE)

        # 1. Background: a solid colour is a clear (its display-transformed value, found once); an
        # environment is a full-screen pass with no depth.
        ctx.disable(ctx.DEPTH_TEST)
        display = {"TONE_MAPPER": TONE_MAPPERS[settings.tone_mapper], "ENCODE_SRGB": settings.encode_srgb}
        if settings.background == "color":
            colour = self._solid_background(settings, display)
            fbo.use()
            fbo.clear(*colour, 1.0, depth=1.0)
        else:
            fbo.clear(0.0, 0.0, 0.0, 1.0, depth=1.0)
            b = self._program("background.glsl", BACKGROUND_MODE=BACKGROUNDS[settings.background], **display)
            self.ibl.source.use(location=UNIT_SOURCE)
            self.ibl.bind(b, UNIT_SPECULAR, UNIT_LUT, settings.env_rotation_deg, 2.0 ** settings.env_exposure)
            _set(b, "u_inverseViewProjection", np.linalg.inv(view_projection).T.astype(np.float32).tobytes())
            _set(b, "u_backgroundBlur", float(np.clip(settings.background_blur, 0.0, 1.0)))
            _set(b, "u_exposure", float(settings.exposure))
            _set(b, "u_whiteBalance", tuple(float(g) for g in settings.white_balance))
            self._background_vao(b).render(vertices=3)

        if self.garment is None:
            return
        # 2. Garment, one draw per panel (each panel has its own maps, tiling and prints).
        ctx.enable(ctx.DEPTH_TEST)
        if unlit:
            self.unlit["u_viewProjection"].write(view_projection.T.astype(np.float32).tobytes())
            self._textures_for(self.looks[0].material).albedo_roughness.use(location=UNIT_ALBEDO)
            self._unlit_vao.render()
            return
        light = settings.light
        features = dict(display, LIGHT_TYPE=LIGHT_KINDS[light.kind], USE_IBL=settings.ibl,
                        MULTIPLE_SCATTERING=settings.multiple_scattering,
                        DEBUG_VIEW=DEBUG_VIEWS[settings.debug_view] if paired_view is None else paired_view)
        if self._fast_frame:
            self._fast_env_sampler.use(location=UNIT_SPECULAR)
        try:
            self._draw_panels(camera, view_projection, settings, features)
        finally:
            self._fast_env_sampler.clear(location=UNIT_SPECULAR)

    def _draw_panels(self, camera: Camera, view_projection: np.ndarray, settings: RenderSettings,
                     features: dict) -> None:
        prepared: set[int] = set()
        # Nearest panel first: the depth test then rejects the hidden fragments (the back panel behind the
        # front) before the PBR shader runs.
        for i in self._front_to_back(camera):
            panel, look = self.garment.panels[i], self.looks[i]
            p = self._program("pbr.glsl", PRINT_COUNT=min(len(look.prints), PanelLook.MAX_PRINTS),
                              USE_SHEEN=look.material.has_sheen, HIGHLIGHT=i == settings.highlight_panel,
                              **features)
            if p.glo not in prepared:
                self._frame_uniforms(p, camera, view_projection, settings)
                prepared.add(p.glo)
            self._panel_uniforms(p, panel, look)
            self._pbr_vao(p).render(first=panel.face_start * 3, vertices=panel.face_count * 3)

    def _solid_background(self, settings: RenderSettings, display: dict) -> tuple[float, float, float]:
        """A solid background's colour after the display transform, from the background shader drawn into
        one float pixel: clearing with it costs nothing per pixel, where a full-screen pass shades every
        pixel (on software GL about a sixth of a garment crop's time) to the same value."""
        colour = tuple(float(c) for c in settings.background_color)
        key = (colour, float(settings.exposure), tuple(float(g) for g in settings.white_balance),
               tuple(sorted(display.items())))
        cached = self._solid_backgrounds.get(key)
        if cached is not None:
            return cached
        b = self._program("background.glsl", BACKGROUND_MODE=BACKGROUNDS["color"], **display)
        _set(b, "u_backgroundColor", colour)
        _set(b, "u_exposure", float(settings.exposure))
        _set(b, "u_whiteBalance", tuple(float(g) for g in settings.white_balance))
        target = self.ctx.texture((1, 1), 4, dtype="f4")
        fbo = self.ctx.framebuffer(color_attachments=[target])
        try:
            fbo.use()
            fbo.viewport = (0, 0, 1, 1)
            self._background_vao(b).render(vertices=3)
            value = np.frombuffer(fbo.read(components=4, dtype="f4"), np.float32)[:3]
        finally:
            fbo.release()
            target.release()
        if len(self._solid_backgrounds) > 64:
            self._solid_backgrounds.clear()
        cached = self._solid_backgrounds[key] = tuple(float(v) for v in value)
        return cached

    def _background_vao(self, program):
        vao = self._program_vaos.get(program.glo)
        if vao is None:
            vao = self._program_vaos[program.glo] = self.ctx.vertex_array(program, [])
        return vao

    def _frame_uniforms(self, p, camera: Camera, view_projection: np.ndarray, settings: RenderSettings) -> None:
        _set(p, "u_viewProjection", view_projection.T.astype(np.float32).tobytes())
        _set(p, "u_cameraPosition", tuple(float(c) for c in camera.position))
        _set(p, "u_orthographic", bool(camera.orthographic))
        _set(p, "u_cameraForward", tuple(float(c) for c in camera.forward))
        self.ibl.bind(p, UNIT_SPECULAR, UNIT_LUT, settings.env_rotation_deg, 2.0 ** settings.env_exposure,
                      irradiance_unit=UNIT_IRRADIANCE, sheen_unit=UNIT_SHEEN_LUT)
        light = settings.light
        d = np.asarray(light.direction, float)
        _set(p, "u_lightDirection", tuple(float(c) for c in d / max(np.linalg.norm(d), 1e-9)))
        _set(p, "u_lightPosition", tuple(float(c) for c in light.position))
        _set(p, "u_lightColor", tuple(float(c) * float(light.intensity) for c in light.color))
        _set(p, "u_exposure", float(settings.exposure))
        _set(p, "u_whiteBalance", tuple(float(g) for g in settings.white_balance))

    def _front_to_back(self, camera: Camera) -> list[int]:
        if camera.orthographic:
            depth = self._panel_centroids @ np.asarray(camera.forward, float)
        else:
            depth = np.linalg.norm(self._panel_centroids - np.asarray(camera.position, float), axis=1)
        return [int(i) for i in np.argsort(depth, kind="stable")]

    def _panel_uniforms(self, p, panel, look: PanelLook) -> None:
        m = look.material
        tex = self._textures_for(m)
        tex.albedo_roughness.use(location=UNIT_ALBEDO)
        tex.normal_metallic.use(location=UNIT_NORMAL)
        t = look.tiling
        a = tile_angle(panel, t)
        for name, value in (("u_albedoFactor", (1.0, 1.0, 1.0)), ("u_roughnessFactor", float(m.roughness_factor)),
                            ("u_metallicFactor", float(m.metallic_factor)), ("u_normalScale", float(m.normal_scale)),
                            ("u_sheenColor", tuple(float(c) for c in m.sheen_color)),
                            ("u_sheenRoughness", float(m.sheen_roughness)),
                            ("u_normalDirectX", m.normal_convention == "directx"),
                            ("u_panelOriginUV", (float(panel.uv_min[0]), float(panel.uv_min[1]))),
                            ("u_cmPerUV", float(panel.cm_per_uv)),
                            ("u_tileSizeCm", (float(t.tile_width_cm), float(t.tile_height_cm))),
                            ("u_tileRotation", (float(np.cos(a)), float(np.sin(a)))),
                            ("u_tileOffsetCm", (float(t.offset_cm[0]), float(t.offset_cm[1])))):
            _set(p, name, value)
        count = min(len(look.prints), PanelLook.MAX_PRINTS)
        if count == 0:
            return
        centers, sizes, rotations, opacity, rough, metal = [], [], [], [], [], []
        for i, d in enumerate(look.prints[:count]):
            self._texture_for_print(d).use(location=UNIT_PRINTS[i])
            a = print_angle(panel, d)
            centers += [float(d.center_cm[0]), float(d.center_cm[1])]
            sizes += [float(d.size_cm[0]), float(d.size_cm[1])]
            rotations += [float(np.cos(a)), float(np.sin(a))]
            opacity.append(float(np.clip(d.opacity, 0, 1)))
            rough.append(float(d.roughness))
            metal.append(float(d.metallic))
        for name, values in (("u_printCenterCm", centers), ("u_printSizeCm", sizes),
                             ("u_printRotation", rotations), ("u_printOpacity", opacity),
                             ("u_printRoughness", rough), ("u_printMetallic", metal)):
            if name in p:
                # Arrays are declared [4]; a variant with fewer prints may keep fewer active elements.
                size = p[name].array_length
                data = np.zeros(size * (len(values) // count), np.float32)
                data[:len(values)] = np.asarray(values, np.float32)[:data.size]
                p[name].write(data.tobytes())

    def render_gbuffer(self, camera: Camera, width: int, height: int, aspect: float | None = None,
                       with_uv: bool = False) -> "GeometryBuffer":
        """Per-pixel world position, camera-facing normal, |cos| to the view and panel index (-1 = no
        garment), row 0 at the top; with_uv adds the garment UV. Not multisampled: every value belongs to one
        surface. aspect overrides width/height (a 1x1 pick through camera.subwindow keeps the view's aspect)."""
        ctx = self.ctx
        size = (max(1, int(width)), max(1, int(height)))
        key = (size, bool(with_uv))
        kept = self._gbuffer_targets.pop(key, None)
        if kept is None:
            if len(self._gbuffer_targets) >= GBUFFER_TARGETS_KEPT:
                for obj in self._gbuffer_targets.pop(next(iter(self._gbuffer_targets))):
                    obj.release()
            targets = [ctx.texture(size, 4, dtype="f4") for _ in range(3 if with_uv else 2)]
            depth = ctx.depth_renderbuffer(size)
            fbo = ctx.framebuffer(color_attachments=targets, depth_attachment=depth)
            kept = (*targets, depth, fbo)
        self._gbuffer_targets[key] = kept              # most recently used last
        targets, fbo = kept[:-2], kept[-1]
        fbo.use()
        fbo.viewport = (0, 0, *size)
        fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        ctx.disable(ctx.BLEND | ctx.CULL_FACE)
        ctx.enable(ctx.DEPTH_TEST)
        g = self.gbuffer
        w, h = size
        if self.garment is not None:
            g["u_viewProjection"].write(camera.view_projection(aspect or w / h).T.astype(np.float32).tobytes())
            g["u_cameraPosition"] = tuple(float(c) for c in camera.position)
            g["u_orthographic"] = bool(camera.orthographic)
            g["u_cameraForward"] = tuple(float(c) for c in camera.forward)
            for index, panel in enumerate(self.garment.panels):
                g["u_panelIndex"] = float(index)
                self._gbuffer_vao.render(first=panel.face_start * 3, vertices=panel.face_count * 3)
        pos, nrm, *rest = [np.frombuffer(t.read(), np.float32).reshape(h, w, 4)[::-1] for t in targets]
        return GeometryBuffer(position=np.ascontiguousarray(pos[:, :, :3]),
                              normal=np.ascontiguousarray(nrm[:, :, :3]),
                              facing=np.ascontiguousarray(nrm[:, :, 3]),
                              panel=np.round(pos[:, :, 3]).astype(np.int32) - 1,
                              uv=np.ascontiguousarray(rest[0][:, :, :2]) if rest else None)

    def pick(self, camera: Camera, x: float, y: float, width: int, height: int):
        """What is under pixel (x, y) of a width x height view (top-left origin): (panel index or -1,
        world position, UV), from a 1x1 geometry buffer through a camera subwindow (no full-size render)."""
        nx, ny = (x + 0.5) / width * 2 - 1, 1 - (y + 0.5) / height * 2
        dx, dy = 1.0 / width, 1.0 / height
        g = self.render_gbuffer(camera.subwindow(nx - dx, ny - dy, nx + dx, ny + dy), 1, 1,
                                aspect=width / max(height, 1), with_uv=True)
        return int(g.panel[0, 0]), g.position[0, 0].copy(), g.uv[0, 0].copy()

    def render_offscreen(self, camera: Camera, settings: RenderSettings, unlit: bool = False,
                         multisample: bool = True, scale: float = 1.0, band: tuple[int, int] = (0, 1)):
        """Render into the output texture. multisample=False draws it directly with no MSAA: what a viewport
        shows while the camera moves on software GL (MSAA doubles the PBR shading cost there). With it, a
        scale below 1 draws only the lower-left scale x scale part of the texture, at that resolution
        (output_extent says how much; the viewport stretches it over its area while the view moves).

        band=(k, n) draws only the k-th of n horizontal bands of the image (top first), so that an image
        can be spread over several frames; output_texture keeps the previous image until band n - 1 is
        drawn. The bands of one image need the same camera, settings and options. A band drawn out of turn
        (another image drawn in between) first draws the bands before it. Returns output_texture."""
        k, n = int(band[0]), int(band[1])
        if not 0 <= k < n:
            raise ValueError(f"band {k} of {n} does not exist")
        kind = (n, bool(multisample), float(scale))
        if k > 0 and self._bands_drawn != (k - 1, *kind):
            for earlier in range(k):
                self._draw_band(camera, settings, unlit, earlier, *kind)
        self._draw_band(camera, settings, unlit, k, *kind)
        return self.output_texture

    def _draw_band(self, camera: Camera, settings: RenderSettings, unlit: bool, k: int, n: int,
                   multisample: bool, scale: float) -> None:
        off = self._offscreen
        back = off.outputs[1 - self._front]
        w, h = self.size
        if multisample and k == 0:
            self.build_pending_mipmaps()
        self._filter_materials(fast=not multisample)
        if multisample and self.samples > 0:
            target, (sw, sh) = off.fbo_ms, (w, h)
        elif multisample:
            target, (sw, sh) = back.fbo_direct, (w, h)
        else:
            target = back.fbo_direct
            sw, sh = (max(1, round(w * scale)), max(1, round(h * scale))) if scale < 1 else (w, h)
        # Top first: llvmpipe's multisampled drawing under a scissor also changes the row below the box,
        # which the next band then draws over.
        y0, y1 = round((n - k - 1) * sh / n), round((n - k) * sh / n)
        target.scissor = (0, y0, sw, y1 - y0) if n > 1 else None
        try:
            self.render(target, camera, settings, viewport=(0, 0, sw, sh), unlit=unlit)
        finally:
            target.scissor = None
        if k < n - 1:
            self._bands_drawn = (k, n, multisample, scale)
            return
        self._bands_drawn = None
        if target is off.fbo_ms:
            self.ctx.copy_framebuffer(back.fbo_resolved, off.fbo_ms)
        self._front = 1 - self._front
        self.output_extent = (sw / w, sh / h)

    def render_image(self, camera: Camera, settings: RenderSettings) -> np.ndarray:
        """Render offscreen and read back: float32 HxWx3, row 0 at the top. Values are whatever the display
        transform produced: linear radiance with tone_mapper='none' and encode_srgb=False, else sRGB. The image
        shown before (output_texture) stays shown."""
        with self._probe(camera, settings) as output:
            w, h = self.size
            data = np.frombuffer(output.fbo_resolved.read(components=4, dtype="f4"), np.float32).reshape(h, w, 4)
        return np.ascontiguousarray(data[::-1, :, :3])

    def render_image_u8(self, camera: Camera, settings: RenderSettings) -> np.ndarray:
        """Render offscreen and read back display-referred 8-bit RGB (HxWx3 uint8, row 0 at the top): a quarter
        of the float readback, and no conversion (the data builder's PNGs). Needs output_dtype='f1'."""
        if self.output_dtype != "f1":
            raise ValueError("render_image_u8 needs a renderer made with output_dtype='f1'")
        with self._probe(camera, settings) as output:
            w, h = self.size
            data = np.frombuffer(output.fbo_resolved.read(components=3, alignment=1), np.uint8).reshape(h, w, 3)
        return np.ascontiguousarray(data[::-1])

    def render_passes_u8(self, camera: Camera, settings: RenderSettings, views) -> dict[str, np.ndarray]:
        """Views of one image ('lit' or a debug view) as render_image_u8 gives each (HxWx3 uint8, row 0 at the
        top), by name. A set of PAIRED_VIEWS is drawn once into as many targets: the garment is rasterised and
        its maps fetched once for all (the data builder's crop with its albedo and tile-coordinate passes). Not
        multisampled, as the data builder's renderer is not (samples=0); otherwise each view is drawn alone."""
        views = tuple(views)
        code, order = next(((c, o) for c, o in PAIRED_VIEWS.items() if sorted(o) == sorted(views)), (None, None))
        if code is None or self.samples > 0:
            return {v: self.render_image_u8(camera, replace(settings, debug_view=v)) for v in views}
        if self.output_dtype != "f1":
            raise ValueError("render_passes_u8 needs a renderer made with output_dtype='f1'")
        w, h = self.size
        fbo = self._paired.get(len(order))
        if fbo is None:
            targets = [self.ctx.texture((w, h), 4, dtype="f1") for _ in order]
            fbo = self.ctx.framebuffer(color_attachments=targets, depth_attachment=self._offscreen.depth_direct)
            self._paired[len(order)] = fbo
        self.build_pending_mipmaps()
        self._filter_materials(fast=False)
        self.render(fbo, camera, replace(settings, debug_view="lit"), viewport=(0, 0, w, h), paired_view=code)
        out = {}
        for k, name in enumerate(order):
            data = np.frombuffer(fbo.read(components=3, alignment=1, attachment=k), np.uint8).reshape(h, w, 3)
            out[name] = np.ascontiguousarray(data[::-1])
        return {v: out[v] for v in views}

    @contextmanager
    def _probe(self, camera: Camera, settings: RenderSettings):
        """Draw a whole image into the output texture not shown and yield it. output_texture and output_extent
        stay as they were (the app's view keeps its image); an image being drawn in bands draws its earlier
        bands again with its next one."""
        shown, extent = self._front, self.output_extent
        self._draw_band(camera, settings, False, 0, 1, True, 1.0)
        try:
            yield self._offscreen.outputs[self._front]
        finally:
            self._front, self.output_extent = shown, extent

    def release(self) -> None:
        for t in self._material_textures.values() if self._owns_material_textures else ():
            t.release()
        for tex in self._print_textures.values():
            tex.release()
        if self._owns_material_textures:
            self._material_textures.clear()
        self._print_textures.clear()
        self._release_vaos()
        for program in self._programs.values():
            program.release()
        self._programs.clear()
        self._release_paired()
        if self._offscreen is not None:
            self._offscreen.release()
            self._offscreen = None
        for obj in (self._unlit_vao, self._gbuffer_vao, self._vbo, self._ibo, self._fast_env_sampler,
                    *(obj for kept in self._gbuffer_targets.values() for obj in kept)):
            if obj is not None:
                obj.release()


def _with_alpha(rgb: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """HxWx3 and HxW maps as one HxWx4 array at the larger of their sizes (a constant map is broadcast, a
    smaller one resampled bilinearly)."""
    (h, w), (ah, aw) = rgb.shape[:2], alpha.shape[:2]
    if (h, w) != (ah, aw):
        if ah * aw > h * w:
            h, w = ah, aw
            rgb = np.broadcast_to(rgb, (h, w, 3)) if rgb.shape[:2] == (1, 1) else \
                cv2.resize(rgb, (w, h), interpolation=cv2.INTER_LINEAR)
        else:
            alpha = np.broadcast_to(alpha, (h, w)) if alpha.shape == (1, 1) else \
                cv2.resize(alpha, (w, h), interpolation=cv2.INTER_LINEAR)
    return np.concatenate([rgb, alpha[:, :, None]], axis=2).astype(np.float32, copy=False)


def to_uint8(image: np.ndarray) -> np.ndarray:
    return np.round(np.clip(image, 0.0, 1.0) * 255).astype(np.uint8)
