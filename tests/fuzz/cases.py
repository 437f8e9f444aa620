"""Bad inputs, generated from a seed: images, regions and options, meshes, texture maps, environments,
project files, model cards and checkpoints, export arguments.

Each case is a small recipe (category, name, a function that makes its files in a folder and returns what
to call). fuzz.py runs every case in a forked subprocess with a timeout and sorts the outcome into clean
message / correct result / crash / hang / exit-0-with-garbage. The named cases of the reliability issue are
among them (see KNOWN); the rest are random mutations of valid inputs.
"""

from __future__ import annotations

import json
import math
import random
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
PHOTO = ROOT / "assets" / "photos" / "sample_tee_check.png"
GARMENT = ROOT / "assets" / "garments" / "gpg_tee" / "tee_sim.obj"
MATERIAL = ROOT / "assets" / "materials" / "Fabric048"
ENV = ROOT / "assets" / "hdri" / "studio_small_03_1k.hdr"
CATEGORIES = ("images", "regions_options", "meshes", "maps", "environments", "projects", "models", "exports")


@dataclass
class Case:
    category: str
    name: str
    make: Callable[[Path], tuple]      # folder -> (target name, args): what run_case calls


# ---- small writers ------------------------------------------------------------------------------------------

def _png_bytes(width: int, height: int, rows: bytes | None = None, channels: int = 3) -> bytes:
    """A PNG written by hand, so sizes can lie and chunks can be cut."""
    colour = {1: 0, 3: 2, 4: 6}[channels]
    raw = rows if rows is not None else b"".join(b"\0" + bytes(width * channels) for _ in range(height))

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, colour, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b""))


def _write_image(path: Path, pixels: np.ndarray) -> Path:
    from common.image_io import write_image
    return write_image(path, pixels)


def _mutate(data: bytes, rng: random.Random) -> bytes:
    data = bytearray(data)
    op = rng.choice(("flip", "truncate", "insert", "zero", "repeat"))
    if op == "flip" and data:
        for _ in range(rng.randint(1, 16)):
            i = rng.randrange(len(data))
            data[i] ^= 1 << rng.randrange(8)
    elif op == "truncate":
        data = data[:rng.randrange(max(1, len(data)))]
    elif op == "insert":
        i = rng.randrange(len(data) + 1)
        data[i:i] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 64)))
    elif op == "zero" and data:
        i = rng.randrange(len(data))
        data[i:i + rng.randint(1, 256)] = bytes(min(256, len(data) - i))
    else:
        i = rng.randrange(max(1, len(data)))
        data = data[:i] + data[i:i + 512] * rng.randint(2, 8) + data[i:]
    return bytes(data)


def _valid_png(rng: random.Random, size=48) -> bytes:
    import cv2
    img = (np.random.default_rng(rng.randrange(1 << 30)).random((size, size, 3)) * 255).astype(np.uint8)
    return cv2.imencode(".png", img)[1].tobytes()


# ---- categories ------------------------------------------------------------------------------------------------

