"""Writes a small example scene (plane OBJ, constant metallic PNG, scene.json)
for cycles_render_scene.py, using the bundled Fabric030 material and the
studio_small_03 HDRI.  Runs in either venv (needs only numpy + stdlib).

    python tests/benchmarks/make_example_scene.py OUT_DIR [--samples 64] [--size 256]
"""
from __future__ import annotations

import argparse
import json
import struct
import zlib
from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parents[2] / "assets" / "synth_data"   # the bundled data root


def write_png_gray8(path, arr):
    """Minimal 8-bit greyscale PNG writer (arr HxW uint8, row 0 = top)."""
    arr = np.ascontiguousarray(arr, dtype=np.uint8)
    h, w = arr.shape
    raw = b"".join(b"\x00" + arr[i].tobytes() for i in range(h))

    def chunk(t, d):
        return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d) & 0xFFFFFFFF)

    Path(path).write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0))
                           + chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b""))


def write_plane_obj(path, size=1.0):
    """Plane y=0 (normal +Y), u along +X, v along -Z, uv (0,0) at x=-s/2, z=+s/2."""
    s = size / 2
    Path(path).write_text(
        f"v {-s} 0 {s}\nv {s} 0 {s}\nv {s} 0 {-s}\nv {-s} 0 {-s}\n"
        "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 1 0\n"
        "f 1/1/1 2/2/1 3/3/1 4/4/1\n")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out_dir")
    ap.add_argument("--samples", type=int, default=64)
    ap.add_argument("--size", type=int, default=256)
    a = ap.parse_args()
    out = Path(a.out_dir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    write_plane_obj(out / "plane.obj")
    write_png_gray8(out / "metallic0.png", np.zeros((4, 4)))
    mat = DATA / "materials" / "Fabric030"
    scene = {
        "mesh_obj": "plane.obj",
        "camera": {"position": [0.0, 0.9, 1.1], "target": [0.0, 0.0, 0.0], "up": [0, 1, 0], "yfov_deg": 40.0},
        "width": a.size, "height": a.size,
        "environment": {"path": str(DATA / "hdri" / "drei_cc0" / "studio_small_03_1k.hdr"),
                        "rotation_deg": 30.0, "strength": 1.0},
        "material": {"albedo": str(mat / "Fabric030_1K-JPG_Color.jpg"),
                     "normal": str(mat / "Fabric030_1K-JPG_NormalGL.jpg"),
                     "roughness": str(mat / "Fabric030_1K-JPG_Roughness.jpg"),
                     "metallic": "metallic0.png", "uv_scale": [2.0, 2.0]},
        "samples": a.samples, "seed": 0,
        "output": "render.npy",
    }
    (out / "scene.json").write_text(json.dumps(scene, indent=2))
    print(out / "scene.json")


if __name__ == "__main__":
    main()
