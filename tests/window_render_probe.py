"""Renders the default garment into a real glfw window's framebuffer and prints pixel statistics as JSON.

Run as its own process (tests/test_window_render.py does): an EGL standalone context and a GLX window in one
process kill it on Mesa, and the test session already holds an EGL context.
"""

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import imgui_bundle  # noqa: F401  (must come before glfw: imgui-bundle ships its own GLFW)
import glfw
import numpy as np


def main() -> int:
    if not glfw.init():
        print(json.dumps({"error": "glfw.init failed (no display?)"}))
        return 1
    glfw.window_hint(glfw.CONTEXT_VERSION_MAJOR, 3)
    glfw.window_hint(glfw.CONTEXT_VERSION_MINOR, 3)
    glfw.window_hint(glfw.OPENGL_PROFILE, glfw.OPENGL_CORE_PROFILE)
    glfw.window_hint(glfw.OPENGL_FORWARD_COMPAT, True)
    glfw.window_hint(glfw.SAMPLES, 4)
    glfw.window_hint(glfw.VISIBLE, False)
    window = glfw.create_window(640, 400, "FabricDiffusion probe", None, None)
    if not window:
        print(json.dumps({"error": "could not create a GL 3.3 core window"}))
        return 1
    glfw.make_context_current(window)

    from renderer.assets import DEFAULT_ENVIRONMENT, DEFAULT_GARMENT, DEFAULT_MATERIAL
    from renderer.camera import orbit_camera
    from renderer.context import context_from_current_window, describe
    from renderer.environment import load_environment
    from renderer.garment import load_garment
    from renderer.material import PanelLook, TilingTransform
    from renderer.render_settings import RenderSettings
    from renderer.scene_renderer import GarmentRenderer
    from renderer.texture_set import load_texture_set

    ctx = context_from_current_window()
    renderer = GarmentRenderer(ctx, 64, 64)
    garment = load_garment(DEFAULT_GARMENT)
    renderer.set_garment(garment)
    renderer.set_look_all(PanelLook(load_texture_set(DEFAULT_MATERIAL), TilingTransform(8, 8)))
    renderer.set_environment(load_environment(DEFAULT_ENVIRONMENT))
    w, h = glfw.get_framebuffer_size(window)
    renderer.render(ctx.screen, orbit_camera(*garment.bounds), RenderSettings(background="color"), viewport=(0, 0, w, h))
    pixels = np.frombuffer(ctx.screen.read(viewport=(0, 0, w, h), components=3), np.uint8).reshape(h, w, 3)
    glfw.swap_buffers(window)
    background = pixels[2, 2].astype(int).tolist()
    centre = pixels[h // 2 - 20:h // 2 + 20, w // 2 - 20:w // 2 + 20].reshape(-1, 3)
    print(json.dumps({"device": describe(ctx), "size": [w, h], "background": background,
                      "centre_mean": centre.mean(axis=0).tolist(), "std": float(pixels.std())}))
    renderer.release()
    glfw.destroy_window(window)
    glfw.terminate()
    return 0


if __name__ == "__main__":
    sys.exit(main())
