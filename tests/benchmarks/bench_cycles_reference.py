"""Benchmark: the project's moderngl renderer against Blender Cycles (the reference), scored with LDR-FLIP.

Run with the PROJECT venv (Cycles is driven as a subprocess in .venv-bpy):

    PYTHONPATH=/work/main .venv/bin/python tests/benchmarks/bench_cycles_reference.py [--out out/bench_cycles]
        [--samples 128] [--size 256] [--scenes plane_fabric030_studio,...] [--reuse-cycles]
        [--noise-floor] [--prefilter-samples N]

Scenes: {plane, sphere} x {Fabric030 (ambientCG: Color / NormalGL / Roughness), Leather_008 (3dtextures.me:
Base Color / Normal / Roughness), smooth gold (constant maps), Fabric030 with KHR_materials_sheen (Charlie
here; Blender's Principled sheen, weight 1 and the colour as tint, as its glTF importer maps it)} x
{studio_small_03, venice_sunset}.
The geometry is the renderer's own make_plane / make_uv_sphere, written to OBJ (positions, UVs, normals,
full float precision) for Cycles, so both render the same triangles.  Tiling: the renderer's metric
TilingTransform is converted to Cycles' uv_scale through the panel's cm_per_uv; the panel's grain angle is
cancelled with rotation_deg = -grain_deg (Cycles' mapping has no rotation).  Multiple-scattering pairing:
renderer RenderSettings.multiple_scattering=True (Fdez-Aguera energy compensation) vs Cycles Principled
"MULTI_GGX".

Both renders are linear radiance; each goes through the same display transform,
sRGB_encode(clip(linear * 2^exposure, 0, 1)), with a fixed exposure per HDRI, and LDR-FLIP
(flip_evaluator, default 67 ppd) compares them with Cycles as the reference.  Outputs in --out:
<scene>_side_by_side.png (Cycles | renderer | FLIP map), <scene>_flip.png, <scene>_{cycles,renderer}.npy,
results.md / results.json, cycles_log.txt.  The Markdown table is also printed.

Besides the whole-image mean FLIP (the score), the table splits the FLIP map into the object (the renderer's
coverage mask) and the background, and gives the object's mean linear luminance ratio renderer / Cycles.
--noise-floor renders Cycles a second time (seed 1) and reports FLIP(seed 0, seed 1), the score a perfect
renderer would get against this noisy reference.  Runtime: ~2 min for the 12 scenes at 128 spp on 2 cores
(Cycles ~5-13 s per scene, the renderer ~0.3 s in all), ~3 min with --noise-floor.

make_uv_sphere winds its triangles clockwise about their (outward) normals; the renderer is two-sided and
does not care, but Cycles shades such triangles as back faces (black), so write_obj rewinds them.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
BENCH = Path(__file__).resolve().parent
DATA = ROOT / "assets" / "synth_data"       # the bundled data root (maps at 512 px, environments 512x256)
HDRI = DATA / "hdri" / "drei_cc0"
BPY_PYTHON = ROOT / ".venv-bpy" / "bin" / "python"
FLIP_GOAL = 0.08


# ---------------------------------------------------------------------------------------------- scenes

@dataclass(frozen=True)
class EnvSpec:
    file: str
    rotation_deg: float
    exposure: float          # display exposure (stops) for the FLIP display transform


@dataclass(frozen=True)
class GeometrySpec:
    kind: str                # 'plane' or 'sphere'
    position: tuple
    target: tuple
    yfov_deg: float
    uv_scale: tuple          # texture repeats per UV unit (Cycles' uv_scale)


ENVS = {
    "studio": EnvSpec("studio_small_03_1k.hdr", 0.0, 0.0),
    "venice": EnvSpec("venice_sunset_1k.hdr", 60.0, 1.0),
}
GEOMETRIES = {
    # From +Z, ~33 degrees above the plane: the plane fills most of the frame, the horizon shows at the top.
    "plane": GeometrySpec("plane", (0.0, 0.8, 1.1), (0.0, 0.0, 0.0), 60.0, (2.0, 2.0)),
    # From -Z (the side u = 0.5 faces; make_uv_sphere's seam is at +Z), a little to the side and above.
    "sphere": GeometrySpec("sphere", (0.55, 0.45, -1.75), (0.0, 0.0, 0.0), 42.0, (4.0, 2.0)),
}
MATERIALS = {
    "fabric030": {"folder": DATA / "materials" / "Fabric030"},
    "leather008": {"folder": DATA / "materials" / "3dtextures_me" / "Leather_008"},
    # Fabric030 with KHR_materials_sheen (the velvet-like rim): Charlie here, Blender's microfiber sheen there.
    "sheen030": {"folder": DATA / "materials" / "Fabric030", "sheen": ((0.55, 0.45, 0.5), 0.45)},
    # Constant maps; albedo is sRGB-encoded 8-bit (as the renderer uploads it), roughness 51/255 = 0.2.
    "gold": {"albedo_u8": (255, 196, 86), "roughness_u8": 51, "metallic_u8": 255},
}
DEFAULT_SCENES = [f"{g}_{m}_{e}" for g in GEOMETRIES for m in MATERIALS for e in ENVS]
SHEEN_SCENES = [s for s in DEFAULT_SCENES if "sheen" in s]


def parse_scene(name: str):
    g, m, e = name.split("_")
    return GEOMETRIES[g], m, ENVS[e]


# ---------------------------------------------------------------------------------------------- helpers

def srgb_encode(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055).astype(np.float32)


def display(linear: np.ndarray, exposure: float) -> np.ndarray:
    return srgb_encode(np.asarray(linear, np.float32) * np.float32(2.0 ** exposure))


def save_png(path: Path, img01: np.ndarray) -> None:
    from PIL import Image
    Image.fromarray(np.round(np.clip(img01, 0, 1) * 255).astype(np.uint8)).save(path)


def write_obj(path: Path, garment) -> None:
    """OBJ with one vertex / UV / normal per renderer vertex (indices shared), full float32 precision."""
    lines = ["# written by bench_cycles_reference.py from the renderer's Garment", "o garment", "s 1"]
    lines += ["v %.9g %.9g %.9g" % tuple(p) for p in garment.positions.astype(np.float64)]
    lines += ["vt %.9g %.9g" % tuple(t) for t in garment.uvs.astype(np.float64)]
    lines += ["vn %.9g %.9g %.9g" % tuple(n) for n in garment.normals.astype(np.float64)]
    f = garment.faces.astype(np.int64)
    # Cycles shades a triangle whose winding opposes its (custom) normals as a back face: black.  The
    # renderer ignores winding (two-sided, vertex normals), so wind every triangle counter-clockwise
    # about its normals; same triangles, same vertices (make_uv_sphere winds all of its clockwise).
    p = garment.positions.astype(np.float64)[f]
    face_n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    wrong = np.sum(face_n * garment.normals.astype(np.float64)[f].sum(axis=1), axis=1) < 0
    f[wrong] = f[wrong][:, [0, 2, 1]]
    f = f + 1
    lines += ["f %d/%d/%d %d/%d/%d %d/%d/%d" % (a, a, a, b, b, b, c, c, c) for a, b, c in f]
    path.write_text("\n".join(lines) + "\n")
    return int(wrong.sum())


def make_garment(kind: str):
    from renderer.primitives import make_plane, make_uv_sphere
    return make_plane(1.0) if kind == "plane" else make_uv_sphere(0.5)


def tiling_for(garment, uv_scale):
    """Renderer tiling that repeats the maps uv_scale times per UV unit, grain rotation cancelled."""
    from renderer.material import TilingTransform
    panel = garment.panels[0]
    su, sv = uv_scale
    return TilingTransform(panel.cm_per_uv / su, panel.cm_per_uv / sv, rotation_deg=-panel.grain_deg)


def cycles_material(key: str, work: Path) -> dict:
    """The Cycles material block: the very files the renderer's texture-set loader picks."""
    spec = MATERIALS[key]
    if "folder" in spec:
        from renderer.texture_set import find_texture_files
        found = find_texture_files(spec["folder"])
        if found.normal_convention != "opengl":
            raise SystemExit(f"{key}: DirectX normal maps are not supported by cycles_render_scene.py")
        files = found.files
        m = {"albedo": str(files["albedo"])}
        normal = next((files[r] for r in ("normal_gl", "normal") if r in files), None)
        if normal is not None:
            m["normal"] = str(normal)
        if "roughness" in files:
            m["roughness"] = str(files["roughness"])
        else:
            m["roughness_value"] = 0.708   # Material.default_roughness
        if "metallic" in files:
            m["metallic"] = str(files["metallic"])
        else:
            m["metallic_value"] = 0.0
        if "sheen" in spec:
            m["sheen_color"], m["sheen_roughness"] = list(spec["sheen"][0]), float(spec["sheen"][1])
        return m
    from PIL import Image
    work.mkdir(parents=True, exist_ok=True)
    a = work / f"{key}_albedo.png"
    r = work / f"{key}_roughness.png"
    mt = work / f"{key}_metallic.png"
    Image.fromarray(np.full((4, 4, 3), spec["albedo_u8"], np.uint8)).save(a)
    Image.fromarray(np.full((4, 4), spec["roughness_u8"], np.uint8)).save(r)
    Image.fromarray(np.full((4, 4), spec["metallic_u8"], np.uint8)).save(mt)
    return {"albedo": str(a), "roughness": str(r), "metallic": str(mt)}


