"""The messages the daemon publishes, built as rosbridge JSON from its numbers.

Each builder returns what `rover_agent.msgs` would give with `to_ros()`; the hot ones (camera
frames at 10 per second, odometry) are built directly, without a validation pass, and the
tests check them against the models.
"""

from __future__ import annotations

import base64
import math
from typing import Any

import numpy as np

from rover_agent.backends.base import BATTERY_EMPTY_V, BATTERY_FULL_V
from rover_agent.msgs import PoolEntry, Quaternion, RoverStatus, Time


def _header(stamp: float, seq: int, frame_id: str) -> dict[str, Any]:
    time = Time.from_seconds(stamp)
    return {"seq": seq, "stamp": {"secs": time.secs, "nsecs": time.nsecs}, "frame_id": frame_id}


def _pose(pose: np.ndarray) -> dict[str, Any]:
    q = Quaternion.from_yaw(float(pose[2]))
    return {
        "position": {"x": float(pose[0]), "y": float(pose[1]), "z": 0.0},
        "orientation": {"x": 0.0, "y": 0.0, "z": q.z, "w": q.w},
    }


def odometry(
    pose: np.ndarray, velocity: tuple[float, float], stamp: float, seq: int
) -> dict[str, Any]:
    """nav_msgs/Odometry: the encoders' dead reckoning and the last period's (v, omega)."""
    zeros = [0.0] * 36
    linear = {"x": velocity[0], "y": 0.0, "z": 0.0}
    angular = {"x": 0.0, "y": 0.0, "z": velocity[1]}
    return {
        "header": _header(stamp, seq, "odom"),
        "child_frame_id": "base_link",
        "pose": {"pose": _pose(pose), "covariance": zeros},
        "twist": {"twist": {"linear": linear, "angular": angular}, "covariance": zeros},
    }


def ground_truth(pose: np.ndarray, stamp: float, seq: int) -> dict[str, Any]:
    """geometry_msgs/PoseStamped in the map frame: a simulated rover's true pose."""
    return {"header": _header(stamp, seq, "map"), "pose": _pose(pose)}


def pose_with_covariance(pose: np.ndarray, cov: np.ndarray, stamp: float) -> dict[str, Any]:
    """geometry_msgs/PoseWithCovarianceStamped: the localizer's estimate in the map frame;
    the (x, y, yaw) covariance in the ROS 6x6 row-major layout (z, roll, pitch left 0)."""
    full = [0.0] * 36
    index = (0, 1, 5)  # x, y, yaw among x, y, z, roll, pitch, yaw
    for i, row in enumerate(index):
        for j, col in enumerate(index):
            full[row * 6 + col] = float(cov[i, j])
    return {
        "header": _header(stamp, 0, "map"),
        "pose": {"pose": _pose(pose), "covariance": full},
    }


def compressed_image(jpeg: bytes, stamp: float, frame_id: str) -> dict[str, Any]:
    """sensor_msgs/CompressedImage: JPEG bytes, base64 as rosbridge carries uint8[]."""
    return {
        "header": _header(stamp, 0, frame_id),
        "format": "jpeg",
        "data": base64.b64encode(jpeg).decode("ascii"),
    }


def battery_percentage(voltage: float | None) -> float:
    if voltage is None:
        return 0.0
    share = (voltage - BATTERY_EMPTY_V) / (BATTERY_FULL_V - BATTERY_EMPTY_V)
    return float(min(100.0, max(0.0, 100.0 * share)))


def rover_status(
    *,
    battery_voltage: float | None,
    percentage: float,
    health: str,
    health_message: str,
    localized: bool,
    active_command_id: str,
    pool: list[PoolEntry],
    stamp: float,
) -> dict[str, Any]:
    """marsyard_msgs/RoverStatus (validated: it is once a second)."""
    voltage = battery_voltage or 0.0
    voltage = voltage if math.isfinite(voltage) else 0.0
    return RoverStatus.model_validate(
        {
            "stamp": Time.from_seconds(stamp),
            "battery_voltage": max(0.0, voltage),
            "battery_percentage": percentage,
            "health": health,
            "health_message": health_message,
            "localized": localized,
            "active_command_id": active_command_id,
            "pool": pool,
        },
        strict=False,
    ).to_ros()
