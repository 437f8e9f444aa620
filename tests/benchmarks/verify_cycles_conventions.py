"""Checks the coordinate / equirect / camera / UV / normal-map conventions of
cycles_render_scene.py against the renderer's conventions.

Run INSIDE the bpy venv:  .venv-bpy/bin/python tests/benchmarks/verify_cycles_conventions.py [workdir]

Renderer conventions (Y up, right-handed):
  equirect: u = 0.5 + atan2(d.x, -d.z) / (2 pi), v = acos(d.y) / pi (v=0 = top row),
  rotation: lookup direction d' = R_y(-rotation) d.
The test environment is a hand-written Radiance .hdr (row 0 of the file = top,
written with numpy, independent of Blender) whose texel (row, col) has colour
R = u, G = v of the texel centre, B = 0.99.  Rendering the background and
reading back R, G per pixel gives the (u, v) Blender looked up; that is
compared with the (u, v) predicted from the GL pinhole camera ray of each
pixel centre.  Prints PASS/FAIL lines and exits non-zero on failure.
"""
from __future__ import annotations

import math
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import cycles_render_scene as crs  # noqa: E402
import bpy  # noqa: E402

FAIL = []


def check(name, ok, detail=""):
    print(("PASS " if ok else "FAIL ") + name + (" :: " + detail if detail else ""), flush=True)
    if not ok:
        FAIL.append(name)


