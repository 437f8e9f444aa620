"""Blender Cycles reference renderer for the PBR comparison benchmark.

Run INSIDE the bpy venv (never the project venv):

    .venv-bpy/bin/python tests/benchmarks/cycles_render_scene.py scene.json [-o out.npy]

Writes the render as linear radiance, float32 H x W x 3 ``.npy``, row 0 = top
of the image.  Output path: ``-o`` if given, else ``scene["output"]``, else
``scene.json`` with the suffix replaced by ``.npy``.  Relative paths in the
JSON are resolved against the JSON file's folder.  A last stdout line
``CYCLES_RENDER_DONE {json}`` reports the output path and timings.

Scene JSON (renderer coordinates: Y up, right-handed, metres)::

    {"mesh_obj": "plane.obj",
     "camera": {"position": [x,y,z], "target": [x,y,z], "up": [0,1,0],
                "yfov_deg": 45.0},
     "width": 256, "height": 256,
     "environment": {"path": "env.hdr", "rotation_deg": 0.0, "strength": 1.0},
     "material": {"albedo": "a.png", "normal": "n.png", "roughness": "r.png",
                  "metallic": "m.png", "uv_scale": [1.0, 1.0]},
     "samples": 64, "seed": 0,
     # optional, defaults shown:
     "threads": 2, "denoise": false, "max_bounces": 8,
     "distribution": "GGX", "filter_width": 1.5, "output": "..."}

Render settings: Cycles, CPU, ``threads`` fixed threads (2), exactly
``samples`` samples per pixel (adaptive sampling OFF), denoiser OFF unless
``"denoise": true`` (then OpenImageDenoise), view transform Standard (the .npy
is scene-linear anyway, read from a 32-bit float EXR, so the view transform
never touches it), film not transparent, default Blackman-Harris pixel filter
of width 1.5 px, no clamping (direct and indirect clamp 0), Filter Glossy 0
(blur_glossy, default 1.0 in Blender, would bias glossy paths), max_bounces 8
(diffuse 4, glossy 4).  Material: Principled BSDF, base colour texture sRGB,
roughness / metallic textures Non-Color, tangent-space Normal Map node on the
OBJ's UV map (MikkTSpace tangents), IOR 1.5, Specular IOR Level 0.5 (-> F0
0.04), coat / sheen / subsurface / transmission / emission 0, Diffuse
Roughness 0 (Lambert), microfacet distribution single-scatter "GGX" (Blender's
default is "MULTI_GGX"; set "distribution" to change).  UVs multiplied by
uv_scale via a Mapping node, textures REPEAT, Linear interpolation.

Conventions VERIFIED (tests/benchmarks/verify_cycles_conventions.py, bpy
5.0.1, all passed; rerun it after any change here):

1. OBJ import ``bpy.ops.wm.obj_import(forward_axis='NEGATIVE_Z', up_axis='Y')``
   maps an OBJ vertex (x, y, z) to Blender (x, -z, y) (to float32 precision),
   normals likewise; UVs are kept unchanged.
2. Blender's equirect Environment Texture, for its input vector c (Blender,
   Z up), samples u = 0.5 - atan2(c.y, c.x) / (2 pi)  (u = 0 = left column of
   the file), v_from_top = acos(c.z) / pi: the image centre faces Blender +X
   (NOT u = 0.5 + atan2(c.y, -c.x) / (2 pi), which is 180 deg off).  The
   world therefore feeds the node c = Rz(-90 deg - rotation_deg) b (Mapping
   node, POINT, Euler Z), b = Blender ray direction (Texture Coordinate
   "Generated").  This reproduces the renderer's u = 0.5 + atan2(d.x, -d.z) /
   (2 pi), v = acos(d.y) / pi with d' = R_y(-rotation) d.  Checked with a
   hand-written .hdr (numpy RGBE writer, row 0 = top) whose texels encode
   (u, v) as colour, cameras looking along +-X, +-Y, +-Z and 2 oblique
   directions, rotation 0, +30, -75 deg, against each pixel's predicted
   (u, v): max error 0.002 (= RGBE quantisation); plus a 32x16 random env
   compared with a numpy bilinear lookup whose texel centres are at
   ((i + .5) / W, (j + .5) / H), u wrapping: mean abs error 4e-5, so there is
   no half-texel offset.  Within one texel row of the poles it is untested.
3. Camera: pinhole, vertical FOV = yfov_deg (sensor_fit VERTICAL, also for
   non-square images: checked at 48x32), ray of pixel (row i, col j) through
   ((j + .5) / W, (i + .5) / H) of the GL image plane; right = f x up.
4. Readback: row 0 of the .npy is the top of the image.
5. Textures: UV (0, 0) samples the PNG's bottom-left corner (v = 1 -> top
   row, u = 0 -> left column), i.e. the GL side must sample the file's top
   row at v = 1 (flip on upload or sample 1 - v).
6. Normal map: a texel (0.5 + 0.5 sin t, 0.5, cos t) tilts the normal toward
   +U (tangent), (0.5, 0.5 + 0.5 sin t, cos t) toward +V: OpenGL convention
   (+Y = +V), checked with a mirror plane reflecting the (u, v) env.
7. Radiance scale: background = env texel * strength exactly; white mirror
   (metallic 1, roughness 0) under constant env L reflects L exactly; white
   rough (roughness 1) dielectric returns 0.972 L with single-scatter GGX
   (energy loss of single-scatter GGX; "MULTI_GGX" would be ~1.0).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import bpy  # noqa: E402  (only exists inside .venv-bpy)
from mathutils import Matrix, Vector  # noqa: E402


def gl_to_blender(v):
    """Renderer (Y-up) vector -> Blender (Z-up) vector: (x, y, z) -> (x, -z, y)."""
    x, y, z = (float(c) for c in v)
    return Vector((x, -z, y))


def _resolve(p: str, base: Path) -> str:
    q = Path(p)
    if not q.is_absolute():
        q = base / q
    return str(q.resolve())


def reset_scene():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    return bpy.context.scene


def setup_render(scene, cfg: dict):
    r = scene.render
    r.engine = "CYCLES"
    r.resolution_x = int(cfg["width"])
    r.resolution_y = int(cfg["height"])
    r.resolution_percentage = 100
    r.pixel_aspect_x = r.pixel_aspect_y = 1.0
    r.film_transparent = False
    r.threads_mode = "FIXED"
    r.threads = int(cfg.get("threads", 2))
    r.use_persistent_data = False
    c = scene.cycles
    c.device = "CPU"
    c.samples = int(cfg["samples"])
    c.seed = int(cfg.get("seed", 0))
    c.use_animated_seed = False
    c.use_adaptive_sampling = False
    c.use_denoising = bool(cfg.get("denoise", False))
    if c.use_denoising:
        c.denoiser = "OPENIMAGEDENOISE"
    c.sample_clamp_direct = 0.0
    c.sample_clamp_indirect = 0.0
    c.blur_glossy = 0.0
    mb = int(cfg.get("max_bounces", 8))
    c.max_bounces = mb
    c.diffuse_bounces = min(4, mb)
    c.glossy_bounces = min(4, mb)
    c.transmission_bounces = min(8, mb)
    c.transparent_max_bounces = min(8, mb)
    c.volume_bounces = 0
    c.pixel_filter_type = "BLACKMAN_HARRIS"
    c.filter_width = float(cfg.get("filter_width", 1.5))
    v = scene.view_settings
    scene.display_settings.display_device = "sRGB"
    v.view_transform = "Standard"
    v.look = "None"
    v.exposure = 0.0
    v.gamma = 1.0
    im = r.image_settings
    im.media_type = "IMAGE"
    im.file_format = "OPEN_EXR"
    im.color_mode = "RGB"
    im.color_depth = "32"
    im.exr_codec = "ZIP"


def setup_camera(scene, cam_cfg: dict):
    cam_data = bpy.data.cameras.new("Camera")
    cam_data.type = "PERSP"
    cam_data.sensor_fit = "VERTICAL"
    cam_data.angle_y = math.radians(float(cam_cfg["yfov_deg"]))
    cam_data.shift_x = cam_data.shift_y = 0.0
    cam_data.clip_start = float(cam_cfg.get("znear", 0.01))
    cam_data.clip_end = float(cam_cfg.get("zfar", 1000.0))
    cam = bpy.data.objects.new("Camera", cam_data)
    scene.collection.objects.link(cam)
    scene.camera = cam
    pos = gl_to_blender(cam_cfg["position"])
    tgt = gl_to_blender(cam_cfg["target"])
    up = gl_to_blender(cam_cfg.get("up", [0.0, 1.0, 0.0]))
    f = (tgt - pos).normalized()
    rgt = f.cross(up).normalized()
    u = rgt.cross(f)
    # Blender camera: local -Z forward, +Y up, +X right.
    m = Matrix.Identity(4)
    for i in range(3):
        m[i][0] = rgt[i]
        m[i][1] = u[i]
        m[i][2] = -f[i]
        m[i][3] = pos[i]
    cam.matrix_world = m
    return cam


def setup_world(scene, env_cfg: dict, base: Path):
    world = bpy.data.worlds.new("World")
    scene.world = world
    nt = world.node_tree
    nt.nodes.clear()
    coord = nt.nodes.new("ShaderNodeTexCoord")
    mapping = nt.nodes.new("ShaderNodeMapping")
    mapping.vector_type = "POINT"
    # Node input = Rz(-90deg - rotation) b, b = Blender world direction; see
    # the docstring (verified by verify_cycles_conventions.py).
    rot = float(env_cfg.get("rotation_deg", 0.0))
    mapping.inputs["Rotation"].default_value = (0.0, 0.0, math.radians(-90.0 - rot))
    env = nt.nodes.new("ShaderNodeTexEnvironment")
    env.image = bpy.data.images.load(_resolve(env_cfg["path"], base), check_existing=True)
    env.image.colorspace_settings.name = "Linear Rec.709"
    env.projection = "EQUIRECTANGULAR"
    env.interpolation = env_cfg.get("interpolation", "Linear")
    bg = nt.nodes.new("ShaderNodeBackground")
    bg.inputs["Strength"].default_value = float(env_cfg.get("strength", 1.0))
    out = nt.nodes.new("ShaderNodeOutputWorld")
    nt.links.new(coord.outputs["Generated"], mapping.inputs["Vector"])
    nt.links.new(mapping.outputs["Vector"], env.inputs["Vector"])
    nt.links.new(env.outputs["Color"], bg.inputs["Color"])
    nt.links.new(bg.outputs["Background"], out.inputs["Surface"])
    return world


def _tex(nt, path, colorspace, vec_socket):
    t = nt.nodes.new("ShaderNodeTexImage")
    t.image = bpy.data.images.load(path, check_existing=True)
    t.image.colorspace_settings.name = colorspace
    t.image.alpha_mode = "NONE"
    t.extension = "REPEAT"
    t.interpolation = "Linear"
    nt.links.new(vec_socket, t.inputs["Vector"])
    return t


def make_material(mat_cfg: dict, base: Path, uv_map: str, distribution: str = "GGX"):
    mat = bpy.data.materials.new("PBR")
    nt = mat.node_tree
    nt.nodes.clear()
    p = nt.nodes.new("ShaderNodeBsdfPrincipled")
    p.distribution = distribution
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    out.target = "ALL"
    nt.links.new(p.outputs["BSDF"], out.inputs["Surface"])
    for name, val in [("IOR", 1.5), ("Specular IOR Level", 0.5), ("Alpha", 1.0),
                      ("Diffuse Roughness", 0.0), ("Subsurface Weight", 0.0),
                      ("Transmission Weight", 0.0), ("Coat Weight", 0.0),
                      ("Sheen Weight", 0.0), ("Emission Strength", 0.0),
                      ("Anisotropic", 0.0), ("Thin Film Thickness", 0.0)]:
        p.inputs[name].default_value = val
    p.inputs["Specular Tint"].default_value = (1.0, 1.0, 1.0, 1.0)
    if "sheen_color" in mat_cfg:
        # KHR_materials_sheen as Blender's glTF importer maps it: weight 1, the colour as the tint
        p.inputs["Sheen Weight"].default_value = 1.0
        p.inputs["Sheen Tint"].default_value = tuple(float(c) for c in mat_cfg["sheen_color"]) + (1.0,)
        p.inputs["Sheen Roughness"].default_value = float(mat_cfg["sheen_roughness"])

    uv = nt.nodes.new("ShaderNodeUVMap")
    uv.uv_map = uv_map
    mapping = nt.nodes.new("ShaderNodeMapping")
    mapping.vector_type = "POINT"
    su, sv = (float(s) for s in mat_cfg.get("uv_scale", [1.0, 1.0]))
    mapping.inputs["Scale"].default_value = (su, sv, 1.0)
    nt.links.new(uv.outputs["UV"], mapping.inputs["Vector"])
    vec = mapping.outputs["Vector"]

    if "albedo" in mat_cfg:
        t = _tex(nt, _resolve(mat_cfg["albedo"], base), "sRGB", vec)
        nt.links.new(t.outputs["Color"], p.inputs["Base Color"])
    if "roughness" in mat_cfg:
        t = _tex(nt, _resolve(mat_cfg["roughness"], base), "Non-Color", vec)
        sep = nt.nodes.new("ShaderNodeSeparateColor")
        nt.links.new(t.outputs["Color"], sep.inputs["Color"])
        nt.links.new(sep.outputs["Red"], p.inputs["Roughness"])
    elif "roughness_value" in mat_cfg:
        p.inputs["Roughness"].default_value = float(mat_cfg["roughness_value"])
    if "metallic" in mat_cfg:
        t = _tex(nt, _resolve(mat_cfg["metallic"], base), "Non-Color", vec)
        sep = nt.nodes.new("ShaderNodeSeparateColor")
        nt.links.new(t.outputs["Color"], sep.inputs["Color"])
        nt.links.new(sep.outputs["Red"], p.inputs["Metallic"])
    elif "metallic_value" in mat_cfg:
        p.inputs["Metallic"].default_value = float(mat_cfg["metallic_value"])
    if "albedo_value" in mat_cfg:
        p.inputs["Base Color"].default_value = tuple(mat_cfg["albedo_value"]) + (1.0,)
    if "normal" in mat_cfg:
        t = _tex(nt, _resolve(mat_cfg["normal"], base), "Non-Color", vec)
        nm = nt.nodes.new("ShaderNodeNormalMap")
        nm.space = "TANGENT"
        nm.uv_map = uv_map
        nm.inputs["Strength"].default_value = 1.0
        nt.links.new(t.outputs["Color"], nm.inputs["Color"])
        nt.links.new(nm.outputs["Normal"], p.inputs["Normal"])
    return mat


def import_obj(path: str):
    before = set(bpy.data.objects)
    bpy.ops.wm.obj_import(filepath=path, forward_axis="NEGATIVE_Z", up_axis="Y",
                          global_scale=1.0, use_split_objects=False,
                          use_split_groups=False, validate_meshes=False)
    return [o for o in bpy.data.objects if o not in before and o.type == "MESH"]


def render_to_array(scene) -> np.ndarray:
    """Render the scene; return float32 HxWx3 linear radiance, row 0 = top."""
    with tempfile.TemporaryDirectory() as td:
        path = os.path.join(td, "render.exr")
        scene.render.filepath = path
        bpy.ops.render.render(write_still=True)
        img = bpy.data.images.load(path)
        img.colorspace_settings.name = "Linear Rec.709"
        w, h = img.size
        ch = img.channels
        buf = np.empty(w * h * ch, dtype=np.float32)
        img.pixels.foreach_get(buf)
        bpy.data.images.remove(img)
    arr = buf.reshape(h, w, ch)[::-1, :, :3]  # Blender images are bottom-up
    return np.ascontiguousarray(arr, dtype=np.float32)


def build_scene(cfg: dict, base: Path):
    scene = reset_scene()
    setup_render(scene, cfg)
    setup_camera(scene, cfg["camera"])
    setup_world(scene, cfg["environment"], base)
    if cfg.get("mesh_obj"):
        objs = import_obj(_resolve(cfg["mesh_obj"], base))
        if not objs:
            raise RuntimeError(f"no mesh imported from {cfg['mesh_obj']}")
        for o in objs:
            uvs = o.data.uv_layers
            if len(uvs) == 0:
                raise RuntimeError(f"{o.name}: OBJ has no UVs")
            mat = make_material(cfg.get("material", {}), base, uvs[0].name,
                                cfg.get("distribution", "GGX"))
            o.data.materials.clear()
            o.data.materials.append(mat)
            for poly in o.data.polygons:
                poly.material_index = 0
    return scene


def render_scene(cfg: dict, base: Path | str = ".") -> tuple[np.ndarray, dict]:
    base = Path(base)
    t0 = time.perf_counter()
    scene = build_scene(cfg, base)
    t1 = time.perf_counter()
    img = render_to_array(scene)
    t2 = time.perf_counter()
    return img, {"setup_s": t1 - t0, "render_s": t2 - t1}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("scene_json")
    ap.add_argument("-o", "--out", default=None)
    args = ap.parse_args(argv)
    sj = Path(args.scene_json).resolve()
    cfg = json.loads(sj.read_text())
    base = sj.parent
    out = args.out or (cfg.get("output") and _resolve(cfg["output"], base)) or str(sj.with_suffix(".npy"))
    img, times = render_scene(cfg, base)
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    np.save(out, img)
    info = {"output": str(out), "shape": list(img.shape), **times,
            "blender": bpy.app.version_string, "samples": cfg["samples"]}
    print("CYCLES_RENDER_DONE " + json.dumps(info), flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
