"""The parts of a yard document the checker reads: size, landmarks, obstacles, fixed cameras."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from server.objectives.geometry import Point


@dataclass(frozen=True)
class Landmark:
    id: str
    x: float
    y: float
    z: float
    # AprilTags are seen from their front only: the direction they face [rad]; None: any side
    facing: float | None


@dataclass(frozen=True)
class Obstacle:
    polygon: tuple[Point, ...]
    height: float


@dataclass(frozen=True)
class FixedCamera:
    name: str
    x: float
    y: float
    z: float
    heading: float  # [rad]
    fov: float  # horizontal [rad]


@dataclass(frozen=True)
class YardMap:
    name: str
    size: tuple[float, float]
    landmarks: Mapping[str, Landmark]
    obstacles: tuple[Obstacle, ...]
    cameras: Mapping[str, FixedCamera]

    def contains(self, x: float, y: float) -> bool:
        return 0.0 <= x <= self.size[0] and 0.0 <= y <= self.size[1]


def _f(value: Any, default: float = 0.0) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return default


def yard_map(document: Mapping[str, Any]) -> YardMap:
    """From a yard document (localization/yards/*.json); missing parts are empty."""
    size = document.get("size") or [0.0, 0.0]
    landmarks = {}
    for item in document.get("landmarks", ()):
        facing = item.get("facing_deg")
        landmarks[str(item["id"])] = Landmark(
            str(item["id"]),
            _f(item.get("x")),
            _f(item.get("y")),
            _f(item.get("z")),
            None if facing is None else math.radians(_f(facing)),
        )
    obstacles = tuple(
        Obstacle(tuple((_f(p[0]), _f(p[1])) for p in item["polygon"]), _f(item.get("height")))
        for item in document.get("obstacles", ())
    )
    cameras = {
        str(c["name"]): FixedCamera(
            str(c["name"]),
            _f(c.get("x")),
            _f(c.get("y")),
            _f(c.get("z")),
            math.radians(_f(c.get("heading_deg"))),
            math.radians(_f(c.get("fov_deg"), 60.0)),
        )
        for c in document.get("cameras", ())
    }
    return YardMap(
        str(document.get("name", "")),
        (_f(size[0]), _f(size[1])),
        landmarks,
        obstacles,
        cameras,
    )