def image_cases(rng: random.Random, n: int) -> list[Case]:
    named = {
        "8000x8000 png of 62 KB": lambda d: (d.joinpath("big.png").write_bytes(_png_bytes(8000, 8000)), d / "big.png"),
        "empty file": lambda d: (d.joinpath("e.png").write_bytes(b""), d / "e.png"),
        "text named png": lambda d: (d.joinpath("t.png").write_text("hello"), d / "t.png"),
        "2x2 photo": lambda d: (_write_image(d / "s.png", np.random.rand(2, 2, 3)), d / "s.png"),
        "3x3 photo": lambda d: (_write_image(d / "s.png", np.random.rand(3, 3, 3)), d / "s.png"),
        "10x10000 strip": lambda d: (_write_image(d / "s.png", np.random.rand(10, 10000, 3)), d / "s.png"),
        "1x1 grey": lambda d: (_write_image(d / "s.png", np.full((1, 1, 1), 0.5)), d / "s.png"),
        "folder as photo": lambda d: (d.joinpath("f.png").mkdir(), d / "f.png"),
        "nan exr": lambda d: (_write_image(d / "n.exr", np.full((64, 64, 3), np.nan, np.float32)), d / "n.exr"),
        "huge values exr": lambda d: (_write_image(d / "h.exr", np.full((64, 64, 3), 6e4, np.float32)), d / "h.exr"),
        "rgba png": lambda d: (_write_image(d / "a.png", np.random.rand(64, 64, 4)), d / "a.png"),
        "grey png": lambda d: (_write_image(d / "g.png", np.random.rand(64, 64)), d / "g.png"),
    }
    cases = [Case("images", k, (lambda f: lambda d: ("extract_photo", (str(f(d)[1]),)))(f)) for k, f in named.items()]
    for i in range(n - len(cases)):
        seed = rng.randrange(1 << 30)

        def make(d, seed=seed):
            r = random.Random(seed)
            p = d / ("m" + r.choice([".png", ".jpg", ".exr", ".tif"]))
            p.write_bytes(_mutate(_valid_png(r), r) if p.suffix == ".png" else _mutate(_valid_png(r), r))
            return "extract_photo", (str(p),)
        cases.append(Case("images", f"mutated image {seed}", make))
    return cases


def region_option_cases(rng: random.Random, n: int) -> list[Case]:
    photo = str(PHOTO)
    named = [
        ["--box", ""], ["--box", "1,2,3"], ["--box", "nan,0,10,10"], ["--box", "0,0,1e309,5"], ["--box", "-50,-50,10,10"],
        ["--box", "0,0,0,0"], ["--quad", "0,0,0,0,0,0,0,0"], ["--quad", "1,2,3,4"], ["--box", "460,620,262,262", "--samples", "0"],
        ["--box", "460,620,262,262", "--samples", "1e9"], ["--box", "460,620,262,262", "--normal-strength", "nan"],
        ["--box", "460,620,262,262", "--normal-strength", "inf"], ["--box", "460,620,262,262", "--guidance", "-1"],
        ["--box", "460,620,262,262", "--steps", "0"], ["--box", "460,620,262,262", "--seed", "-4"],
        ["--box", "460,620,262,262", "--garment-width-cm", "0"], ["--box", "460,620,262,262", "--alpha-threshold", "2"],
        ["--box", "460,620,262,262", "--kind", "logo"], ["--box", "460,620,262,262", "--bits", "12"],
        ["--box", "460,620,262,262", "--backend", "compact", "--checkpoint", "/nonexistent"],
        ["--box", "460,620,262,262", "--backend", "official"],
    ]
    cases = [Case("regions_options", " ".join(a) or "empty", (lambda a: lambda d: ("extract_cli", (photo, a, "")))(a))
             for a in named]
    cases.append(Case("regions_options", "-o ''", lambda d: ("extract_cli", (photo, ["--box", "460,620,64,64"], None))))
    numbers = ["0", "-1", "1e309", "nan", "inf", "-inf", "1e-320", "3.5", "x", "", "1e6", "999999999999"]
    for i in range(n - len(cases)):
        seed = rng.randrange(1 << 30)
        r = random.Random(seed)
        if r.random() < 0.5:
            args = ["--box", ",".join(r.choice(numbers + ["460", "620", "64"]) for _ in range(r.choice([3, 4, 4, 5])))]
        else:
            args = ["--quad", ",".join(r.choice(numbers + ["100", "700", "300"]) for _ in range(r.choice([6, 8, 8, 9])))]
        opt = r.choice(["--samples", "--steps", "--guidance", "--normal-strength", "--seed", "--alpha-threshold",
                        "--garment-width-cm", None])
        if opt:
            args += [opt, r.choice(numbers)]
        cases.append(Case("regions_options", f"random {seed}: {' '.join(args)}",
                          (lambda a: lambda d: ("extract_cli", (photo, a, "")))(args)))
    return cases


