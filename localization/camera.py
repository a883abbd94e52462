"""Pinhole camera mounted on the rover: pixels to bearings and back.

Frames: the rover frame has x forward, y left, z up, its origin on the floor midway between the
wheels. The camera's optical frame is OpenCV's (x right, y down, z along the optical axis).
Bearings are (azimuth, elevation) in the rover frame [rad]: azimuth counter-clockwise from the
rover's forward axis, elevation up from the horizontal plane.

Lens distortion is OpenCV's radial model: a normalized point (x, y) at r^2 = x^2 + y^2 is seen
at (x, y) (1 + k1 r^2 + k2 r^4). The model holds what a calibration says; the simulator's
realistic camera differs from it a little (`sim.realism`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

# optical axes (x right, y down, z forward) as columns in the rover frame, camera level
_OPTICAL_TO_ROVER = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


@dataclass(frozen=True)
class CameraModel:
    """Resolution [px], horizontal field of view [deg] or intrinsics [px], and mounting.

    Intrinsics left at 0 (fx, fy) or negative (cx, cy) follow from the field of view and the
    image centre. The mount is the optical centre in the rover frame [m] and the pitch (up
    positive) and yaw (left positive) of the optical axis [deg].
    """

    width: int = 640
    height: int = 480
    fov_deg: float = 60.0
    fx: float = 0.0
    fy: float = 0.0
    cx: float = -1.0
    cy: float = -1.0
    x: float = 0.05
    y: float = 0.0
    z: float = 0.2
    pitch_deg: float = 0.0
    yaw_deg: float = 0.0
    k1: float = -0.08  # a mild barrel, as a calibration of a small wide lens gives
    k2: float = 0.01
    # how far the calibration itself may be off, as errors each sighting carries on its own
    # [relative, px]. Most of the lens's residual is not such an error: the same part of the
    # image bends every sighting there the same way, so the filter holds it as one state, the
    # lens's k1 error (`FilterParams.lens_k1_std`), as it holds the ranges' scale and the
    # mount. What one k1 leaves (k2, the image centre that the distortion turns about) is
    # left here: with the detectors' own 0.5 px, 0.5 px more makes the 0.7 px that bearings
    # scatter by at most against the truth on the realistic render (docs/localization.md)
    range_error_rel: float = 0.0
    bearing_error_px: float = 0.5
    # the exposure the localizer assumes [s]: turning at omega smears the picture by about
    # f omega exposure pixels, which widens what the detectors see
    exposure_s: float = 0.03

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0:
            raise ValueError("width and height must be positive")
        if not 0.0 < self.fov_deg < 179.0:
            raise ValueError("fov_deg must be in (0, 179)")

    @cached_property
    def matrix(self) -> np.ndarray:
        """K: (3, 3) intrinsic matrix [px]."""
        fx = self.fx or (self.width / 2.0) / math.tan(math.radians(self.fov_deg) / 2.0)
        fy = self.fy or fx
        cx = self.cx if self.cx >= 0 else self.width / 2.0
        cy = self.cy if self.cy >= 0 else self.height / 2.0
        return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])

    @property
    def distortion(self) -> np.ndarray:
        """OpenCV's distortion coefficients (k1, k2, p1, p2)."""
        return np.array([self.k1, self.k2, 0.0, 0.0])

    def distort(self, normalized: np.ndarray) -> np.ndarray:
        """Normalized image points (N, 2) as the lens bends them."""
        r2 = (normalized * normalized).sum(axis=1, keepdims=True)
        return normalized * (1.0 + self.k1 * r2 + self.k2 * r2 * r2)

    def undistort(self, normalized: np.ndarray) -> np.ndarray:
        """The inverse of `distort` (fixed-point iteration; the lens is mild)."""
        if self.k1 == 0.0 and self.k2 == 0.0:
            return normalized
        points = normalized.copy()
        for _ in range(20):
            r2 = (points * points).sum(axis=1, keepdims=True)
            points = normalized / (1.0 + self.k1 * r2 + self.k2 * r2 * r2)
        return points

    @property
    def focal_px(self) -> float:
        return float(self.matrix[0, 0])

    @cached_property
    def rotation(self) -> np.ndarray:
        """(3, 3) rotation taking optical-frame vectors to rover-frame vectors."""
        pitch, yaw = math.radians(self.pitch_deg), math.radians(self.yaw_deg)
        cy, sy, cp, sp = math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch)
        yaw_m = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
        # pitch up turns the forward axis towards +z: a rotation of -pitch about y
        pitch_m = np.array([[cp, 0.0, -sp], [0.0, 1.0, 0.0], [sp, 0.0, cp]])
        return yaw_m @ pitch_m @ _OPTICAL_TO_ROVER

    @property
    def position(self) -> np.ndarray:
        """(3,) optical centre in the rover frame [m]."""
        return np.array([self.x, self.y, self.z])

    def pixel_to_ray(self, uv: np.ndarray) -> np.ndarray:
        """Unit rays in the rover frame, (N, 3), through pixels uv (N, 2) [px]."""
        uv = np.atleast_2d(np.asarray(uv, dtype=float))
        k = self.matrix
        seen = np.column_stack([(uv[:, 0] - k[0, 2]) / k[0, 0], (uv[:, 1] - k[1, 2]) / k[1, 1]])
        optical = np.column_stack([self.undistort(seen), np.ones(len(uv))])
        rays = optical @ self.rotation.T
        return rays / np.linalg.norm(rays, axis=1, keepdims=True)

    def rover_to_pixel(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project rover-frame points (N, 3) [m] to pixels (N, 2) [px] and depths (N,) [m].

        Depth is along the optical axis; points with depth <= 0 are behind the camera and their
        pixels are meaningless.
        """
        points = np.atleast_2d(np.asarray(points, dtype=float))
        optical = (points - self.position) @ self.rotation
        depth = optical[:, 2]
        safe = np.where(np.abs(depth) < 1e-9, 1e-9, depth)
        k = self.matrix
        seen = self.distort(optical[:, :2] / safe[:, None])
        uv = np.column_stack([k[0, 0] * seen[:, 0] + k[0, 2], k[1, 1] * seen[:, 1] + k[1, 2]])
        return uv, depth

    def pixel_to_bearing(self, uv: np.ndarray) -> np.ndarray:
        """(azimuth, elevation) [rad], (N, 2), of the rays through pixels uv (N, 2)."""
        rays = self.pixel_to_ray(uv)
        azimuth = np.arctan2(rays[:, 1], rays[:, 0])
        elevation = np.arctan2(rays[:, 2], np.hypot(rays[:, 0], rays[:, 1]))
        return np.column_stack([azimuth, elevation])

    def bearing_to_pixel(self, bearings: np.ndarray) -> np.ndarray:
        """Pixels (N, 2) of rays of (azimuth, elevation) [rad], (N, 2) (the inverse)."""
        bearings = np.atleast_2d(np.asarray(bearings, dtype=float))
        az, el = bearings[:, 0], bearings[:, 1]
        rays = np.column_stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        uv, _ = self.rover_to_pixel(rays + self.position)
        return uv

    def undistorted_radius_px(self, centre: np.ndarray, radius_px: float) -> float:
        """A circle's radius [px] seen at `centre` (2,), as it would be without the lens."""
        k = self.matrix
        ring = np.asarray(centre, dtype=float) + radius_px * np.array(
            [[0.0, 0.0], [1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]]
        )
        seen = np.column_stack([(ring[:, 0] - k[0, 2]) / k[0, 0], (ring[:, 1] - k[1, 2]) / k[1, 1]])
        straight = self.undistort(seen)
        return float(np.linalg.norm(straight[1:] - straight[0], axis=1).mean() * k[0, 0])

    def sphere_radius_px(self, distance: np.ndarray | float, diameter: float) -> np.ndarray:
        """Apparent radius [px] of a ball of `diameter` [m] whose centre is `distance` [m] away.

        The silhouette's angular radius is asin(R / D); its image radius is f tan of that.
        """
        radius = diameter / 2.0
        d = np.maximum(np.asarray(distance, dtype=float), radius * 1.0001)
        return self.focal_px * radius / np.sqrt(d * d - radius * radius)

    def sphere_distance(self, radius_px: np.ndarray | float, diameter: float) -> np.ndarray:
        """Distance [m] to a ball's centre from its apparent radius [px] (inverse of above)."""
        ratio = self.focal_px / np.maximum(np.asarray(radius_px, dtype=float), 1e-6)
        return (diameter / 2.0) * np.sqrt(1.0 + ratio * ratio)
