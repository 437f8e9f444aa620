"""GPU side of image-based lighting: the source environment with its mip chain, the GGX-prefiltered
specular chain (equirectangular, one roughness per mip), the split-sum BRDF LUT and the sheen lobe's albedo LUT. Irradiance is
a cosine-convolved equirect map (SH9, computed on the CPU in renderer/environment.py, rang around small
bright lights, so it serves only CPU-side reasoning and tests)."""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from .environment import Environment
from .shader_library import load_program, set_uniform

BRDF_LUT_SIZE = 128
BRDF_LUT_SAMPLES = 512
SHEEN_LUT_SIZE = 32


@dataclass(frozen=True)
class PrefilterConfig:
    levels: int = 6              # perceptual roughness 0, 0.2, ..., 1.0
    base_width: int = 512        # level 0 width; each level halves
    samples: int = 64            # GGX samples per texel (filtered importance sampling keeps 64 clean)
    irradiance_width: int = 64   # E(n)/pi varies slowly: 64x32 holds it
    irradiance_samples: int = 1024


@functools.lru_cache(maxsize=1)
def _sheen_table() -> np.ndarray:
    """The sheen lobe's directional albedo, computed once per process (a quarter second)."""
    from .brdf import sheen_albedo_lut
    return sheen_albedo_lut(SHEEN_LUT_SIZE)