def mesh_cases(rng: random.Random, n: int) -> list[Case]:
    valid = GARMENT.read_text().splitlines()
    named = {
        "empty obj": "",
        "no faces": "v 0 0 0\nv 1 0 0\nv 0 1 0\n",
        "face index out of range": "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 99\n",
        "nan vertex": "v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
        "inf vertex": "v inf 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
        "degenerate triangle": "v 0 0 0\nv 0 0 0\nv 0 0 0\nf 1 2 3\n",
        "binary junk": "\x00\x01\x02" * 100,
    }
    cases = [Case("meshes", k, (lambda t: lambda d: (d.joinpath("g.obj").write_text(t), ("load_garment", (str(d / "g.obj"),)))[1])(t))
             for k, t in named.items()]
    for i in range(n - len(cases)):
        seed = rng.randrange(1 << 30)

        def make(d, seed=seed):
            r = random.Random(seed)
            lines = list(valid[: r.randint(50, 4000)])
            for _ in range(r.randint(1, 30)):
                j = r.randrange(len(lines))
                parts = lines[j].split()
                if len(parts) > 1:
                    parts[r.randrange(1, len(parts))] = r.choice(["nan", "inf", "-1", "0", "1e40", "x", "9999999", ""])
                    lines[j] = " ".join(parts)
            d.joinpath("g.obj").write_text("\n".join(lines))
            return "load_garment", (str(d / "g.obj"),)
        cases.append(Case("meshes", f"mutated obj {seed}", make))
    return cases


def map_cases(rng: random.Random, n: int) -> list[Case]:
    files = sorted(MATERIAL.glob("*.jpg"))
    cases = []
    for i in range(n):
        seed = rng.randrange(1 << 30)

        def make(d, seed=seed):
            r = random.Random(seed)
            folder = d / "set"
            folder.mkdir()
            for f in files:
                data = f.read_bytes()
                if r.random() < 0.5:
                    data = _mutate(data, r)
                if r.random() < 0.9:
                    folder.joinpath(f.name).write_bytes(data)
            if r.random() < 0.2:
                _write_image(folder / "x_Color.exr", np.full((8, 8, 3), r.choice([np.nan, np.inf, -1.0, 1e9]), np.float32))
            return "load_texture_set", (str(folder),)
        cases.append(Case("maps", f"mutated texture set {seed}", make))
    return cases


def environment_cases(rng: random.Random, n: int) -> list[Case]:
    data = ENV.read_bytes()
    named = {
        "empty hdr": lambda d: d.joinpath("e.hdr").write_bytes(b""),
        "header only": lambda d: d.joinpath("e.hdr").write_bytes(data[:120]),
        "nan exr": lambda d: _write_image(d / "e.exr", np.full((32, 64, 3), np.nan, np.float32)),
        "1x1 exr": lambda d: _write_image(d / "e.exr", np.ones((1, 1, 3), np.float32)),
        "negative exr": lambda d: _write_image(d / "e.exr", np.full((32, 64, 3), -5.0, np.float32)),
    }

    def named_case(f):
        def make(d):
            f(d)
            return "load_environment", (str(next(p for p in d.iterdir() if p.name.startswith("e."))),)
        return make
    cases = [Case("environments", k, named_case(f)) for k, f in named.items()]
    for i in range(n - len(cases)):
        seed = rng.randrange(1 << 30)

        def make(d, seed=seed):
            r = random.Random(seed)
            d.joinpath("e.hdr").write_bytes(_mutate(data[:20000], r))
            return "load_environment", (str(d / "e.hdr"),)
        cases.append(Case("environments", f"mutated hdr {seed}", make))
    return cases


def _valid_project(d: Path) -> Path:
    from app.document import Document
    from app.project_files import save_project
    from app.results import ResultStore, RunResult
    photo = _write_image(d / "in" / "photo.png", np.random.rand(16, 16, 3))
    doc = Document(photo=str(photo), next_run=2)
    c = doc.new_capture("texture", [[1, 1], [9, 1], [9, 9], [1, 9]], quad=False)
    c.run, c.status = 1, "done"
    doc.panel("front").material = c.id
    store = ResultStore()
    store.put(1, RunResult(kind="texture", candidates=[np.random.rand(8, 8, 3).astype(np.float32)], info={}))
    return save_project(d / "proj", doc, store)


