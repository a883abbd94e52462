"""Planar poses and frames: (x, y, heading) in the yard frame [m, m, rad]."""

from __future__ import annotations

import math

import numpy as np


def wrap_angle(angle: float) -> float:
    """Angle wrapped to [-pi, pi) [rad]."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def wrap_angles(angles: np.ndarray) -> np.ndarray:
    """Angles (any shape) wrapped to [-pi, pi) [rad]."""
    return (np.asarray(angles, dtype=float) + math.pi) % (2.0 * math.pi) - math.pi


def rotation(theta: float) -> np.ndarray:
    """(2, 2) rotation by theta [rad] counter-clockwise."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def rover_to_world(pose: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Rover-frame points (N, 2) [m] to yard-frame points (N, 2) for pose (3,)."""
    return np.atleast_2d(points) @ rotation(float(pose[2])).T + np.asarray(pose[:2])


def world_to_rover(pose: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Yard-frame points (N, 2) [m] to the rover frame of pose (3,) [m, m, rad]."""
    return (np.atleast_2d(points) - np.asarray(pose[:2])) @ rotation(float(pose[2]))


def world_to_rover_3d(pose: np.ndarray, points: np.ndarray | list[list[float]]) -> np.ndarray:
    """Yard-frame points (N, 3) [m] to the rover frame (N, 3); z is unchanged."""
    points = np.atleast_2d(np.asarray(points, dtype=float))
    planar = world_to_rover(pose, points[:, :2])
    return np.column_stack([planar, points[:, 2]])
