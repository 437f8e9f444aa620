"""OpenGL contexts. Headless rendering (tests, CLI, data synthesis) goes through EGL with no display; the app
wraps the context its glfw window made current. Never create both kinds in one process: an EGL standalone
context followed by a GLX window kills the process on Mesa (glfw can make its window through EGL instead)."""

from __future__ import annotations

MIN_GL_VERSION = 330


class RendererError(RuntimeError):
    """The renderer cannot run here; the message says what to install or change."""


def create_headless_context(require: int = MIN_GL_VERSION):
    import moderngl

    try:
        ctx = moderngl.create_standalone_context(backend="egl", require=require)
    except Exception as exc:
        raise RendererError(
            "could not create an offscreen OpenGL context through EGL "
            f"({exc}). On Debian/Ubuntu install libegl1 and libgl1-mesa-dri (Mesa's llvmpipe renders on the CPU).")
    return ctx


def context_from_current_window(require: int = MIN_GL_VERSION):
    """Wrap the GL context a window toolkit (glfw) has made current on this thread."""
    import moderngl

    try:
        return moderngl.create_context(require=require)
    except Exception as exc:
        raise RendererError(f"the window's OpenGL context is unusable: {exc} (OpenGL 3.3 core is required)")


def describe(ctx) -> str:
    info = ctx.info
    return f"{info.get('GL_RENDERER', '?')} (OpenGL {ctx.version_code / 100:.1f})"