def project_cases(rng: random.Random, n: int) -> list[Case]:
    def edit(fn):
        def make(d):
            folder = _valid_project(d)
            meta = json.loads((folder / "project.json").read_text())
            text = fn(meta, folder, d)
            (folder / "project.json").write_text(text if isinstance(text, str) else json.dumps(meta))
            return "open_project", (str(folder), str(d))
        return make

    def doc(**kw):
        return lambda m, f, d: m["document"].update(kw)

    def capture(**kw):
        return lambda m, f, d: m["document"]["captures"][0].update(kw)

    def tiling(**kw):
        return lambda m, f, d: m["document"]["panels"]["front"].setdefault("tiling", {}).update(kw)

    def symlink_photo(m, f, d):
        (d / "secret.txt").write_text("secret")
        (f / "photo.png").unlink()
        (f / "photo.png").symlink_to(d / "secret.txt")

    named = {
        "run as string": capture(run="1"), "corners as string": capture(corners="0,0,1,1"),
        "strokes as string": doc(strokes={"strokes": "abc"}), "unknown kind": capture(kind="velvet"),
        "status as number": capture(status=3), "nan tiling": tiling(width_cm=float("nan")),
        "inf tiling": tiling(angle_deg=float("inf")), "photo absolute": doc(photo="/etc/passwd"),
        "photo dotdot": doc(photo="../../etc/passwd"), "garment absolute": doc(garment="/etc/passwd"),
        "environment path": doc(view={"environment": "/etc/passwd"}), "photo symlink": symlink_photo,
        "nested 1000": lambda m, f, d: json.dumps(m)[:-1] + ', "x": ' + "[" * 1000 + "]" * 1000 + "}",
        "candidates 1e7": lambda m, f, d: m["runs"]["1"].update(candidates=10_000_000),
        "candidates 1e9": lambda m, f, d: m["runs"]["1"].update(candidates=1_000_000_000),
        "220k captures": lambda m, f, d: m["document"].update(captures=[{"id": f"c{i}"} for i in range(220_000)]),
        "not json": lambda m, f, d: "{not json",
        "a list": lambda m, f, d: "[]",
        "version 99": lambda m, f, d: m.update(version=99),
        "document null": lambda m, f, d: m.update(document=None),
    }
    cases = [Case("projects", k, edit(f)) for k, f in named.items()]
    values = [None, 0, -1, 1e308, float("nan"), "x", [], {}, [[]], True, "../x", "/tmp", 2 ** 70, "\n"]
    for i in range(n - len(cases)):
        seed = rng.randrange(1 << 30)

        def fn(m, f, d, seed=seed):
            r = random.Random(seed)
            for _ in range(r.randint(1, 4)):
                node = m["document"]
                path = []
                while isinstance(node, (dict, list)) and node and r.random() < 0.7:
                    key = r.choice(list(node)) if isinstance(node, dict) else r.randrange(len(node))
                    path.append(key)
                    if not isinstance(node[key], (dict, list)):
                        break
                    node = node[key]
                if isinstance(node, dict) and node:
                    node[r.choice(list(node))] = r.choice(values)
                elif isinstance(node, list) and node:
                    node[r.randrange(len(node))] = r.choice(values)
        cases.append(Case("projects", f"mutated document {seed}", edit(fn)))
    return cases


