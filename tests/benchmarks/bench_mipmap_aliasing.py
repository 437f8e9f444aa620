"""Moiré on a garment seen whole: a fine tile rendered with the GPU's box mipmaps and with the tile's own,
filtered on the torus (renderer/periodic_mipmaps.py), against a render at 4x the size area-downsampled (its
texels are finer than its pixels, so its mipmaps hardly matter).

Moiré adds structure between 3 and 12 pixels that the reference lacks: the script prints the RMS of each
image's 1.5-6 px difference of Gaussians over the garment's front, and the mipmap build time of the tile.

    PYTHONPATH=. .venv/bin/python tests/benchmarks/bench_mipmap_aliasing.py [--maps FOLDER --tile-cm W,H]

Without --maps the tile is a knit-like rib: 13 x 15 wales and courses on a 128 x 134 normal map over
2.6 x 2.64 cm, the lattice tile `extract` makes of a fine knit.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))


def knit_like_material():
    from renderer.material import Material
    h, w = 134, 128
    v, u = (np.mgrid[0:h, 0:w] + 0.5) / np.array([h, w])[:, None, None]
    height = 0.5 * np.sin(2 * np.pi * 13 * u) ** 2 + 0.25 * np.cos(2 * np.pi * 15 * v + np.sin(2 * np.pi * 13 * u))
    h_scaled = height * 1.2                       # central differences across the tile's edges: seamless
    gx = (np.roll(h_scaled, -1, axis=1) - np.roll(h_scaled, 1, axis=1)) / 2
    gy = (np.roll(h_scaled, -1, axis=0) - np.roll(h_scaled, 1, axis=0)) / 2
    normal = np.dstack([-gx * w / 13, -gy * h / 15, np.ones_like(height)])
    normal /= np.linalg.norm(normal, axis=2, keepdims=True)
    albedo = np.dstack([0.18 + 0.05 * height, 0.25 + 0.05 * height, 0.55 + 0.08 * height]).astype(np.float32)
    return Material("knit-like rib", albedo, normal=(normal * 0.5 + 0.5).astype(np.float32),
                    roughness=np.full((h, w), 0.8, np.float32)), (2.6, 2.64)


def main() -> int:
    from renderer import periodic_mipmaps
    from renderer.assets import DEFAULT_GARMENT, resolve_environment
    from renderer.camera import orbit_camera
    from renderer.context import create_headless_context
    from renderer.environment import load_environment
    from renderer.garment import load_garment
    from renderer.material import PanelLook, TilingTransform
    from renderer.render_settings import RenderSettings
    from renderer.scene_renderer import GarmentRenderer
    from renderer.texture_set import load_texture_set

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--maps", help="a texture-set folder (default: a knit-like rib made here)")
    p.add_argument("--tile-cm", default=None, help="W,H of the tile on the garment")
    p.add_argument("--size", type=int, default=1024)
    p.add_argument("--env", default="studio_small_03_1k")
    p.add_argument("--sheet", help="write the front of each image side by side to this PNG")
    args = p.parse_args()
    if args.maps:
        material = load_texture_set(args.maps)
        tile = tuple(float(v) for v in (args.tile_cm or "8,8").split(","))
    else:
        material, tile = knit_like_material()
        if args.tile_cm:
            tile = tuple(float(v) for v in args.tile_cm.split(","))
    garment = load_garment(DEFAULT_GARMENT)
    camera = orbit_camera(*garment.bounds)
    ctx = create_headless_context()
    env = load_environment(resolve_environment(args.env))
    settings = RenderSettings()

    def render(size: int, torus: bool) -> np.ndarray:
        periodic_mipmaps.MAX_SIDE = 1024 if torus else 0
        renderer = GarmentRenderer(ctx, size, size)
        renderer.set_environment(env)
        renderer.set_garment(garment)
        renderer.set_look_all(PanelLook(material, TilingTransform(*tile)))
        t = time.perf_counter()
        renderer._textures_for(material)
        upload = time.perf_counter() - t
        image = renderer.render_image(camera, settings)
        renderer.release()
        return np.clip(image, 0, 1), upload

    reference, _ = render(4 * args.size, torus=False)
    reference = cv2.resize(reference, (args.size, args.size), interpolation=cv2.INTER_AREA)
    n = args.size
    front = (slice(int(0.30 * n), int(0.74 * n)), slice(int(0.35 * n), int(0.65 * n)))

    def band_rms(image):
        grey = cv2.cvtColor(image.astype(np.float32), cv2.COLOR_RGB2GRAY)
        band = cv2.GaussianBlur(grey, (0, 0), 1.5) - cv2.GaussianBlur(grey, (0, 0), 6)
        return float(band[front].std())

    print(f"{material.name}, tile {tile[0]:g} x {tile[1]:g} cm, {n}² view of the bundled tee")
    print(f"| mipmaps | 3-12 px band RMS over the front | upload with mipmaps |")
    print("|---|---|---|")
    print(f"| reference: {4 * n}² area-downsampled | {band_rms(reference):.4f} | |")
    fronts = [reference[front]]
    for label, torus in (("GPU box", False), ("torus (ships)", True)):
        image, upload = render(n, torus)
        fronts.append(image[front])
        print(f"| {label} | {band_rms(image):.4f} | {1000 * upload:.0f} ms |")
    if args.sheet:
        from common.image_io import write_image
        write_image(args.sheet, np.hstack(fronts))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