class ImageBasedLighting:
    """One environment's prefiltered maps, with the lookup tables and programs they need. Instances made
    with `shared_with` reuse that one's BRDF and sheen tables and programs (the data builder keeps one per
    HDRI: the tables are the same for all, and each costs a draw of 128x128x512 samples); the instance
    that made them releases them."""

    def __init__(self, ctx, config: PrefilterConfig = PrefilterConfig(),
                 shared_with: "ImageBasedLighting | None" = None):
        self.ctx = ctx
        self.config = config
        self._owns_shared = shared_with is None
        if shared_with is None:
            self._prefilter = load_program(ctx, "prefilter_ggx.glsl")
            self._lut_program = load_program(ctx, "brdf_lut.glsl")
            self._irradiance_program = load_program(ctx, "irradiance.glsl")
            self.brdf_lut = self._make_brdf_lut()
            self.sheen_lut = self._make_sheen_lut()
        else:
            self._prefilter, self._lut_program = shared_with._prefilter, shared_with._lut_program
            self._irradiance_program = shared_with._irradiance_program
            self.brdf_lut, self.sheen_lut = shared_with.brdf_lut, shared_with.sheen_lut
        self._prefilter_vao = ctx.vertex_array(self._prefilter, [])
        self._irradiance_vao = ctx.vertex_array(self._irradiance_program, [])
        iw = config.irradiance_width
        self.irradiance = ctx.texture((iw, iw // 2), 4, dtype="f2")
        self.irradiance.repeat_x, self.irradiance.repeat_y = True, False
        self._irradiance_fbo = ctx.framebuffer(color_attachments=[self.irradiance])
        self.source = None
        self.specular = None
        self.environment: Environment | None = None

    def release(self) -> None:
        shared = (self.brdf_lut, self.sheen_lut) if self._owns_shared else ()
        for obj in (self.source, self.specular, self.irradiance, self._irradiance_fbo, *shared,
                    self._prefilter_vao, self._irradiance_vao):
            if obj is not None:
                obj.release()
        self.source = self.specular = None

    @property
    def specular_levels(self) -> int:
        return self.config.levels

    def _make_brdf_lut(self):
        ctx = self.ctx
        lut = ctx.texture((BRDF_LUT_SIZE, BRDF_LUT_SIZE), 2, dtype="f4")
        lut.repeat_x = lut.repeat_y = False
        fbo = ctx.framebuffer(color_attachments=[lut])
        fbo.use()
        fbo.viewport = (0, 0, BRDF_LUT_SIZE, BRDF_LUT_SIZE)
        ctx.disable(ctx.DEPTH_TEST | ctx.BLEND)
        self._lut_program["u_sampleCount"] = BRDF_LUT_SAMPLES
        ctx.vertex_array(self._lut_program, []).render(vertices=3)
        fbo.release()
        return lut

    def _make_sheen_lut(self):
        table = _sheen_table()
        lut = self.ctx.texture(table.shape[::-1], 1, np.ascontiguousarray(table).tobytes(), dtype="f4")
        lut.repeat_x = lut.repeat_y = False
        return lut

    def read_brdf_lut(self) -> np.ndarray:
        """(size, size, 2) float32, row = roughness, column = NoV: for tests against renderer/brdf.py."""
        return np.frombuffer(self.brdf_lut.read(), np.float32).reshape(BRDF_LUT_SIZE, BRDF_LUT_SIZE, 2)

    def set_environment(self, env: Environment) -> None:
        """Upload and prefilter. Reuses textures when the size is unchanged, so swapping is cheap."""
        ctx = self.ctx
        h, w = env.radiance.shape[:2]
        data = np.ascontiguousarray(env.radiance.astype(np.float16))
        if self.source is None or self.source.size != (w, h):
            if self.source is not None:
                self.source.release()
            self.source = ctx.texture((w, h), 3, dtype="f2")
            self.source.repeat_x, self.source.repeat_y = True, False
        # Rows go up top-first; equirect.glsl maps the zenith to t = 1, so flip to bottom-first here.
        self.source.write(np.ascontiguousarray(data[::-1]).tobytes())
        self.source.build_mipmaps()
        self.source.filter = (ctx.LINEAR_MIPMAP_LINEAR, ctx.LINEAR)

        base_w = max(16, min(self.config.base_width, w))
        base_h = max(8, base_w // 2)
        if self.specular is None or self.specular.size != (base_w, base_h):
            if self.specular is not None:
                self.specular.release()
            self.specular = ctx.texture((base_w, base_h), 4, dtype="f2")
            self.specular.repeat_x, self.specular.repeat_y = True, False
            self.specular.build_mipmaps(0, self.config.levels - 1)
            self.specular.filter = (ctx.LINEAR_MIPMAP_LINEAR, ctx.LINEAR)
        self._prefilter_levels(base_w, base_h, w, h)
        self._convolve_irradiance(w, h)
        self.environment = env

    def _convolve_irradiance(self, src_w, src_h):
        self.source.use(location=0)
        prog = self._irradiance_program
        prog["u_sourceEnv"] = 0
        prog["u_sourceSize"] = (float(src_w), float(src_h))
        prog["u_sampleCount"] = self.config.irradiance_samples
        self._irradiance_fbo.use()
        self._irradiance_fbo.viewport = (0, 0, *self.irradiance.size)
        self._irradiance_vao.render(vertices=3)

    def _prefilter_levels(self, base_w, base_h, src_w, src_h):
        ctx = self.ctx
        ctx.disable(ctx.DEPTH_TEST | ctx.BLEND)
        self.source.use(location=0)
        prog = self._prefilter
        prog["u_sourceEnv"] = 0
        prog["u_sourceSize"] = (float(src_w), float(src_h))
        prog["u_sampleCount"] = self.config.samples
        for level in range(self.config.levels):
            lw, lh = max(1, base_w >> level), max(1, base_h >> level)
            target = ctx.texture((lw, lh), 4, dtype="f2")
            fbo = ctx.framebuffer(color_attachments=[target])
            fbo.use()
            fbo.viewport = (0, 0, lw, lh)
            prog["u_perceptualRoughness"] = level / (self.config.levels - 1)
            self._prefilter_vao.render(vertices=3)
            self.specular.write(fbo.read(components=4, dtype="f2"), level=level)
            fbo.release()
            target.release()

    def bind(self, program, specular_unit: int, lut_unit: int, rotation_deg: float, intensity: float,
             irradiance_unit: int | None = None, sheen_unit: int | None = None) -> None:
        """Set the IBL uniforms of a program that includes ibl.glsl."""
        self.specular.use(location=specular_unit)
        self.brdf_lut.use(location=lut_unit)
        if sheen_unit is not None:
            self.sheen_lut.use(location=sheen_unit)
            set_uniform(program, "u_sheenLUT", sheen_unit)
        if irradiance_unit is not None:
            self.irradiance.use(location=irradiance_unit)
            set_uniform(program, "u_irradianceEnv", irradiance_unit)
        set_uniform(program, "u_specularEnv", specular_unit)
        set_uniform(program, "u_brdfLUT", lut_unit)
        set_uniform(program, "u_specularLevels", float(self.config.levels))
        a = np.radians(rotation_deg)
        set_uniform(program, "u_envRotation", (float(np.cos(a)), float(np.sin(a))))
        set_uniform(program, "u_envIntensity", float(intensity))
