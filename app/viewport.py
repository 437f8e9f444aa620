"""The 3D viewport's camera: orbit about the garment, pan, zoom, frame all, turntable. Plain state plus
functions of it, so the UI, the tests and the turntable share one camera model."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from renderer.camera import Camera, orbit_camera

MIN_ELEVATION, MAX_ELEVATION = -85.0, 85.0
TURNTABLE_DEG_PER_S = 30.0


@dataclass
class OrbitView:
    azimuth_deg: float = -20.0
    elevation_deg: float = 8.0
    zoom: float = 1.0                                   # distance multiplier; < 1 is closer
    pan: np.ndarray = field(default_factory=lambda: np.zeros(3))   # target offset from the garment centre, m

    def camera(self, bounds_min, bounds_max) -> Camera:
        base = orbit_camera(bounds_min, bounds_max, self.azimuth_deg, self.elevation_deg)
        target = base.target + self.pan
        offset = (base.position - base.target) * self.zoom
        radius = max(np.linalg.norm(np.asarray(bounds_max) - np.asarray(bounds_min)) / 2, 1e-3)
        distance = float(np.linalg.norm(offset))
        return Camera(target + offset, target, base.up, base.yfov_deg,
                      near=max(distance - 3 * radius, distance * 0.01), far=distance + 3 * radius + np.linalg.norm(self.pan))

    def orbit(self, dx_px: float, dy_px: float, degrees_per_px: float = 0.4) -> None:
        self.azimuth_deg = (self.azimuth_deg - dx_px * degrees_per_px) % 360.0
        self.elevation_deg = float(np.clip(self.elevation_deg + dy_px * degrees_per_px, MIN_ELEVATION, MAX_ELEVATION))

    def pan_by(self, dx_px: float, dy_px: float, view_height_px: float, camera: Camera) -> None:
        """Move the target in the view plane so the garment follows the mouse."""
        distance = float(np.linalg.norm(camera.position - camera.target))
        metres_per_px = 2 * distance * np.tan(np.radians(camera.yfov_deg) / 2) / max(view_height_px, 1)
        forward = camera.forward
        right = np.cross(forward, camera.up)
        right /= max(np.linalg.norm(right), 1e-9)
        up = np.cross(right, forward)
        self.pan = self.pan + (-dx_px * right + dy_px * up) * metres_per_px

    def zoom_by(self, wheel: float) -> None:
        self.zoom = float(np.clip(self.zoom * (0.9 ** wheel), 0.15, 6.0))

    def frame_all(self) -> None:
        self.zoom = 1.0
        self.pan = np.zeros(3)

    def turn(self, seconds: float) -> None:
        self.azimuth_deg = (self.azimuth_deg + TURNTABLE_DEG_PER_S * seconds) % 360.0

    def signature(self) -> tuple:
        return (round(self.azimuth_deg, 4), round(self.elevation_deg, 4), round(self.zoom, 5),
                tuple(np.round(self.pan, 6)))
