"""Driving a set path: a pure-pursuit follower that turns waypoints into wheel speeds.

It steers by the true pose (it stands in for a driver who can see the rover), so that the
evaluation measures the localizer, not a controller fed by it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..geometry import wrap_angle
from ..jsonconf import dataclass_from_dict, dataclass_to_dict
from ..odometry import WheelGeometry, wheel_speeds_for


@dataclass(frozen=True)
class FollowerParams:
    speed: float = 0.4  # [m/s]
    lookahead: float = 0.35  # [m]
    max_turn_rate: float = 1.2  # [rad/s]
    turn_in_place_deg: float = 50.0  # turn on the spot when the goal is further off than this
    arrive: float = 0.08  # a waypoint is reached within this [m]


def path_start_pose(points: tuple[tuple[float, float], ...]) -> np.ndarray:
    """The pose (3,) at the first waypoint facing the second."""
    (x0, y0), (x1, y1) = points[0], points[1]
    return np.array([x0, y0, math.atan2(y1 - y0, x1 - x0)])


class PathFollower:
    """Follows waypoints (N, 2) [m] `laps` times; `command(pose)` gives wheel speeds or None."""

    def __init__(
        self,
        points: tuple[tuple[float, float], ...],
        laps: int,
        geometry: WheelGeometry,
        params: FollowerParams,
    ) -> None:
        waypoints = list(points)
        for _ in range(laps - 1):
            waypoints += list(points[1:])
        self.waypoints = np.array(waypoints, dtype=float)
        self.geometry, self.params = geometry, params
        self.target = 1

    def command(self, pose: np.ndarray) -> tuple[float, float] | None:
        """Wheel speeds (left, right) [rad/s] towards the path, or None at the end."""
        p = self.params
        while self.target < len(self.waypoints):
            goal = self.waypoints[self.target]
            if math.hypot(goal[0] - pose[0], goal[1] - pose[1]) > p.arrive:
                break
            self.target += 1
        if self.target >= len(self.waypoints):
            return None
        start, goal = self.waypoints[self.target - 1], self.waypoints[self.target]
        aim = self._lookahead_point(pose[:2], start, goal)
        error = wrap_angle(math.atan2(aim[1] - pose[1], aim[0] - pose[0]) - float(pose[2]))
        if abs(error) > math.radians(p.turn_in_place_deg):
            v, omega = 0.0, math.copysign(p.max_turn_rate, error)
        else:
            omega = max(-p.max_turn_rate, min(p.max_turn_rate, 2.5 * error))
            v = p.speed * max(0.2, math.cos(error))
        return wheel_speeds_for(v, omega, self.geometry)

    def _lookahead_point(
        self, position: np.ndarray, start: np.ndarray, goal: np.ndarray
    ) -> np.ndarray:
        segment = goal - start
        length = float(np.linalg.norm(segment))
        if length < 1e-9:
            return goal
        along = float(np.dot(position - start, segment)) / length
        ahead = min(length, max(0.0, along) + self.params.lookahead)
        return start + segment * (ahead / length)

    def to_dict(self) -> dict[str, Any]:
        """The whole state (waypoints, progress, tuning) as JSON-ready values."""
        return {
            "waypoints": self.waypoints.tolist(),
            "target": self.target,
            "geometry": dataclass_to_dict(self.geometry),
            "params": dataclass_to_dict(self.params),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "<follower>") -> PathFollower:
        points = tuple((float(x), float(y)) for x, y in data["waypoints"])
        follower = cls(
            points,
            1,
            dataclass_from_dict(WheelGeometry, data["geometry"], source, "geometry"),
            dataclass_from_dict(FollowerParams, data["params"], source, "params"),
        )
        follower.target = int(data["target"])
        return follower
