"""Simple test and reference shapes built as Garments: the flat plane of the paper's ground-truth renders
and a UV sphere for material previews and the Cycles comparison."""

from __future__ import annotations

import numpy as np

from .garment import Garment, build_garment


def make_plane(size_m: float = 1.0, segments: int = 1, name: str = "plane") -> Garment:
    """A size_m x size_m square in the XZ plane facing +Y, UV (0,0) at (-x, +z), u along +X, v along -Z,
    so seen from above with -Z at the top of the image, UVs read like an image (v up)."""
    n = segments + 1
    s = np.linspace(0.0, 1.0, n)
    u, v = np.meshgrid(s, s, indexing="xy")
    positions = np.stack([(u - 0.5) * size_m, np.zeros_like(u), (0.5 - v) * size_m], axis=-1).reshape(-1, 3)
    uvs = np.stack([u, v], axis=-1).reshape(-1, 2)
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    normals = np.tile([0.0, 1.0, 0.0], (len(positions), 1))
    return build_garment(name, positions, normals, uvs, faces, np.zeros(len(faces), int), [name])


def make_uv_sphere(radius_m: float = 0.5, rings: int = 48, segments: int = 96, name: str = "sphere") -> Garment:
    """Latitude-longitude sphere with a UV seam at the back: u around +Y (from -Z through +X), v from the
    south pole (0) to the north pole (1)."""
    v = np.linspace(0.0, 1.0, rings + 1)
    u = np.linspace(0.0, 1.0, segments + 1)
    uu, vv = np.meshgrid(u, v, indexing="xy")
    theta = (1.0 - vv) * np.pi
    phi = (uu - 0.5) * 2 * np.pi
    d = np.stack([np.sin(theta) * np.sin(phi), np.cos(theta), -np.sin(theta) * np.cos(phi)], axis=-1).reshape(-1, 3)
    uvs = np.stack([uu, vv], axis=-1).reshape(-1, 2)
    idx = np.arange((rings + 1) * (segments + 1)).reshape(rings + 1, segments + 1)
    a, b, c, e = idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]
    # Counter-clockwise seen from outside (v grows towards the north pole, u eastwards).
    faces = np.concatenate([np.stack([a, c, b], -1).reshape(-1, 3), np.stack([a, e, c], -1).reshape(-1, 3)])
    p = d * radius_m
    area = np.linalg.norm(np.cross(p[faces[:, 1]] - p[faces[:, 0]], p[faces[:, 2]] - p[faces[:, 0]]), axis=1)
    faces = faces[area > 1e-14]                             # drop the degenerate triangles at the poles
    return build_garment(name, p, d, uvs, faces, np.zeros(len(faces), int), [name])
