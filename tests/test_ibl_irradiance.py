"""Diffuse irradiance: the GPU's cosine-convolved map against a brute-force integral on a high-contrast
studio environment (small bright softboxes), where SH9 rings; and primitives wound outward."""

import cv2
import numpy as np

from renderer.environment import equirect_directions, eval_sh9_irradiance, load_environment
from renderer.primitives import make_plane, make_uv_sphere

from conftest import ASSETS


def _brute_force(radiance, normals):
    small = cv2.resize(radiance, (128, 64), interpolation=cv2.INTER_AREA).astype(np.float64)
    d, dw = equirect_directions(64, 128)
    d, dw, small = d.reshape(-1, 3), dw.reshape(-1), small.reshape(-1, 3)
    cos = np.clip(normals @ d.T, 0, None)                      # (N, texels)
    return (cos * dw) @ small / np.pi


def test_irradiance_map_tracks_brute_force_better_than_sh9(renderer):
    env = load_environment(ASSETS / "hdri/studio_small_03_1k.hdr")
    renderer.set_environment(env)
    tex = renderer.ibl.irradiance
    w, h = tex.size
    gpu = np.frombuffer(tex.read(), np.float16).astype(np.float32).reshape(h, w, 4)[::-1, :, :3]
    d, _ = equirect_directions(h, w)
    rows = np.arange(2, h - 2, 3)
    normals = d[rows][:, ::3].reshape(-1, 3)
    reference = _brute_force(env.radiance, normals)
    gpu_values = gpu[rows][:, ::3].reshape(-1, 3)
    sh_values = eval_sh9_irradiance(env.sh_irradiance, normals)
    lum = lambda x: x @ np.array([0.2126, 0.7152, 0.0722])
    err_map = np.abs(lum(gpu_values) - lum(reference)) / np.maximum(lum(reference), 1e-3)
    err_sh = np.abs(lum(sh_values) - lum(reference)) / np.maximum(lum(reference), 1e-3)
    assert np.median(err_map) < 0.05, np.median(err_map)
    assert np.median(err_map) < 0.5 * np.median(err_sh), (np.median(err_map), np.median(err_sh))


def test_primitives_are_wound_outward():
    for g in (make_plane(1.0), make_uv_sphere(0.5)):
        p = g.positions[g.faces.astype(int)]
        face_n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
        vert_n = g.normals[g.faces.astype(int)].mean(axis=1)
        assert (np.sum(face_n * vert_n, axis=1) > 0).all(), g.name
