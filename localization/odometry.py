"""Wheel odometry: the readings a real encoder or a simulator gives, and the motion they imply.

A differential-drive rover reports, per interval, the angle each wheel turned [rad] (encoder
increments times 2 pi / ticks per turn) and the interval's length [s]. Wheel speeds are the
increments over dt. With wheel radius r and half track d (centre to wheel):

    v     = r (w_r + w_l) / 2            forward speed [m/s]
    omega = r (w_r - w_l) / (2 d)        turn rate, counter-clockwise [rad/s]

(the dissertation's eq. 5.2 has the wheels the other way round and d where 2 d belongs).

`OdometryNoise` is the one model of how wrong that motion is, shared by the landmark memory
and the Kalman filter: errors grow as random walks in the distance driven and the angle
turned, so the variance after a path does not depend on how often the encoders report. The
wheels slip on the ground for a while at a time, not per metre: a slip held for a time tau
errs by the distance driven in it, so its variance per metre grows with the speed (v tau), and
the per-metre figures are stated at the speed they were measured at.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class WheelGeometry:
    """Wheel radius and half track (rover centre to wheel contact) [m]."""

    wheel_radius: float = 0.05
    half_track: float = 0.1

    def __post_init__(self) -> None:
        if self.wheel_radius <= 0 or self.half_track <= 0:
            raise ValueError("wheel_radius and half_track must be positive")


@dataclass(frozen=True)
class WheelOdometry:
    """One odometry reading: wheel angle increments [rad] over `dt` [s]."""

    dt: float
    left: float
    right: float

    @property
    def speeds(self) -> tuple[float, float]:
        """Wheel angular speeds (left, right) [rad/s]."""
        if self.dt <= 0:
            return 0.0, 0.0
        return self.left / self.dt, self.right / self.dt


@dataclass(frozen=True)
class OdometryNoise:
    """Odometry errors as random walks per distance driven and angle turned.

    The variances of one step of `distance` [m] and `turn` [rad] over `dt` [s] are
    distance_noise^2 |distance| (v / reference_speed) and turn_noise^2 |turn| +
    turn_noise_per_metre^2 |distance| (v / reference_speed), v = |distance| / dt the step's
    speed: the ground's slip is held for a time, so a slower drive slips over fewer metres
    of each hold and its variance per metre is smaller in proportion (without dt, the step
    is taken at the reference speed). Summed over a path this is the integral of v^2 dt,
    whatever the encoders' rate.
    """

    # a calibration drive against the true pose (docs/localization.md) shows 0.0055 m / sqrt(m)
    # along the track and a random heading walk of 0.047 to 0.05 rad / sqrt(m) at the main
    # yard's 0.6 m/s, and 0.0045 and 0.040 at the mini yard's 0.4 m/s: variance per metre in
    # proportion to the speed, whichever the yard (the same drive at the other speed, round 7).
    # It was twice that while the wheels' steady drift and each ball's own edge bias were
    # noise; both are states of the filter now
    distance_noise: float = 0.0055  # [m / sqrt(m)] at reference_speed
    turn_noise: float = 0.01  # [rad / sqrt(rad)]
    turn_noise_per_metre: float = 0.05  # [rad / sqrt(m)] at reference_speed
    reference_speed: float = 0.6  # [m/s] the speed the per-metre figures were measured at

    def __post_init__(self) -> None:
        if min(self.distance_noise, self.turn_noise, self.turn_noise_per_metre) < 0:
            raise ValueError("odometry noise must not be negative")
        if self.reference_speed <= 0:
            raise ValueError("reference_speed must be positive")

    def covariance(self, distance: float, turn: float, dt: float | None = None) -> np.ndarray:
        """(2, 2) covariance of one step's (distance, turn) over `dt` [s]."""
        per_metre = abs(distance)
        if dt is not None and dt > 0:
            per_metre *= abs(distance) / dt / self.reference_speed
        return np.diag(
            [
                self.distance_noise**2 * per_metre,
                self.turn_noise**2 * abs(turn) + self.turn_noise_per_metre**2 * per_metre,
            ]
        )


def body_motion(left: float, right: float, geometry: WheelGeometry) -> tuple[float, float]:
    """Distance forward [m] and heading change [rad] from wheel angle increments [rad]."""
    r, d = geometry.wheel_radius, geometry.half_track
    return r * (right + left) / 2.0, r * (right - left) / (2.0 * d)


def wheel_speeds_for(v: float, omega: float, geometry: WheelGeometry) -> tuple[float, float]:
    """Wheel speeds (left, right) [rad/s] giving forward speed v [m/s] and turn rate omega."""
    r, d = geometry.wheel_radius, geometry.half_track
    return (v - omega * d) / r, (v + omega * d) / r


def integrate_pose(pose: np.ndarray, distance: float, turn: float) -> np.ndarray:
    """Pose (3,) after moving `distance` [m] along an arc turning by `turn` [rad].

    The chord is taken along the mid-arc heading, exact for a constant-curvature step to first
    order in the turn's chord shortening.
    """
    x, y, theta = (float(v) for v in pose)
    mid = theta + turn / 2.0
    heading = (theta + turn + math.pi) % (2.0 * math.pi) - math.pi
    return np.array([x + distance * math.cos(mid), y + distance * math.sin(mid), heading])


def pose_jacobians(pose: np.ndarray, distance: float, turn: float) -> tuple[np.ndarray, np.ndarray]:
    """Of `integrate_pose`: F = d pose' / d pose (3, 3) and G = d pose' / d(distance, turn)."""
    mid = float(pose[2]) + turn / 2.0
    c, s = math.cos(mid), math.sin(mid)
    f = np.array([[1.0, 0.0, -distance * s], [0.0, 1.0, distance * c], [0.0, 0.0, 1.0]])
    g = np.array([[c, -distance * s / 2.0], [s, distance * c / 2.0], [0.0, 1.0]])
    return f, g
