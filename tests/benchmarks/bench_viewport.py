"""Viewport speed, measured against a baseline in the same run (these machines are noisy):

- frames per second at 1280x800 for the default garment under IBL, against a trivial unlit shader drawing
  the same mesh into the same framebuffer (goal: >= 60 fps on llvmpipe, ratio >= 0.5);
- environment swap time for a bundled 1K environment (read + SH9 + upload + GGX prefilter; goal < 0.3 s);
- a tiling change (uniform update) against a full frame.

Offscreen through EGL, with ctx.finish() after each frame so the GPU's work is counted.
Run: make bench  (or PYTHONPATH=. .venv/bin/python tests/benchmarks/bench_viewport.py)
"""

from __future__ import annotations

import argparse
import statistics
import time

from renderer.assets import DEFAULT_GARMENT, DEFAULT_MATERIAL, bundled_environments
from renderer.camera import orbit_camera
from renderer.context import create_headless_context, describe
from renderer.environment import load_environment
from renderer.garment import load_garment
from renderer.material import PanelLook, TilingTransform
from renderer.render_settings import RenderSettings
from renderer.scene_renderer import GarmentRenderer
from renderer.texture_set import load_texture_set


def fps(render, frames: int, ctx) -> float:
    render()
    ctx.finish()
    times = []
    for _ in range(frames):
        t = time.perf_counter()
        render()
        ctx.finish()
        times.append(time.perf_counter() - t)
    return 1.0 / statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--width", type=int, default=1280)
    ap.add_argument("--height", type=int, default=800)
    ap.add_argument("--samples", type=int, default=4, help="MSAA samples of the viewport target")
    args = ap.parse_args()

    ctx = create_headless_context()
    r = GarmentRenderer(ctx, args.width, args.height, samples=args.samples)
    garment = load_garment(DEFAULT_GARMENT)
    look = PanelLook(load_texture_set(DEFAULT_MATERIAL), TilingTransform(8, 8))
    r.set_garment(garment)
    r.set_look_all(look)
    envs = bundled_environments()
    r.set_environment(load_environment(envs[0]))
    cam = orbit_camera(*garment.bounds)
    settings = RenderSettings()
    # A window-like target: what glfw gives the app (RGBA8 + depth, multisampled), not the float
    # measurement target that render_image() uses.
    samples = min(args.samples, ctx.max_samples)
    fbo = ctx.framebuffer(color_attachments=[ctx.renderbuffer((args.width, args.height), 4, samples=samples)],
                          depth_attachment=ctx.depth_renderbuffer((args.width, args.height), samples=samples))
    viewport = (0, 0, args.width, args.height)

    pbr = fps(lambda: r.render(fbo, cam, settings, viewport), args.frames, ctx)
    unlit = fps(lambda: r.render(fbo, cam, settings, viewport, unlit=True), args.frames, ctx)
    # What the app draws while the camera moves: the same frame without MSAA (one multisampled frame follows
    # when the view settles).
    single = ctx.framebuffer(color_attachments=[ctx.renderbuffer((args.width, args.height), 4)],
                             depth_attachment=ctx.depth_renderbuffer((args.width, args.height)))
    pbr_moving = fps(lambda: r.render(single, cam, settings, viewport), args.frames, ctx)
    unlit_moving = fps(lambda: r.render(single, cam, settings, viewport, unlit=True), args.frames, ctx)

    swaps = []
    for env_path in envs * 2:
        t = time.perf_counter()
        r.set_environment(load_environment(env_path))
        ctx.finish()
        swaps.append(time.perf_counter() - t)

    def retile():
        look.tiling = TilingTransform(look.tiling.tile_width_cm * 1.01, 8)
        r.render(fbo, cam, settings, viewport)
    retile_fps = fps(retile, args.frames // 2, ctx)

    print(f"device: {describe(ctx)}; {args.width}x{args.height}, MSAA {samples}x; "
          f"{garment.name}: {len(garment.faces):,} triangles, {len(garment.panels)} panels")
    print()
    print("| measure | value | baseline (same run) | ratio | goal |")
    print("|---|---|---|---|---|")
    print(f"| viewport, PBR + IBL | {pbr:.1f} fps | unlit {unlit:.1f} fps | {pbr / unlit:.2f} | >= 60 fps, ratio >= 0.5 |")
    print(f"| viewport while the camera moves (no MSAA) | {pbr_moving:.1f} fps | unlit {unlit_moving:.1f} fps | "
          f"{pbr_moving / unlit_moving:.2f} | >= 60 fps, ratio >= 0.5 |")
    print(f"| frame with a tiling change | {retile_fps:.1f} fps | PBR {pbr:.1f} fps | {retile_fps / pbr:.2f} | ~1 (uniforms only) |")
    print(f"| environment swap (1K .hdr, {len(swaps)} swaps) | median {statistics.median(swaps) * 1000:.0f} ms, "
          f"max {max(swaps) * 1000:.0f} ms | - | - | < 300 ms |")


if __name__ == "__main__":
    main()
