"""The app's one window: glfw + Dear ImGui (imgui-bundle's C++ glfw and OpenGL 3 backends) + a moderngl
context on the same GL context. Only the main thread calls anything here.

The window's context is made through EGL (glfw's EGL context API) and moderngl loads its functions through
glfw, so the app can live in one process with the headless EGL contexts of the tests and the data builder:
a GLX window after an EGL standalone context kills the process on Mesa.
"""

from __future__ import annotations

import ctypes
import os

import numpy as np
from imgui_bundle import imgui  # before glfw: imgui-bundle points pyglfw at the glfw library it ships

import glfw  # noqa: E402

from renderer.context import MIN_GL_VERSION, RendererError
from renderer.shader_library import load_program


class _GlfwLoader:
    """moderngl's function loader for whatever context glfw made current (EGL or GLX)."""

    def load_opengl_function(self, name: str) -> int:
        return glfw.get_proc_address(name) or 0

    def release(self) -> None:
        pass


class AppWindow:
    def __init__(self, width: int = 1280, height: int = 800, title: str = "FabricDiffusion", visible: bool = True,
                 vsync: bool = False, ini_path: str | None = None):
        import moderngl

        if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
            raise RendererError("no display: the app needs a window (run under Xvfb, e.g. `xvfb-run -a "
                                "fabricdiffusion app`, or use `fabricdiffusion render` headless)")
        if not glfw.init():
            raise RendererError(f"glfw could not start: {glfw.get_error()}")
        glfw.window_hint(glfw.CONTEXT_VERSION_MAJOR, 3)
        glfw.window_hint(glfw.CONTEXT_VERSION_MINOR, 3)
        glfw.window_hint(glfw.OPENGL_PROFILE, glfw.OPENGL_CORE_PROFILE)
        glfw.window_hint(glfw.OPENGL_FORWARD_COMPAT, True)
        glfw.window_hint(glfw.CONTEXT_CREATION_API, glfw.EGL_CONTEXT_API)
        glfw.window_hint(glfw.VISIBLE, bool(visible))
        self.handle = glfw.create_window(int(width), int(height), title, None, None)
        if not self.handle:
            glfw.terminate()
            raise RendererError(f"could not open a {width}x{height} OpenGL 3.3 window: {glfw.get_error()}")
        glfw.make_context_current(self.handle)
        glfw.swap_interval(1 if vsync else 0)
        self.ctx = moderngl.create_context(require=MIN_GL_VERSION, context=_GlfwLoader())

        imgui.create_context()
        io = imgui.get_io()
        io.config_flags |= imgui.ConfigFlags_.docking_enable | imgui.ConfigFlags_.nav_enable_keyboard
        # A single click (without moving) on a numeric field types into it; dragging still changes it,
        # with Alt for fine steps and Shift for coarse ones.
        io.config_drag_click_to_input_text = True
        io.set_ini_filename(ini_path or "")
        imgui.style_colors_dark()
        style = imgui.get_style()
        style.window_rounding = 3.0
        style.frame_rounding = 3.0
        address = ctypes.cast(self.handle, ctypes.c_void_p).value
        imgui.backends.glfw_init_for_opengl(address, True)
        imgui.backends.opengl3_init("#version 330")
        self.dropped_files: list[str] = []
        glfw.set_drop_callback(self.handle, lambda _w, paths: self.dropped_files.extend(paths))
        self._closed = False
        self._underlay_vao = None

    @property
    def should_close(self) -> bool:
        return bool(glfw.window_should_close(self.handle))

    def request_close(self) -> None:
        glfw.set_window_should_close(self.handle, True)

    def cancel_close(self) -> None:
        """Keep the window open after its close button was pressed (the app asks about unsaved changes)."""
        glfw.set_window_should_close(self.handle, False)

    @property
    def framebuffer_size(self) -> tuple[int, int]:
        return glfw.get_framebuffer_size(self.handle)

    def set_title(self, title: str) -> None:
        glfw.set_window_title(self.handle, title)

    def begin_frame(self, wait_s: float = 0.0) -> None:
        """Start a UI frame; wait_s > 0 sleeps until an input event or that many seconds (an idle app then
        leaves the CPU to the models)."""
        if wait_s > 0:
            glfw.wait_events_timeout(wait_s)
        else:
            glfw.poll_events()
        imgui.backends.opengl3_new_frame()
        imgui.backends.glfw_new_frame()
        imgui.new_frame()

    def end_frame(self, capture: bool = False, underlays=()) -> np.ndarray | None:
        """Draw the UI into the window; with capture=True also return the frame (HxWx3 uint8, row 0 on top).
        underlays: app.ui_state.Underlay images drawn opaque under the UI."""
        imgui.render()
        w, h = self.framebuffer_size
        screen = self.ctx.screen
        screen.use()
        screen.viewport = (0, 0, w, h)
        bg = imgui.get_style().color_(imgui.Col_.window_bg)       # what shows between the panes
        self.ctx.clear(bg.x, bg.y, bg.z, 1.0)
        for underlay in underlays:
            self._draw_underlay(underlay)
        screen.viewport = (0, 0, w, h)
        imgui.backends.opengl3_render_draw_data(imgui.get_draw_data())
        pixels = None
        if capture:
            data = screen.read(viewport=(0, 0, w, h), components=3, alignment=1)
            pixels = np.frombuffer(data, np.uint8).reshape(h, w, 3)[::-1].copy()
        glfw.swap_buffers(self.handle)
        return pixels

    def _draw_underlay(self, underlay) -> None:
        """A textured rectangle in the window's framebuffer pixels (rect in window coordinates, y down), with
        no blending."""
        import moderngl

        if self._underlay_vao is None:
            self._underlay_vao = self.ctx.vertex_array(load_program(self.ctx, "underlay.glsl"), [])
        scale = imgui.get_io().display_framebuffer_scale
        _, fb_h = self.framebuffer_size
        x, y, w, h = underlay.rect
        if w <= 0 or h <= 0:
            return
        self.ctx.screen.viewport = (round(x * scale.x), round(fb_h - (y + h) * scale.y),
                                    round(w * scale.x), round(h * scale.y))
        self.ctx.disable(moderngl.BLEND | moderngl.DEPTH_TEST | moderngl.CULL_FACE)
        underlay.texture.use(location=0)
        program = self._underlay_vao.program
        (u0, v0), (u1, v1) = underlay.uv_top_left, underlay.uv_bottom_right
        for name, value in (("u_texture", 0), ("u_uvBottomLeft", (float(u0), float(v1))),
                            ("u_uvTopRight", (float(u1), float(v0)))):
            if name in program:
                program[name] = value
        self._underlay_vao.render(moderngl.TRIANGLES, vertices=3)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self._underlay_vao is not None:
            self._underlay_vao.program.release()
            self._underlay_vao.release()
        imgui.backends.opengl3_shutdown()
        imgui.backends.glfw_shutdown()
        imgui.destroy_context()
        glfw.destroy_window(self.handle)
        glfw.terminate()
