"""Poses out of the rover's telemetry frames (rosbridge JSON): a pure parser for the recorder.

- /sim/ground_truth geometry_msgs/PoseStamped: the simulator's true pose (`truth`)
- /localization/pose geometry_msgs/PoseWithCovarianceStamped: the localizer's estimate, with
  the x, y, yaw covariance at indices 0, 7, 35 of the 6x6 row-major list (`estimate`)
- /odom nav_msgs/Odometry: wheel odometry (`odom`)
"""

from __future__ import annotations

import math
from typing import Any

from server.objectives.record import PoseSource

POSE_TOPICS: dict[str, PoseSource] = {
    "/sim/ground_truth": PoseSource.truth,
    "/localization/pose": PoseSource.estimate,
    "/odom": PoseSource.odom,
}


def yaw_of(q: dict[str, Any]) -> float:
    """Heading [rad] of a quaternion {x, y, z, w} (rotation about z)."""
    x, y, z, w = (float(q.get(k, 0.0)) for k in ("x", "y", "z", "w"))
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def pose_of(topic: str, msg: Any) -> tuple[float, float, float, float, float] | None:
    """(x, y, theta, sigma_xy, sigma_theta) of a pose frame's `msg`, or None if it has none."""
    try:
        if topic == "/sim/ground_truth":
            pose, covariance = msg["pose"], None
        else:  # PoseWithCovariance inside Odometry and PoseWithCovarianceStamped alike
            pose, covariance = msg["pose"]["pose"], msg["pose"].get("covariance")
        position, orientation = pose["position"], pose["orientation"]
        x, y = float(position["x"]), float(position["y"])
        theta = yaw_of(orientation)
        sigma_xy = sigma_theta = 0.0
        if topic == "/localization/pose" and covariance and len(covariance) == 36:
            sigma_xy = math.sqrt(max(float(covariance[0]), float(covariance[7]), 0.0))
            sigma_theta = math.sqrt(max(float(covariance[35]), 0.0))
    except (KeyError, TypeError, ValueError, AttributeError):
        return None
    values = (x, y, theta, sigma_xy, sigma_theta)
    return values if all(math.isfinite(v) for v in values) else None
