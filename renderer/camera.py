"""Cameras as plain matrices (numpy, column-vector convention, GL clip space). The viewport's orbit camera
and the paper's fixed orthographic top view are both just a Camera."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np


@dataclass
class Camera:
    position: np.ndarray
    target: np.ndarray
    up: np.ndarray
    yfov_deg: float = 35.0
    orthographic: bool = False
    ortho_height: float = 1.0      # world-space height of the view for orthographic cameras
    near: float = 0.01
    far: float = 100.0
    window: tuple[float, float, float, float] | None = None   # (x0, y0, x1, y1) of the full view in NDC

    def subwindow(self, x0: float, y0: float, x1: float, y1: float) -> "Camera":
        """The same camera showing only part of its view, (x0, y0)-(x1, y1) in NDC, stretched over the whole
        target: a crop rendered at full resolution (the synthetic-data builder's crops, a zoomed inset)."""
        if not (x1 > x0 and y1 > y0):
            raise ValueError(f"empty camera window {(x0, y0, x1, y1)}")
        if self.window is not None:            # a window of a window: compose into the full view's NDC
            wx0, wy0, wx1, wy1 = self.window
            sx, sy = (wx1 - wx0) / 2, (wy1 - wy0) / 2
            x0, x1 = wx0 + (x0 + 1) * sx, wx0 + (x1 + 1) * sx
            y0, y1 = wy0 + (y0 + 1) * sy, wy0 + (y1 + 1) * sy
        return replace(self, window=(float(x0), float(y0), float(x1), float(y1)))

    @property
    def forward(self) -> np.ndarray:
        f = np.asarray(self.target, float) - np.asarray(self.position, float)
        return f / np.linalg.norm(f)

    def view_matrix(self) -> np.ndarray:
        return look_at(self.position, self.target, self.up)

    def projection_matrix(self, aspect: float) -> np.ndarray:
        if self.orthographic:
            h = self.ortho_height / 2
            m = orthographic(-h * aspect, h * aspect, -h, h, self.near, self.far)
        else:
            m = perspective(self.yfov_deg, aspect, self.near, self.far)
        if self.window is not None:
            x0, y0, x1, y1 = self.window
            crop = np.eye(4)
            crop[0, 0], crop[0, 3] = 2 / (x1 - x0), -(x1 + x0) / (x1 - x0)
            crop[1, 1], crop[1, 3] = 2 / (y1 - y0), -(y1 + y0) / (y1 - y0)
            m = crop @ m
        return m

    def view_projection(self, aspect: float) -> np.ndarray:
        return self.projection_matrix(aspect) @ self.view_matrix()


def look_at(eye, target, up) -> np.ndarray:
    eye, target, up = (np.asarray(a, np.float64) for a in (eye, target, up))
    f = target - eye
    f /= np.linalg.norm(f)
    s = np.cross(f, up)
    if np.linalg.norm(s) < 1e-9:                      # looking along up: pick another up
        s = np.cross(f, [0.0, 0.0, -1.0] if abs(f[1]) > 0.9 else [0.0, 1.0, 0.0])
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ eye
    return m


def perspective(yfov_deg: float, aspect: float, near: float, far: float) -> np.ndarray:
    t = 1.0 / np.tan(np.radians(yfov_deg) / 2)
    m = np.zeros((4, 4))
    m[0, 0], m[1, 1] = t / aspect, t
    m[2, 2], m[2, 3] = (far + near) / (near - far), 2 * far * near / (near - far)
    m[3, 2] = -1.0
    return m


def orthographic(left, right, bottom, top, near, far) -> np.ndarray:
    m = np.eye(4)
    m[0, 0], m[1, 1], m[2, 2] = 2 / (right - left), 2 / (top - bottom), -2 / (far - near)
    m[0, 3], m[1, 3], m[2, 3] = -(right + left) / (right - left), -(top + bottom) / (top - bottom), -(far + near) / (far - near)
    return m


def orbit_camera(bounds_min, bounds_max, azimuth_deg: float = 0.0, elevation_deg: float = 10.0,
                 yfov_deg: float = 30.0, margin: float = 1.15) -> Camera:
    """A perspective camera looking at the centre of a bounding box from the front (+Z), turned by
    azimuth about +Y, far enough that the whole box fits."""
    lo, hi = np.asarray(bounds_min, float), np.asarray(bounds_max, float)
    centre = (lo + hi) / 2
    radius = max(np.linalg.norm(hi - lo) / 2, 1e-3)
    distance = margin * radius / np.sin(np.radians(yfov_deg) / 2)
    az, el = np.radians(azimuth_deg), np.radians(elevation_deg)
    offset = distance * np.array([np.sin(az) * np.cos(el), np.sin(el), np.cos(az) * np.cos(el)])
    return Camera(centre + offset, centre, np.array([0.0, 1.0, 0.0]), yfov_deg,
                  near=max(distance - 2 * radius, distance * 0.01), far=distance + 2 * radius)


def top_down_camera(size_m: float, height_m: float = 1.0) -> Camera:
    """The paper's flat ground truth view: orthographic, straight down on a plane at y = 0, -Z up in the image."""
    return Camera(np.array([0.0, height_m, 0.0]), np.zeros(3), np.array([0.0, 0.0, -1.0]),
                  orthographic=True, ortho_height=size_m, near=0.01, far=height_m * 2)
