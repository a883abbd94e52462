"""What a detector gives: landmark observations in the rover frame, behind one interface.

An Observation is one seen object: its position on the floor plane in the rover frame (x
forward, y left) [m] with a (2, 2) covariance [m^2], its range and bearing, and candidate
identities with certainties that sum to one. Detectors (coloured balls, AprilTags) implement
`Detector.detect(image, pose_hint)`; `pose_hint` is the current yard pose estimate (3,) or None.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from .camera import CameraModel


@dataclass(frozen=True)
class Observation:
    """A landmark seen in one frame, in the rover frame at the time of the frame."""

    x: float
    y: float
    cov: tuple[tuple[float, float], tuple[float, float]]
    candidates: tuple[tuple[str, float], ...]
    kind: str = "sphere"
    pixel: tuple[float, float] = (0.0, 0.0)
    radius_px: float = 0.0
    # how far the picture was smeared sideways while it was taken [px], as the localizer
    # estimates it from its turn rate (0 from a detector alone)
    smear_px: float = 0.0

    @property
    def position(self) -> np.ndarray:
        return np.array([self.x, self.y])

    @property
    def covariance(self) -> np.ndarray:
        return np.array(self.cov)

    @property
    def best(self) -> str:
        """The most certain identity."""
        return max(self.candidates, key=lambda c: c[1])[0]

    def to_dict(self) -> dict[str, Any]:
        return {
            "x": self.x,
            "y": self.y,
            "cov": [list(row) for row in self.cov],
            "candidates": [[name, p] for name, p in self.candidates],
            "kind": self.kind,
            "pixel": list(self.pixel),
            "radius_px": self.radius_px,
            "smear_px": self.smear_px,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Observation:
        cov = data["cov"]
        return cls(
            x=float(data["x"]),
            y=float(data["y"]),
            cov=((float(cov[0][0]), float(cov[0][1])), (float(cov[1][0]), float(cov[1][1]))),
            candidates=tuple((str(n), float(p)) for n, p in data["candidates"]),
            kind=str(data["kind"]),
            pixel=(float(data["pixel"][0]), float(data["pixel"][1])),
            radius_px=float(data["radius_px"]),
            smear_px=float(data.get("smear_px", 0.0)),
        )


class Detector(Protocol):
    """Finds landmarks in a BGR image (H, W, 3) uint8."""

    last_timings: dict[str, float]

    def detect(self, image: np.ndarray, pose_hint: np.ndarray | None) -> list[Observation]: ...


def observation_from_ray(
    camera: CameraModel,
    ray: np.ndarray,
    distance: float,
    sigma_distance: float,
    sigma_bearing: float,
    candidates: tuple[tuple[str, float], ...],
    kind: str,
    pixel: tuple[float, float],
    radius_px: float = 0.0,
) -> Observation:
    """An Observation `distance` [m] from the camera along unit rover-frame `ray` (3,).

    The covariance is that of (range, bearing) on the floor plane about the camera, with
    standard deviations sigma_distance [m] and sigma_bearing [rad] and the camera
    calibration's own errors (`range_error_rel`, `bearing_error_px`) beside them.
    """
    sigma_distance = math.hypot(sigma_distance, camera.range_error_rel * distance)
    sigma_bearing = math.hypot(sigma_bearing, camera.bearing_error_px / camera.focal_px)
    point = camera.position + distance * ray
    dx, dy = point[0] - camera.x, point[1] - camera.y
    rho, bearing = math.hypot(dx, dy), math.atan2(dy, dx)
    c, s = math.cos(bearing), math.sin(bearing)
    jac = np.array([[c, -rho * s], [s, rho * c]])  # d(x, y) / d(range, bearing)
    horizontal = math.hypot(ray[0], ray[1])
    cov = jac @ np.diag([(sigma_distance * horizontal) ** 2, sigma_bearing**2]) @ jac.T
    return Observation(
        x=float(point[0]),
        y=float(point[1]),
        cov=((float(cov[0, 0]), float(cov[0, 1])), (float(cov[1, 0]), float(cov[1, 1]))),
        candidates=candidates,
        kind=kind,
        pixel=pixel,
        radius_px=radius_px,
    )
