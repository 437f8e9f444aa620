"""Rebuild this folder, the bundled data root of `fabricdiffusion synth`, from a larger data root.

    python assets/synth_data/build_bundle.py --source PATH/TO/DATA

It copies what inference/synth/splits.json names (garment meshes as they are, with their licences), the PBR
sets' colour, normal, roughness and metallic maps resized to 512 px (the size the pair renderer loads them
at: fabric_sources.MAP_SIZE), and the environment maps resized to 512x256 Radiance HDR. The layout matches
the source's, so `--data-root SOURCE` and the bundle are interchangeable for synth; only CC0 and MIT files
are named by the splits. Nothing here reads anything but --source.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from common.image_io import read_image, to_rgb, write_image  # noqa: E402
from renderer.texture_set import find_texture_files  # noqa: E402

HERE = Path(__file__).resolve().parent
MAP_SIZE = 512
JPEG_QUALITY = 92
ENV_SIZE = (512, 256)
MAP_ROLES = ("albedo", "normal_gl", "normal_dx", "normal", "roughness", "metallic")
LICENCE_NAMES = ("LICENSE", "LICENSE_CC0.txt", "LICENSE_package.txt")


def _resize(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    if image.shape[1] == size[0] and image.shape[0] == size[1]:
        return image
    out = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
    return out if out.ndim == 3 else out[:, :, None]


def _copy_licences(source_folder: Path, dest_folder: Path) -> None:
    """The licence files of a garment's folder and of the collection folder above it."""
    for src, dst in ((source_folder, dest_folder), (source_folder.parent, dest_folder.parent)):
        for name in LICENCE_NAMES:
            if (src / name).is_file():
                shutil.copyfile(src / name, dst / name)


def bundle(source: Path, dest: Path) -> dict:
    table = json.loads((ROOT / "inference" / "synth" / "splits.json").read_text())
    written = {"garments": 0, "materials": 0, "environments": 0}
    for split in ("train", "test"):
        for g in table["garments"][split]:
            src = source / g["path"]
            out = dest / g["path"]
            out.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src, out)
            _copy_licences(src.parent, out.parent)
            written["garments"] += 1
        for rel in table["pbr_materials"][split]:
            found = find_texture_files(source / rel)
            out_folder = dest / rel
            out_folder.mkdir(parents=True, exist_ok=True)
            for role in MAP_ROLES:
                path = found.files.get(role)
                if path is None:
                    continue
                image = read_image(path)
                image = to_rgb(image) if role in ("albedo",) or role.startswith("normal") else image[:, :, :1]
                size = (MAP_SIZE, round(MAP_SIZE * image.shape[0] / image.shape[1]))
                pixels = np.round(np.clip(_resize(image, size), 0, 1) * 255).astype(np.uint8)
                pixels = pixels[:, :, ::-1] if pixels.shape[2] == 3 else pixels[:, :, 0]
                cv2.imwrite(str(out_folder / (path.stem + ".jpg")), pixels, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
            written["materials"] += 1
        for rel in table["environments"][split]:
            env = read_image(source / rel)[:, :, :3]
            out = dest / rel
            out.parent.mkdir(parents=True, exist_ok=True)
            write_image(out, _resize(env, ENV_SIZE).astype(np.float32))
            written["environments"] += 1
    for folder in ("materials", "hdri/drei_cc0"):          # ambientCG, 3dtextures.me and Poly Haven: CC0
        shutil.copyfile(ROOT / "assets" / "hdri" / "LICENSE_CC0.txt", dest / folder / "LICENSE_CC0.txt")
    return written


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--source", required=True, help="a data root laid out as splits.json expects")
    p.add_argument("--dest", default=str(HERE))
    args = p.parse_args()
    counts = bundle(Path(args.source), Path(args.dest))
    print(f"bundled {counts} into {args.dest}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