def renderer_material(key: str, cache: dict):
    if key in cache:
        return cache[key]
    from renderer.material import Material
    from renderer.texture_set import load_texture_set
    spec = MATERIALS[key]
    if "folder" in spec:
        mat = load_texture_set(spec["folder"])
        if "sheen" in spec:
            mat.sheen_color, mat.sheen_roughness = tuple(spec["sheen"][0]), float(spec["sheen"][1])
    else:
        mat = Material(key, np.full((1, 1, 3), spec["albedo_u8"], np.uint8),
                       roughness=np.full((1, 1), spec["roughness_u8"], np.uint8),
                       metallic=np.full((1, 1), spec["metallic_u8"], np.uint8))
    cache[key] = mat
    return mat


# ---------------------------------------------------------------------------------------------- Cycles

def prepare_cycles_scenes(scenes, out: Path, samples: int, size: int, seed: int = 0) -> dict:
    work = out / "cycles_inputs"
    work.mkdir(parents=True, exist_ok=True)
    jobs = {}
    meshes = {}
    for name in scenes:
        geo, mkey, env = parse_scene(name)
        if geo.kind not in meshes:
            g = make_garment(geo.kind)
            obj = work / f"{geo.kind}.obj"
            flipped = write_obj(obj, g)
            if flipped and seed == 0:
                print(f"  note: {geo.kind}: {flipped}/{len(g.faces)} triangles are wound clockwise about their "
                      "vertex normals; rewound in the OBJ for Cycles", flush=True)
            meshes[geo.kind] = (g, obj)
        g, obj = meshes[geo.kind]
        mat = cycles_material(mkey, work)
        mat["uv_scale"] = list(geo.uv_scale)
        cfg = {
            "mesh_obj": str(obj),
            "camera": {"position": list(geo.position), "target": list(geo.target), "up": [0.0, 1.0, 0.0],
                       "yfov_deg": geo.yfov_deg},
            "width": size, "height": size,
            "environment": {"path": str(HDRI / env.file), "rotation_deg": env.rotation_deg, "strength": 1.0},
            "material": mat,
            "samples": samples, "seed": seed, "threads": 2, "distribution": "MULTI_GGX",
            "output": str(out / f"{name}_cycles{'' if seed == 0 else f'_seed{seed}'}.npy"),
        }
        text = json.dumps(cfg, indent=2, sort_keys=True)
        digest = hashlib.sha1(text.encode() + obj.read_bytes()).hexdigest()
        sj = work / f"{name}{'' if seed == 0 else f'_seed{seed}'}.json"
        sj.write_text(text)
        jobs[name if seed == 0 else f"{name}@seed{seed}"] = {"json": sj, "npy": Path(cfg["output"]), "digest": digest}
    return jobs