# ---------------------------------------------------------------- helpers
def write_hdr_flat(path, img):
    """Minimal uncompressed Radiance RGBE writer; img HxWx3 float, row 0 = top."""
    img = np.asarray(img, dtype=np.float64)
    h, w, _ = img.shape
    m = img.max(axis=2)
    mant, ex = np.frexp(m)
    scale = np.where(m > 1e-32, mant * 256.0 / np.maximum(m, 1e-32), 0.0)
    rgbe = np.zeros((h, w, 4), dtype=np.uint8)
    rgbe[..., :3] = np.clip(np.round(img * scale[..., None]), 0, 255).astype(np.uint8)
    rgbe[..., 3] = np.where(m > 1e-32, ex + 128, 0).astype(np.uint8)
    with open(path, "wb") as f:
        f.write(b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n")
        f.write(f"-Y {h} +X {w}\n".encode())
        f.write(rgbe.tobytes())


def gl_equirect_uv(d, rotation_deg=0.0):
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    a = math.radians(-rotation_deg)  # d' = R_y(-rot) d
    ca, sa = math.cos(a), math.sin(a)
    x = ca * d[..., 0] + sa * d[..., 2]
    y = d[..., 1]
    z = -sa * d[..., 0] + ca * d[..., 2]
    u = 0.5 + np.arctan2(x, -z) / (2 * math.pi)
    v = np.arccos(np.clip(y, -1, 1)) / math.pi
    return u % 1.0, v


def gl_camera_rays(cam, w, h):
    pos = np.array(cam["position"], float)
    tgt = np.array(cam["target"], float)
    up = np.array(cam.get("up", [0, 1, 0]), float)
    f = tgt - pos
    f /= np.linalg.norm(f)
    r = np.cross(f, up)
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    t = math.tan(math.radians(cam["yfov_deg"]) / 2)
    j = (np.arange(w) + 0.5) / w * 2 - 1
    i = 1 - (np.arange(h) + 0.5) / h * 2
    X, Y = np.meshgrid(j * t * w / h, i * t)
    d = f + X[..., None] * r + Y[..., None] * u
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def compare_uv(img, u_pred, v_pred, ew, eh, tol):
    ur, vr = img[..., 0], img[..., 1]
    du = (ur - u_pred + 0.5) % 1.0 - 0.5
    dv = vr - v_pred
    # bilinear filtering blends across the u seam; u is degenerate at the poles
    mask = (np.minimum(u_pred, 1 - u_pred) > 2.0 / ew) & (v_pred > 2.0 / eh) & (v_pred < 1 - 2.0 / eh)
    if mask.sum() == 0:
        return True, "no valid pixels"
    e = np.maximum(np.abs(du[mask]) * np.sin(np.pi * v_pred[mask]), np.abs(dv[mask]))
    return bool(e.max() < tol), f"max_err={e.max():.4f} median={np.median(e):.4f} n={int(mask.sum())}"


# ---------------------------------------------------------------- tests
def test_obj_import(wd: Path):
    obj = wd / "tri.obj"
    obj.write_text("v 1 2 3\nv -4 5 -6\nv 7 -8 9\n"
                   "vt 0.1 0.2\nvt 0.3 0.7\nvt 0.9 0.4\n"
                   "vn 0 0.6 0.8\n"
                   "f 1/1/1 2/2/1 3/3/1\n")
    crs.reset_scene()
    objs = crs.import_obj(str(obj))
    o = objs[0]
    me = o.data
    mw = o.matrix_world
    got = np.array([list(mw @ v.co) for v in me.vertices])
    exp = np.array([[1, -3, 2], [-4, 6, 5], [7, -9, -8]], float)
    # vertex order may be preserved; compare as sets
    ok = all(np.min(np.linalg.norm(got - e, axis=1)) < 1e-5 for e in exp)
    check("OBJ (x,y,z) -> Blender (x,-z,y)", ok, f"got {got.tolist()}")
    n_exp = np.array([0, -0.8, 0.6])
    ns = np.array([list((mw.to_3x3() @ cn.vector).normalized()) for cn in me.corner_normals])
    check("OBJ normal (0,.6,.8) -> Blender (0,-.8,.6)", np.allclose(ns, n_exp, atol=1e-3), f"{ns.tolist()}")
    uvs = sorted(tuple(round(c, 5) for c in d.uv) for d in me.uv_layers[0].data)
    check("OBJ UVs unchanged", uvs == sorted([(0.1, 0.2), (0.3, 0.7), (0.9, 0.4)]), str(uvs))


def make_uv_env(wd: Path, ew=512, eh=256):
    u = (np.arange(ew) + 0.5) / ew
    v = (np.arange(eh) + 0.5) / eh
    U, V = np.meshgrid(u, v)
    env = np.stack([U, V, np.full_like(U, 0.99)], -1)
    p = wd / "uv_env.hdr"
    write_hdr_flat(p, env)
    return p


def bg_scene(env_path, cam, w, h, rot=0.0):
    return {"mesh_obj": None, "camera": cam, "width": w, "height": h,
            "environment": {"path": str(env_path), "rotation_deg": rot, "strength": 1.0},
            "samples": 4, "seed": 0, "filter_width": 0.01}


def test_environment(wd: Path):
    ew, eh = 512, 256
    env = make_uv_env(wd, ew, eh)
    w, h = 48, 32
    dirs = {"-Z": ([0, 0, -1], [0, 1, 0]), "+Z": ([0, 0, 1], [0, 1, 0]),
            "+X": ([1, 0, 0], [0, 1, 0]), "-X": ([-1, 0, 0], [0, 1, 0]),
            "+Y": ([0, 1, 0], [0, 0, -1]), "-Y": ([0, -1, 0], [0, 0, 1]),
            "oblique1": ([0.3, 0.5, -0.8], [0, 1, 0]), "oblique2": ([-0.7, -0.4, 0.2], [0, 1, 0])}
    for rot in (0.0, 30.0, -75.0):
        for name, (fwd, up) in dirs.items():
            cam = {"position": [0.2, 0.1, -0.3], "target": list(np.add([0.2, 0.1, -0.3], fwd)),
                   "up": up, "yfov_deg": 50.0}
            img, _ = crs.render_scene(bg_scene(env, cam, w, h, rot), wd)
            up_, vp_ = gl_equirect_uv(gl_camera_rays(cam, w, h), rot)
            ok, det = compare_uv(img, up_, vp_, ew, eh, tol=0.01)
            check(f"env+camera looking {name}, rotation {rot:+.0f}", ok, det)
    # centre pixel of camera looking -Z at rotation 0 sees the image centre
    cam = {"position": [0, 0, 0], "target": [0, 0, -1], "up": [0, 1, 0], "yfov_deg": 10.0}
    img, _ = crs.render_scene(bg_scene(env, cam, 15, 15), wd)
    c = img[7, 7, :2]
    check("-Z sees image centre (u,v)=(0.5,0.5)", np.allclose(c, 0.5, atol=0.01), str(c))
    cam = {"position": [0, 0, 0], "target": [0, 1, 0], "up": [0, 0, -1], "yfov_deg": 10.0}
    img, _ = crs.render_scene(bg_scene(env, cam, 16, 16), wd)
    check("+Y sees the top row (v~0)", img[..., 1].mean() < 0.03, str(img[..., 1].mean()))


def bilinear_equirect(env, u, v):
    """GL-side reference lookup: texel centres at ((i+.5)/W, (j+.5)/H), u wraps, v clamps."""
    h, w, _ = env.shape
    x = u * w - 0.5
    y = v * h - 0.5
    x0 = np.floor(x).astype(int)
    y0 = np.floor(y).astype(int)
    fx = (x - x0)[..., None]
    fy = (y - y0)[..., None]
    xa, xb = x0 % w, (x0 + 1) % w
    ya, yb = np.clip(y0, 0, h - 1), np.clip(y0 + 1, 0, h - 1)
    return ((1 - fy) * ((1 - fx) * env[ya, xa] + fx * env[ya, xb])
            + fy * ((1 - fx) * env[yb, xa] + fx * env[yb, xb]))


def test_env_texel_alignment(wd: Path):
    """Sub-texel check: a coarse random env (32x16, values exact in RGBE),
    bilinear lookup; a half-texel offset would give errors ~0.1."""
    rng = np.random.default_rng(1)
    ew, eh = 32, 16
    env = np.empty((eh, ew, 3))
    env[..., :2] = rng.integers(0, 240, size=(eh, ew, 2)) / 256.0
    env[..., 2] = 253 / 256.0  # keeps the shared exponent fixed -> exact values
    p = wd / "rand_env.hdr"
    write_hdr_flat(p, env)
    w, h = 64, 48
    for rot in (0.0, 30.0):
        for fwd in ([0, 0.3, -1], [1, -0.2, 0.4], [-0.5, 0.1, 0.8]):
            cam = {"position": [0, 0, 0], "target": fwd, "up": [0, 1, 0], "yfov_deg": 60.0}
            img, _ = crs.render_scene(bg_scene(p, cam, w, h, rot), wd)
            u, v = gl_equirect_uv(gl_camera_rays(cam, w, h), rot)
            pred = bilinear_equirect(env, u, v)
            mask = (v > 1.0 / eh) & (v < 1 - 1.0 / eh)
            err = np.abs(img[..., :2] - pred[..., :2])[mask]
            check(f"env texel alignment (bilinear, texel centres at +0.5) fwd={fwd} rot={rot:+.0f}",
                  err.max() < 0.02 and err.mean() < 1e-3, f"max_err={err.max():.4f} mean={err.mean():.5f}")


def write_png(path, arr, colorspace="Non-Color"):
    """arr HxWx3 in [0,1], row 0 = top; saved via bpy as 8-bit PNG."""
    h, w, _ = arr.shape
    img = bpy.data.images.new("tmp_png", w, h, alpha=True)
    img.colorspace_settings.name = colorspace
    rgba = np.concatenate([arr[::-1], np.ones((h, w, 1))], -1).astype(np.float32)
    img.pixels.foreach_set(rgba.ravel())
    img.filepath_raw = str(path)
    img.file_format = "PNG"
    img.save()
    bpy.data.images.remove(img)


def write_plane_obj(path, size=1.0):
    """Plane y=0, normal +Y; u along +X, v along -Z (uv (0,0) at x=-s/2, z=+s/2)."""
    s = size / 2
    Path(path).write_text(
        f"v {-s} 0 {s}\nv {s} 0 {s}\nv {s} 0 {-s}\nv {-s} 0 {-s}\n"
        "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 1 0\n"
        "f 1/1/1 2/2/1 3/3/1 4/4/1\n")


def test_uv_and_normal_map(wd: Path):
    plane = wd / "plane.obj"
    write_plane_obj(plane)
    # albedo: top half of the PNG red, bottom half green, left quarter blue tint
    a = np.zeros((64, 64, 3))
    a[:32, :, 0] = 1.0
    a[32:, :, 1] = 1.0
    a[:, :16, 2] = 1.0
    write_png(wd / "albedo_tb.png", a, "sRGB")
    white = np.ones((4, 4, 3))
    write_png(wd / "flat_n.png", np.broadcast_to([0.5, 0.5, 1.0], (4, 4, 3)).copy())
    write_png(wd / "one.png", white)
    write_png(wd / "zero.png", np.zeros((4, 4, 3)))
    const_env = wd / "white_env.hdr"
    write_hdr_flat(const_env, np.full((8, 16, 3), 0.9))
    cam_down = {"position": [0, 2, 0], "target": [0, 0, 0], "up": [0, 0, -1], "yfov_deg": 20.0}
    sc = {"mesh_obj": str(plane), "camera": cam_down, "width": 32, "height": 32,
          "environment": {"path": str(const_env), "rotation_deg": 0, "strength": 1},
          "material": {"albedo": str(wd / "albedo_tb.png"), "normal": str(wd / "flat_n.png"),
                       "roughness": str(wd / "one.png"), "metallic": str(wd / "zero.png")},
          "samples": 16, "seed": 0, "filter_width": 0.01}
    img, _ = crs.render_scene(sc, wd)
    # camera looks down with image-up = -Z = +V: image top rows are at v ~ 1
    top, bot = img[10, 16], img[21, 16]
    check("UV v=1 samples the PNG's top row", top[0] > 3 * top[1] and bot[1] > 3 * bot[0],
          f"top={top} bottom={bot}")
    left, right = img[16, 2], img[16, 29]
    check("UV u=0 samples the PNG's left column", left[2] > 3 * right[2], f"left={left} right={right}")

    # normal map: mirror plane, tilt normal by theta toward +U (= +X) or +V (= -Z)
    env = make_uv_env(wd)
    th = math.radians(15)
    for name, col, n_gl in [
        ("+U", [0.5 + 0.5 * math.sin(th), 0.5, 0.5 + 0.5 * math.cos(th)], [math.sin(th), math.cos(th), 0]),
        ("+V", [0.5, 0.5 + 0.5 * math.sin(th), 0.5 + 0.5 * math.cos(th)], [0, math.cos(th), -math.sin(th)]),
    ]:
        write_png(wd / f"n_{name[1]}.png", np.broadcast_to(col, (4, 4, 3)).copy())
        sc = {"mesh_obj": str(plane), "camera": dict(cam_down, yfov_deg=2.0), "width": 8, "height": 8,
              "environment": {"path": str(env), "rotation_deg": 0, "strength": 1},
              "material": {"albedo": str(wd / "one.png"), "normal": str(wd / f"n_{name[1]}.png"),
                           "roughness": str(wd / "zero.png"), "metallic": str(wd / "one.png")},
              "samples": 4, "seed": 0, "filter_width": 0.01}
        img, _ = crs.render_scene(sc, wd)
        n = np.array(n_gl)
        n /= np.linalg.norm(n)
        d = np.array([0, -1.0, 0])
        r = d - 2 * d.dot(n) * n
        up_, vp_ = gl_equirect_uv(r[None], 0.0)
        got = img[3:5, 3:5, :2].mean((0, 1))
        # 8-bit normal map quantisation -> allow 0.01
        ok = abs(got[0] - up_[0]) < 0.01 and abs(got[1] - vp_[0]) < 0.01
        check(f"tangent normal map tilt toward {name} (OpenGL +Y=+V)", ok,
              f"got uv={got} predicted=({up_[0]:.4f},{vp_[0]:.4f})")


def test_radiance_scale(wd: Path):
    """Furnace: constant env L=0.5, strength 2 -> background 1.0; a white mirror
    (metallic 1, roughness 0) reflects exactly 1.0; white rough dielectric ~1.0."""
    plane = wd / "plane.obj"
    write_plane_obj(plane)
    write_png(wd / "one.png", np.ones((4, 4, 3)))
    write_png(wd / "zero.png", np.zeros((4, 4, 3)))
    write_png(wd / "flat_n.png", np.broadcast_to([0.5, 0.5, 1.0], (4, 4, 3)).copy())
    env = wd / "half_env.hdr"
    write_hdr_flat(env, np.full((8, 16, 3), 0.5))
    cam = {"position": [0, 1, 1], "target": [0, 0, 0], "up": [0, 1, 0], "yfov_deg": 10.0}
    for name, rough, metal, tol in [("mirror", "zero.png", "one.png", 0.01),
                                     ("rough white dielectric", "one.png", "zero.png", 0.05)]:
        sc = {"mesh_obj": str(plane), "camera": cam, "width": 16, "height": 16,
              "environment": {"path": str(env), "rotation_deg": 0, "strength": 2.0},
              "material": {"albedo": str(wd / "one.png"), "normal": str(wd / "flat_n.png"),
                           "roughness": str(wd / rough), "metallic": str(wd / metal)},
              "samples": 64, "seed": 0}
        img, _ = crs.render_scene(sc, wd)
        m = img[4:12, 4:12].mean((0, 1))
        check(f"furnace {name}: radiance 1.0", np.all(np.abs(m - 1.0) < tol), str(m))
    sc = bg_scene(env, cam, 8, 8)
    sc["environment"]["strength"] = 2.0
    img, _ = crs.render_scene(sc, wd)
    check("background radiance = env * strength (no exposure/tonemap)",
          np.allclose(img, 1.0, atol=0.01), f"{img.mean((0, 1))}")


def main():
    wd = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="cycles_verify_"))
    wd.mkdir(parents=True, exist_ok=True)
    test_obj_import(wd)
    test_environment(wd)
    test_env_texel_alignment(wd)
    test_uv_and_normal_map(wd)
    test_radiance_scale(wd)
    print(f"{len(FAIL)} failed: {FAIL}" if FAIL else "ALL PASSED", flush=True)
    sys.exit(1 if FAIL else 0)


if __name__ == "__main__":
    main()