def model_cases(rng: random.Random, n: int) -> list[Case]:
    card = json.loads((ROOT / "assets" / "models" / "pbr_estimator.json").read_text())
    weights = (ROOT / "assets" / "models" / "pbr_estimator.safetensors").read_bytes()

    def folder_with(card_text, weights_bytes=None, name="pbr_estimator.safetensors"):
        def make(d):
            f = d / "models"
            f.mkdir()
            (f / "pbr_estimator.json").write_text(card_text)
            if weights_bytes is not None:
                (f / name).write_bytes(weights_bytes)
            return "load_compact", (str(f), str(d))
        return make

    def pickle_ckpt(d):
        import os
        import torch

        class Payload:
            def __reduce__(self):
                return (os.system, (f"touch {d / 'PWNED'}",))
        run = d / "run"
        run.mkdir()
        torch.save({"x": Payload()}, run / "checkpoint.safetensors")
        return "load_checkpoint", (str(run / "checkpoint.safetensors"), str(d))

    named = {
        "card is a list": folder_with("[1, 2]"),
        "card weights ../../etc/passwd": folder_with(json.dumps({**card, "weights": "../../etc/passwd"})),
        "card weights absolute": folder_with(json.dumps({**card, "weights": "/etc/passwd"})),
        "card nested": folder_with("[" * 5000 + "]" * 5000),
        "weights truncated": folder_with(json.dumps(card), weights[:1000]),
        "checksum mismatch": folder_with(json.dumps(card), weights[:-4] + b"abcd"),
        "pickle checkpoint": pickle_ckpt,
    }
    cases = [Case("models", k, f) for k, f in named.items()]
    for i in range(n - len(cases)):
        seed = rng.randrange(1 << 30)

        def make(d, seed=seed):
            r = random.Random(seed)
            c = dict(card)
            if r.random() < 0.5:
                key = r.choice(list(c))
                c[key] = r.choice([None, 0, "x", [], {}, "../w.safetensors", -1, 1e308])
                text, w = json.dumps(c), weights
            else:
                text, w = json.dumps(c), _mutate(weights, r)
            c["sha256"] = card["sha256"]
            return folder_with(text, w)(d)
        cases.append(Case("models", f"mutated model {seed}", make))
    return cases


def export_cases(rng: random.Random, n: int) -> list[Case]:
    names = ["F", "", "a/b", "x\ny", "../up", "." * 3, "ok name", "F" * 300, "\0", "名前"]
    presets = ["blender", "unreal", "unity", "gltf", "maya", ""]
    numbers = [0.0, 1.0, -1.0, float("nan"), float("inf"), 1e308, 0.5]
    cases = []
    for i in range(n):
        seed = rng.randrange(1 << 30)
        r = random.Random(seed)
        kind = r.choice(["set", "set", "glb"])
        if kind == "set":
            args = {"name": r.choice(names), "preset": r.choice(presets), "bits": r.choice([8, 16, 12, 0]),
                    "fmt": r.choice(["png", "exr", "jpg"]), "roughness_factor": r.choice(numbers),
                    "normal_scale": r.choice(numbers), "tile": r.choice([None, (8, 8), (0, 5), (float("nan"), 3)])}
        else:
            args = {"angle": r.choice(numbers + [1e6]), "offset": r.choice(numbers), "width": r.choice(numbers[1:]),
                    "mode": r.choice(["auto", "transform", "baked", "x"]), "bake": r.choice([16, 0, 100000, 64]),
                    "suffix": r.choice([".glb", ".gltf", ""])}
        cases.append(Case("exports", f"{kind} {seed}: {args}", (lambda k, a: lambda d: (f"export_{k}", (a, str(d))))(kind, args)))
    return cases


GENERATORS = {"images": image_cases, "regions_options": region_option_cases, "meshes": mesh_cases, "maps": map_cases,
              "environments": environment_cases, "projects": project_cases, "models": model_cases,
              "exports": export_cases}
DEFAULT_COUNTS = {"images": 150, "regions_options": 150, "meshes": 120, "maps": 100, "environments": 100,
                  "projects": 200, "models": 80, "exports": 150}


def all_cases(seed: int = 0, scale: float = 1.0) -> list[Case]:
    rng = random.Random(seed)
    out = []
    for cat, gen in GENERATORS.items():
        out += gen(rng, max(1, math.ceil(DEFAULT_COUNTS[cat] * scale)))
    return out