def run_cycles(jobs: dict, out: Path, reuse: bool) -> dict:
    """Render all scenes in ONE Blender process (no per-scene start-up), one scene after the other."""
    stamp_file = out / "cycles_stamps.json"
    stamps = json.loads(stamp_file.read_text()) if stamp_file.exists() else {}
    todo = [n for n, j in jobs.items()
            if not (reuse and j["npy"].exists() and stamps.get(n, {}).get("digest") == j["digest"])]
    info = {n: dict(stamps[n], reused=True) for n in jobs if n not in todo}
    if todo:
        code = ("import sys; sys.path.insert(0, %r); import cycles_render_scene as c\n"
                "for j in sys.argv[1:]: c.main([j])" % str(BENCH))
        cmd = [str(BPY_PYTHON), "-c", code] + [str(jobs[n]["json"]) for n in todo]
        t0 = time.perf_counter()
        with open(out / "cycles_log.txt", "w") as log:
            proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT)
            done = []
            for line in proc.stdout:
                log.write(line)
                if line.startswith("CYCLES_RENDER_DONE "):
                    done.append(json.loads(line.split(" ", 1)[1]))
                    print(f"  cycles {todo[len(done) - 1]}: render {done[-1]['render_s']:.1f} s", flush=True)
            rc = proc.wait()
        wall = time.perf_counter() - t0
        if rc != 0 or len(done) != len(todo):
            raise SystemExit(f"Cycles failed (rc {rc}, {len(done)}/{len(todo)} scenes); see {out / 'cycles_log.txt'}")
        for n, d in zip(todo, done):
            info[n] = {"digest": jobs[n]["digest"], "render_s": d["render_s"], "setup_s": d["setup_s"],
                       "blender": d["blender"], "reused": False}
            stamps[n] = {k: v for k, v in info[n].items() if k != "reused"}
        info["_wall_s"] = wall
        stamp_file.write_text(json.dumps(stamps, indent=2))
    return info


