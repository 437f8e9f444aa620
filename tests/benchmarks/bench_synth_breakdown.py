"""Where a synthetic pair's time goes, on one worker with one llvmpipe thread: the cost of one 256² render
split into its parts (background pass + readback alone, a flat-colour material, a textured one, the geometry
buffer), and a cProfile of one 128-pair shard, top functions by own time.

    LP_NUM_THREADS=1 PYTHONPATH=. .venv/bin/python tests/benchmarks/bench_synth_breakdown.py
"""

from __future__ import annotations

import cProfile
import pstats
import sys
import time

import numpy as np


def per_call_ms(fn, runs: int = 20) -> float:
    fn()
    t = time.perf_counter()
    for _ in range(runs):
        fn()
    return (time.perf_counter() - t) / runs * 1000


def main() -> None:
    from inference.synth.builder import build_shard
    from inference.synth.pair_renderer import PairRenderer
    from inference.synth.splits import load_split
    from renderer.assets import DEFAULT_GARMENT
    from renderer.camera import orbit_camera
    from renderer.context import create_headless_context
    from renderer.garment import load_garment
    from renderer.material import Material, PanelLook, TilingTransform
    from renderer.render_settings import RenderSettings
    from renderer.scene_renderer import GarmentRenderer

    ctx = create_headless_context()
    garment = load_garment(DEFAULT_GARMENT)
    camera = orbit_camera(*garment.bounds).subwindow(-0.2, -0.2, 0.2, 0.2)
    r = GarmentRenderer(ctx, 256, 256, samples=0)
    settings = RenderSettings(background="color")
    rows = [("background pass + clear + readback (no garment)", per_call_ms(lambda: r.render_image(camera, settings)))]
    r.set_garment(garment, PanelLook(Material.solid("flat")))
    rows.append(("garment, 1x1 material", per_call_ms(lambda: r.render_image(camera, settings))))
    textured = Material("noise", np.random.default_rng(0).random((256, 256, 3)).astype(np.float32))
    r.set_look_all(PanelLook(textured, TilingTransform(5, 5)))
    rows.append(("garment, 256² textured material", per_call_ms(lambda: r.render_image(camera, settings))))
    rows.append(("garment, albedo debug view", per_call_ms(
        lambda: r.render_image(camera, RenderSettings(background="color", debug_view="albedo")))))
    rows.append(("geometry buffer 256²", per_call_ms(lambda: r.render_gbuffer(camera, 256, 256))))
    r.release()
    print("| one 256² render | ms |")
    print("|---|---|")
    for name, ms in rows:
        print(f"| {name} | {ms:.1f} |")

    pairs = PairRenderer(ctx, load_split("train"))
    build_shard(pairs, "texture", "train", 0, 0, 64)                 # warm the caches
    profile = cProfile.Profile()
    t = time.perf_counter()
    profile.enable()
    build_shard(pairs, "texture", "train", 0, 1, 128)
    profile.disable()
    print(f"\none worker: {128 / (time.perf_counter() - t):.1f} texture pairs/s (encoding included, not writing)\n")
    pstats.Stats(profile).sort_stats(sys.argv[1] if len(sys.argv) > 1 else "tottime").print_stats(28)


if __name__ == "__main__":
    main()
