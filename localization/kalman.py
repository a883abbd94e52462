"""Extended Kalman filter over the pose (x, y, heading) [m, m, rad], wheel speeds as control.

Motion (midpoint heading, heading counter-clockwise from east; the dissertation's eq. 5.19 has
sin and cos swapped because it measures azimuth from north, and r / 2d where r / (2 d) is meant):

    v = r (w_l + w_r) / 2,  omega = r (w_r - w_l) / (2 d),  m = theta + omega dt / 2
    x' = x + v dt cos m,  y' = y + v dt sin m,  theta' = wrap(theta + omega dt)

The measurement is a full pose from map matching (H = I) with its covariance; the heading
innovation is wrapped. A measurement whose Mahalanobis distance fails the gate is rejected,
unless `reset_after` of them in a row agree with one another: then the rover was moved without
odometry ("kidnapped") and the filter restarts from the measurement.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .geometry import wrap_angle
from .jsonconf import dataclass_from_dict, dataclass_to_dict
from .odometry import WheelGeometry


@dataclass(frozen=True)
class FilterParams:
    geometry: WheelGeometry = field(default_factory=WheelGeometry)
    wheel_speed_noise: float = 0.05  # std of each wheel's speed, relative to the speed
    wheel_speed_floor: float = 0.02  # std of each wheel's speed at standstill [rad/s]
    initial_std: tuple[float, float, float] = (100.0, 100.0, 3.2)  # [m, m, rad]
    gate_chi2: float = 16.27  # 3 dof, 99.9 %
    reset_after: int = 6
    localized_position_std: float = 0.15  # [m]
    localized_heading_std: float = 0.09  # [rad]


def motion_model(x: np.ndarray, u: np.ndarray, dt: float, g: WheelGeometry) -> np.ndarray:
    """Pose (3,) after wheel speeds u = (w_l, w_r) [rad/s] for dt [s]."""
    v = g.wheel_radius * (u[0] + u[1]) / 2.0
    omega = g.wheel_radius * (u[1] - u[0]) / (2.0 * g.half_track)
    mid = x[2] + omega * dt / 2.0
    return np.array(
        [
            x[0] + v * dt * math.cos(mid),
            x[1] + v * dt * math.sin(mid),
            wrap_angle(x[2] + omega * dt),
        ]
    )


def motion_jacobians(
    x: np.ndarray, u: np.ndarray, dt: float, g: WheelGeometry
) -> tuple[np.ndarray, np.ndarray]:
    """F = d motion / d x (3, 3) and G = d motion / d u (3, 2)."""
    r, d = g.wheel_radius, g.half_track
    v = r * (u[0] + u[1]) / 2.0
    omega = r * (u[1] - u[0]) / (2.0 * d)
    mid = x[2] + omega * dt / 2.0
    c, s = math.cos(mid), math.sin(mid)
    f = np.array([[1.0, 0.0, -v * dt * s], [0.0, 1.0, v * dt * c], [0.0, 0.0, 1.0]])
    dv = np.array([r / 2.0, r / 2.0])
    domega = np.array([-r / (2.0 * d), r / (2.0 * d)])
    dmid = domega * dt / 2.0
    gx = dv * dt * c - v * dt * s * dmid
    gy = dv * dt * s + v * dt * c * dmid
    return f, np.vstack([gx, gy, domega * dt])


def predict(
    x: np.ndarray, p: np.ndarray, u: np.ndarray, dt: float, params: FilterParams
) -> tuple[np.ndarray, np.ndarray]:
    """EKF prediction: (x, P) after wheel speeds u (2,) [rad/s] for dt [s]."""
    f, g = motion_jacobians(x, u, dt, params.geometry)
    sd = params.wheel_speed_noise * np.abs(u) + params.wheel_speed_floor
    q = g @ np.diag(sd**2) @ g.T
    return motion_model(x, u, dt, params.geometry), f @ p @ f.T + q


def innovation(x: np.ndarray, z: np.ndarray) -> np.ndarray:
    """z - x (3,) with the heading difference wrapped."""
    y = np.asarray(z, dtype=float) - x
    y[2] = wrap_angle(float(y[2]))
    return y


def update(
    x: np.ndarray, p: np.ndarray, z: np.ndarray, r: np.ndarray
) -> tuple[np.ndarray, np.ndarray, float]:
    """EKF update with a pose measurement z (3,), covariance r (3, 3); H = I.

    Returns the new (x, P) and the innovation's squared Mahalanobis distance.
    """
    y = innovation(x, z)
    s = p + r
    k = p @ np.linalg.inv(s)
    nis = float(y @ np.linalg.solve(s, y))
    x_new = x + k @ y
    x_new[2] = wrap_angle(float(x_new[2]))
    i_k = np.eye(3) - k
    p_new = i_k @ p @ i_k.T + k @ r @ k.T  # Joseph form keeps P symmetric positive
    return x_new, 0.5 * (p_new + p_new.T), nis


class PoseFilter:
    """The filter's state and its rules: predict, correct with gating and kidnap recovery."""

    def __init__(self, params: FilterParams, x0: np.ndarray | None = None) -> None:
        self.params = params
        self.x = np.zeros(3) if x0 is None else np.asarray(x0, dtype=float).copy()
        self.p = np.diag(np.square(params.initial_std))
        self.rejected: list[list[float]] = []  # the recent run of rejected measurements

    def predict(self, left: float, right: float, dt: float) -> None:
        """Advance by wheel speeds (left, right) [rad/s] over dt [s]."""
        if dt > 0:
            self.x, self.p = predict(self.x, self.p, np.array([left, right]), dt, self.params)

    def correct(self, z: np.ndarray, r: np.ndarray, may_reset: bool = True) -> bool:
        """Fuse a pose measurement; False if the gate rejected it.

        Only measurements with `may_reset` (strong ones) count towards a kidnap reset.
        """
        y = innovation(self.x, z)
        nis = float(y @ np.linalg.solve(self.p + r, y))
        if nis <= self.params.gate_chi2:
            self.x, self.p, _ = update(self.x, self.p, z, r)
            self.rejected = []
            return True
        # the innovation, not z: the filter keeps predicting by odometry, so after a kidnapping
        # the gap between where it thinks it is and where the map says stays about the same
        if not may_reset:
            return False
        self.rejected.append([float(v) for v in y] + [float(v) for v in np.diag(r)])
        if len(self.rejected) >= self.params.reset_after and self._rejections_agree():
            self.x, self.p = np.asarray(z, dtype=float).copy(), np.array(r, dtype=float)
            self.rejected = []
            return True
        return False

    def _rejections_agree(self) -> bool:
        """Do the recent rejected innovations agree with the latest one (a consistent offset)?"""
        latest = np.array(self.rejected[-1])
        for item in self.rejected[-self.params.reset_after :]:
            past = np.array(item)
            gap = innovation(past[:3], latest[:3])
            scale = np.sqrt(past[3:] + latest[3:]) * 3.0 + np.array([0.3, 0.3, 0.2])
            if np.any(np.abs(gap) > scale):
                self.rejected = self.rejected[-1:]
                return False
        return True

    def position_std(self) -> float:
        """Largest standard deviation of the position [m]."""
        return math.sqrt(max(float(np.linalg.eigvalsh(self.p[:2, :2])[-1]), 0.0))

    def heading_std(self) -> float:
        return math.sqrt(max(float(self.p[2, 2]), 0.0))

    def validation(self) -> str:
        """ "localized" when the covariance is small enough to move, else "scan"."""
        p = self.params
        good = (
            self.position_std() <= p.localized_position_std
            and self.heading_std() <= p.localized_heading_std
        )
        return "localized" if good else "scan"

    def to_dict(self) -> dict[str, Any]:
        return {
            "params": dataclass_to_dict(self.params),
            "x": [float(v) for v in self.x],
            "p": [[float(v) for v in row] for row in self.p],
            "rejected": self.rejected,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "<filter>") -> PoseFilter:
        pose_filter = cls(dataclass_from_dict(FilterParams, data["params"], source, "params"))
        pose_filter.x = np.array(data["x"], dtype=float)
        pose_filter.p = np.array(data["p"], dtype=float)
        pose_filter.rejected = [list(map(float, item)) for item in data["rejected"]]
        return pose_filter