# ---------------------------------------------------------------------------------------------- renderer

def run_renderer(scenes, out: Path, size: int, prefilter_samples: int | None = None) -> dict:
    from renderer.camera import Camera
    from renderer.context import create_headless_context, describe
    from renderer.environment import load_environment
    from renderer.ibl import PrefilterConfig
    from renderer.material import PanelLook
    from renderer.render_settings import linear_measurement_settings
    from renderer.scene_renderer import GarmentRenderer

    t0 = time.perf_counter()
    ctx = create_headless_context()
    prefilter = PrefilterConfig() if prefilter_samples is None else PrefilterConfig(samples=prefilter_samples)
    r = GarmentRenderer(ctx, size, size, prefilter=prefilter)
    init_s = time.perf_counter() - t0
    mats, garments, envs = {}, {}, {}
    current_env = None
    results = {"_device": describe(ctx), "_init_s": init_s, "_prefilter_samples": prefilter.samples}
    for name in scenes:
        geo, mkey, env = parse_scene(name)
        ts = time.perf_counter()
        if geo.kind not in garments:
            garments[geo.kind] = make_garment(geo.kind)
        g = garments[geo.kind]
        r.set_garment(g)
        r.set_look_all(PanelLook(renderer_material(mkey, mats), tiling_for(g, geo.uv_scale)))
        if current_env != env.file:
            if env.file not in envs:
                envs[env.file] = load_environment(HDRI / env.file)
            r.set_environment(envs[env.file])
            current_env = env.file
        cam = Camera(np.array(geo.position), np.array(geo.target), np.array([0.0, 1.0, 0.0]), geo.yfov_deg)
        settings = linear_measurement_settings(env_rotation_deg=env.rotation_deg, background="environment")
        img = r.render_image(cam, settings)          # first frame: uploads textures, compiles nothing new
        setup_s = time.perf_counter() - ts
        tr = time.perf_counter()
        img = r.render_image(cam, settings)          # steady-state frame time
        frame_s = time.perf_counter() - tr
        # Object mask: a background colour no lit pixel can have (MSAA edge pixels mix to negative).
        masked = r.render_image(cam, linear_measurement_settings(env_rotation_deg=env.rotation_deg,
                                                                 background="color",
                                                                 background_color=(-1.0, -1.0, -1.0)))
        mask = masked.min(axis=2) >= 0.0
        np.save(out / f"{name}_renderer.npy", img)
        results[name] = {"img": img, "mask": mask, "setup_s": setup_s, "frame_s": frame_s}
    r.release()
    ctx.release()
    return results


