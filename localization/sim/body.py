"""A differential-drive body in a yard: wheel commands in, true motion and noisy odometry out.

The wheels turn at the commanded speeds (clipped to the limit); the body moves as if its wheel
radii were slightly off the nominal ones (a fixed scale per wheel) and the ground slipped a
little. The encoders count the wheel's turning, quantized to ticks, so the odometry is what a
real encoder would say: right about the wheels, wrong about the ground. A step that would
overlap a wall or an obstacle leaves the body where it was (the wheels spin) and reports a
collision.

The slip is the ground's, so it must not depend on how often the encoders are read: it is a
random factor per wheel held for `slip_interval` seconds of the body's own clock (one draw
from the body's seed per interval, whatever the steps), and the pose within an interval is
the interval's start moved by the ground motion so far. Five 0.02 s steps then end where one
0.1 s step does, on the same draws (as long as nothing is hit: a step is checked for
collisions at its end), and the encoders' count is the same too (ticks carry their remainder),
so a drive read at 10 Hz and at 50 Hz is one drive. With 0.1 s steps every step is one
interval, as before this rule (seeded drives at 10 Hz are unchanged).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..jsonconf import dataclass_from_dict, dataclass_to_dict
from ..odometry import WheelGeometry, WheelOdometry, body_motion, integrate_pose
from ..yard import Yard

_TIME_EPS = 1e-9  # [s] steps that sum to an interval within rounding end it


@dataclass(frozen=True)
class BodyParams:
    """The simulated body: nominal wheel geometry, footprint, limits and odometry errors."""

    geometry: WheelGeometry = field(default_factory=WheelGeometry)
    footprint_radius: float = 0.15
    max_wheel_speed: float = 15.0
    left_radius_scale: float = 1.002
    right_radius_scale: float = 0.998
    slip_std: float = 0.03  # of each wheel's slip factor, held for slip_interval
    slip_interval: float = 0.1  # [s] of the body's clock, whatever the encoder rate
    ticks_per_turn: int = 1440

    def __post_init__(self) -> None:
        if self.slip_interval <= 0:
            raise ValueError("slip_interval must be positive")


@dataclass(frozen=True)
class StepResult:
    """What one step did: the encoder reading and whether the body hit something."""

    odometry: WheelOdometry
    collided: bool


def _segments(yard: Yard) -> np.ndarray:
    """All wall and obstacle edges, (M, 4) as x0, y0, x1, y1 [m]."""
    edges = []
    for wall in yard.walls:
        edges += [(*a, *b) for a, b in itertools.pairwise(wall)]
    for obstacle in yard.obstacles:
        ring = (*obstacle.polygon, obstacle.polygon[0])
        edges += [(*a, *b) for a, b in itertools.pairwise(ring)]
    return np.array(edges, dtype=float).reshape(-1, 4)


def _inside(point: np.ndarray, polygon: tuple[tuple[float, float], ...]) -> bool:
    """Even-odd rule: is the point (2,) inside the polygon?"""
    x, y, inside = float(point[0]), float(point[1]), False
    for (x0, y0), (x1, y1) in zip(polygon, (*polygon[1:], polygon[0]), strict=True):
        if (y0 > y) != (y1 > y) and x < x0 + (y - y0) * (x1 - x0) / (y1 - y0):
            inside = not inside
    return inside


class DiffDriveBody:
    """The true pose of a simulated rover and its wheels' encoders.

    `step(left, right, dt)` turns the wheels at (left, right) [rad/s] for dt [s] and returns a
    StepResult; `pose` is the true (x, y, heading) [m, m, rad]; `teleport(pose)` moves the body
    without any odometry (a "kidnapping").
    """

    def __init__(self, yard: Yard, params: BodyParams, pose: np.ndarray, seed: int) -> None:
        self.yard = yard
        self.params = params
        self.pose = np.asarray(pose, dtype=float).copy()
        self.rng = np.random.default_rng(seed)
        self._edges = _segments(yard)
        self._encoder = np.zeros(2)  # untransmitted fractions of a tick, left and right [rad]
        # the current slip interval: its factors, the time left in it [s], the pose it began
        # at and the ground motion (distance, turn) since
        self._slip = np.ones(2)
        self._slip_left = 0.0
        self._interval_start = self.pose.copy()
        self._interval_motion = np.zeros(2)

    @classmethod
    def at_start(cls, yard: Yard, params: BodyParams, seed: int) -> DiffDriveBody:
        start = yard.start
        return cls(
            yard, params, np.array([start.x, start.y, math.radians(start.heading_deg)]), seed
        )

    def collides(self, position: np.ndarray) -> bool:
        """Does the footprint centred at position (2,) [m] touch a wall or an obstacle?"""
        x0, y0, x1, y1 = self._edges.T
        dx, dy = x1 - x0, y1 - y0
        t = ((position[0] - x0) * dx + (position[1] - y0) * dy) / np.maximum(
            dx * dx + dy * dy, 1e-12
        )
        t = np.clip(t, 0.0, 1.0)
        gap = np.hypot(x0 + t * dx - position[0], y0 + t * dy - position[1])
        if len(gap) and float(gap.min()) < self.params.footprint_radius:
            return True
        return any(_inside(position, obstacle.polygon) for obstacle in self.yard.obstacles)

    def step(self, left: float, right: float, dt: float) -> StepResult:
        """Turn the wheels at (left, right) [rad/s] for dt [s]; move the body unless blocked."""
        limit = self.params.max_wheel_speed
        speeds = np.clip(np.array([left, right], dtype=float), -limit, limit)
        collided = False
        remaining = max(dt, 0.0)
        while remaining > _TIME_EPS:
            if self._slip_left <= _TIME_EPS:
                self._new_interval()
            # a step ends an interval if it ends within rounding of it
            piece = self._slip_left if remaining >= self._slip_left - _TIME_EPS else remaining
            collided |= self._move(speeds * piece)
            remaining -= piece
            self._slip_left -= piece
        return StepResult(self._read_encoders(speeds * max(dt, 0.0), dt), collided)

    def _new_interval(self) -> None:
        p = self.params
        self._slip = 1.0 + p.slip_std * self.rng.standard_normal(2)
        self._slip_left = p.slip_interval
        self._interval_start = self.pose.copy()
        self._interval_motion = np.zeros(2)

    def _move(self, turned: np.ndarray) -> bool:
        """The wheels turn by `turned` (2,) [rad] within the interval; True if blocked."""
        p = self.params
        ground = turned * np.array([p.left_radius_scale, p.right_radius_scale]) * self._slip
        motion = self._interval_motion + body_motion(float(ground[0]), float(ground[1]), p.geometry)
        moved = integrate_pose(self._interval_start, float(motion[0]), float(motion[1]))
        collided = self.collides(moved[:2])
        if collided:
            # wheels spin on the spot; allow turning in place if that is free
            self.pose[2] = moved[2] if not self.collides(self.pose[:2]) else self.pose[2]
            self._interval_start = self.pose.copy()
            self._interval_motion = np.zeros(2)
        else:
            self.pose = moved
            self._interval_motion = motion
        return collided

    def _read_encoders(self, turned: np.ndarray, dt: float) -> WheelOdometry:
        """Quantize the wheel rotation to encoder ticks, carrying the remainder."""
        tick = 2.0 * math.pi / self.params.ticks_per_turn
        total = self._encoder + turned
        counted = np.round(total / tick) * tick
        self._encoder = total - counted
        return WheelOdometry(dt, float(counted[0]), float(counted[1]))

    def teleport(self, pose: np.ndarray) -> None:
        self.pose = np.asarray(pose, dtype=float).copy()
        self._interval_start = self.pose.copy()
        self._interval_motion = np.zeros(2)

    def to_dict(self) -> dict[str, Any]:
        """The whole state as JSON-ready values (the yard is referenced by name)."""
        return {
            "params": dataclass_to_dict(self.params),
            "pose": [float(v) for v in self.pose],
            "encoder": [float(v) for v in self._encoder],
            "rng": self.rng.bit_generator.state,
            "slip": [float(v) for v in self._slip],
            "slip_left": self._slip_left,
            "interval_start": [float(v) for v in self._interval_start],
            "interval_motion": [float(v) for v in self._interval_motion],
        }

    @classmethod
    def from_dict(cls, yard: Yard, data: dict[str, Any], source: str = "<body>") -> DiffDriveBody:
        body = cls(
            yard,
            dataclass_from_dict(BodyParams, data["params"], source, "params"),
            np.array(data["pose"], dtype=float),
            0,
        )
        body._encoder = np.array(data["encoder"], dtype=float)
        body.rng.bit_generator.state = data["rng"]
        # a state saved before slip intervals starts a new interval at its next step
        body._slip = np.array(data.get("slip", [1.0, 1.0]), dtype=float)
        body._slip_left = float(data.get("slip_left", 0.0))
        body._interval_start = np.array(data.get("interval_start", data["pose"]), dtype=float)
        body._interval_motion = np.array(data.get("interval_motion", [0.0, 0.0]), dtype=float)
        return body