# ---------------------------------------------------------------------------------------------- main

def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="out/bench_cycles")
    ap.add_argument("--samples", type=int, default=128, help="Cycles samples per pixel")
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--scenes", default=",".join(DEFAULT_SCENES),
                    help="comma-separated geometry_material_env names (default: all %d)" % len(DEFAULT_SCENES))
    ap.add_argument("--reuse-cycles", action="store_true",
                    help="reuse Cycles renders in --out whose scene JSON is unchanged (timings then are old)")
    ap.add_argument("--prefilter-samples", type=int, default=None,
                    help="override the renderer's PrefilterConfig.samples (default: the renderer's own, 64)")
    ap.add_argument("--noise-floor", action="store_true",
                    help="also render Cycles with seed 1 and report FLIP(seed 0, seed 1): the score a perfect "
                         "renderer would get against this noisy reference (doubles the Cycles time)")
    a = ap.parse_args(argv)
    import flip_evaluator as flip

    t_start = time.perf_counter()
    out = Path(a.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    scenes = [s.strip() for s in a.scenes.split(",") if s.strip()]
    for s in scenes:
        parse_scene(s)

    print(f"Cycles reference: {len(scenes)} scenes, {a.size}x{a.size}, {a.samples} spp, MULTI_GGX", flush=True)
    jobs = prepare_cycles_scenes(scenes, out, a.samples, a.size)
    if a.noise_floor:
        jobs.update(prepare_cycles_scenes(scenes, out, a.samples, a.size, seed=1))
    cyc = run_cycles(jobs, out, a.reuse_cycles)
    t_cycles = time.perf_counter() - t_start

    print("moderngl renderer ...", flush=True)
    t1 = time.perf_counter()
    ren = run_renderer(scenes, out, a.size, a.prefilter_samples)
    t_renderer = time.perf_counter() - t1

    rows = []
    for name in scenes:
        _, _, env = parse_scene(name)
        ref_lin = np.load(jobs[name]["npy"]).astype(np.float32)
        test_lin = ren[name]["img"]
        mask = ren[name]["mask"]
        ref = np.ascontiguousarray(display(ref_lin, env.exposure))
        test = np.ascontiguousarray(display(test_lin, env.exposure))
        fmap, mean_flip, _ = flip.evaluate(ref, test, "LDR", applyMagma=False)
        fmap = np.asarray(fmap, np.float32).reshape(a.size, a.size, -1)[..., 0]
        fmagma, _, _ = flip.evaluate(ref, test, "LDR")
        fmagma = np.asarray(fmagma, np.float32).reshape(a.size, a.size, 3)
        save_png(out / f"{name}_flip.png", fmagma)
        gap = np.ones((a.size, 4, 3), np.float32)
        save_png(out / f"{name}_side_by_side.png", np.concatenate([ref, gap, test, gap, fmagma], axis=1))
        lum = np.array([0.2126, 0.7152, 0.0722], np.float32)
        obj_ratio = float((test_lin[mask] @ lum).mean() / max((ref_lin[mask] @ lum).mean(), 1e-9))
        rows.append({
            "scene": name, "flip": float(mean_flip),
            "flip_object": float(fmap[mask].mean()) if mask.any() else float("nan"),
            "flip_background": float(fmap[~mask].mean()) if (~mask).any() else float("nan"),
            "object_luminance_ratio": obj_ratio, "exposure": env.exposure,
            "cycles_render_s": cyc[name]["render_s"], "cycles_reused": cyc[name]["reused"],
            "renderer_frame_s": ren[name]["frame_s"], "renderer_setup_s": ren[name]["setup_s"],
        })
        if a.noise_floor:
            other = np.ascontiguousarray(display(np.load(jobs[f"{name}@seed1"]["npy"]), env.exposure))
            rows[-1]["cycles_noise_floor"] = float(flip.evaluate(ref, other, "LDR", applyMagma=False)[1])
    overall = float(np.mean([r["flip"] for r in rows]))
    total = time.perf_counter() - t_start

    lines = ["| scene | exposure | mean FLIP | FLIP object | FLIP background | object lum. ratio (ours/Cycles) "
             "| Cycles render s | renderer frame ms |" + (" Cycles noise floor |" if a.noise_floor else ""),
             "|---|---:|---:|---:|---:|---:|---:|---:|" + ("---:|" if a.noise_floor else "")]
    for r in rows:
        lines.append(f"| {r['scene']} | {r['exposure']:+g} | {r['flip']:.4f} | {r['flip_object']:.4f} "
                     f"| {r['flip_background']:.4f} | {r['object_luminance_ratio']:.3f} "
                     f"| {r['cycles_render_s']:.1f}{' (reused)' if r['cycles_reused'] else ''} "
                     f"| {1000 * r['renderer_frame_s']:.1f} |"
                     + (f" {r['cycles_noise_floor']:.4f} |" if a.noise_floor else ""))
    verdict = "meets" if overall <= FLIP_GOAL else "MISSES"
    lines.append(f"| **overall mean** | | **{overall:.4f}** | "
                 f"{np.mean([r['flip_object'] for r in rows]):.4f} | "
                 f"{np.nanmean([r['flip_background'] for r in rows]):.4f} | | | |"
                 + (f" {np.mean([r['cycles_noise_floor'] for r in rows]):.4f} |" if a.noise_floor else ""))
    blender = next((v.get("blender") for k, v in cyc.items() if not k.startswith("_")), "?")
    summary = [
        "",
        f"Goal: mean FLIP <= {FLIP_GOAL}: overall {overall:.4f} {verdict} it.",
        f"Reference: Blender {blender} Cycles CPU, {a.samples} spp, MULTI_GGX, no denoiser, 2 threads; "
        f"test: moderngl renderer on {ren['_device']} (multiple_scattering=True, 4x MSAA, "
        f"PrefilterConfig.samples={ren['_prefilter_samples']}).",
        "FLIP object / background: mean of the FLIP map over the renderer's object mask / the rest; "
        "object lum. ratio: mean linear luminance over the object mask, renderer / Cycles."
        + (" Noise floor: FLIP between Cycles seeds 0 and 1." if a.noise_floor else ""),
        f"LDR-FLIP (flip_evaluator, 67 ppd) on sRGB(clip(linear * 2^exposure)), {a.size}x{a.size}.",
        f"Time: total {total:.1f} s = Cycles {t_cycles:.1f} s (incl. Blender start-up and scene set-up) + "
        f"renderer {t_renderer:.1f} s (context, env prefilter, texture uploads, 3 frames per scene) + FLIP.",
        f"Outputs: {out}",
    ]
    text = "\n".join(lines + summary)
    print()
    print(text)
    (out / "results.md").write_text(text + "\n")
    (out / "results.json").write_text(json.dumps({"rows": rows, "overall_flip": overall, "total_s": total,
                                                  "cycles_s": t_cycles, "renderer_s": t_renderer}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
