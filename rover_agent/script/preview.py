"""The expected path of a script in a yard: pure kinematics, no noise, no physics.

From a start pose the rover turns in place and drives straight, as the script says: `goto`
turns towards its point and drives there, `face` turns the shorter way, `scan` is taken as one
full turn in place (the preview cannot know when the rover will be localized). Every point is
flagged where the rover's disc (radius `rover_radius_m`) leaves the yard's rectangle
[0, size_x] x [0, size_y] or touches an obstacle polygon on the way to that point.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from rover_agent.script.program import (
    Back,
    Capture,
    Face,
    Forward,
    Goto,
    Program,
    Scan,
    Speed,
    Turn,
    Wait,
)

if TYPE_CHECKING:
    from localization.yard import Yard

Point = tuple[float, float]
Polygon = Sequence[Point]


@dataclass(frozen=True)
class Pose:
    """A planar pose: position [m] and heading [deg, counter-clockwise from east]."""

    x: float
    y: float
    heading_deg: float


@dataclass(frozen=True)
class PreviewParams:
    """How the preview moves: speeds before any `speed` step, turn rate, sampling, body size."""

    speed_mps: float = 0.2
    turn_rate_dps: float = 45.0
    sample_m: float = 0.1
    rover_radius_m: float = 0.15
    capture_s: float = 1.0
    scan_turn_deg: float = 360.0

    def __post_init__(self) -> None:
        for name in ("speed_mps", "turn_rate_dps", "sample_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")
        for name in ("rover_radius_m", "capture_s", "scan_turn_deg"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must not be negative, got {getattr(self, name)!r}")


@dataclass(frozen=True)
class PreviewPoint:
    """A point of the expected path, after `step` (0-based; -1 is the start) of script `line`.

    t is the expected time since the start [s]; `outside` and `in_obstacle` say whether the
    way from the previous point to this one leaves the yard or touches an obstacle.
    """

    x: float
    y: float
    heading_deg: float
    t: float
    step: int
    line: int
    outside: bool = False
    in_obstacle: bool = False

    @property
    def ok(self) -> bool:
        return not (self.outside or self.in_obstacle)

    def to_dict(self) -> dict[str, Any]:
        return {
            "x": self.x,
            "y": self.y,
            "heading_deg": self.heading_deg,
            "t": self.t,
            "step": self.step,
            "line": self.line,
            "outside": self.outside,
            "in_obstacle": self.in_obstacle,
        }


def wrap_deg(angle: float) -> float:
    """An angle in (-180, 180] [deg]."""
    wrapped = math.fmod(angle, 360.0)
    if wrapped <= -180.0:
        wrapped += 360.0
    elif wrapped > 180.0:
        wrapped -= 360.0
    return wrapped


def preview(
    program: Program,
    yard: Yard | Mapping[str, Any],
    start_pose: Pose | tuple[float, float, float] | None = None,
    params: PreviewParams | None = None,
) -> list[PreviewPoint]:
    """The expected path: the start point, then points at most `sample_m` apart along moves
    and at least one point at the end of every step (so each step can be shown).

    yard: a `localization.yard.Yard` or its JSON document; start_pose: (x, y, heading_deg),
    by default the yard's `start`.
    """
    params = params or PreviewParams()
    size, obstacles, start = _yard_parts(yard)
    pose = _as_pose(start_pose) if start_pose is not None else start
    walker = _Walker(pose, params, FootprintChecker(size, obstacles, params.rover_radius_m))
    for step in program.expand():
        walker.step, walker.line = step.index, step.line
        op = step.operation
        if isinstance(op, Forward | Back):
            walker.drive(op.distance_m if isinstance(op, Forward) else -op.distance_m)
        elif isinstance(op, Turn):
            walker.rotate(op.angle_deg)
        elif isinstance(op, Face):
            walker.rotate(wrap_deg(op.heading_deg - walker.pose.heading_deg))
        elif isinstance(op, Goto):
            walker.goto(op.x_m, op.y_m)
        elif isinstance(op, Scan):
            walker.rotate(params.scan_turn_deg)
        else:
            if isinstance(op, Speed):
                if not op.speed_mps > 0:  # only a program built in code can get here
                    raise ValueError(f"step {step.index}: speed must be positive")
                walker.speed = op.speed_mps
            elif isinstance(op, Wait):
                walker.t += op.duration_s
            elif isinstance(op, Capture):
                walker.t += params.capture_s
            walker.emit(walker.pose, walker.checker.at(walker.pose))
    return walker.points


def first_problem(points: Iterable[PreviewPoint]) -> PreviewPoint | None:
    """The first point that leaves the yard or touches an obstacle, if any."""
    return next((point for point in points if not point.ok), None)


class _Walker:
    """Moves a pose through the steps and records the points."""

    def __init__(self, start: Pose, params: PreviewParams, checker: FootprintChecker) -> None:
        self.pose, self.params, self.checker = start, params, checker
        self.speed, self.t, self.step, self.line = params.speed_mps, 0.0, -1, 0
        self.points: list[PreviewPoint] = []
        self.emit(start, checker.at(start))

    def emit(self, pose: Pose, flags: tuple[bool, bool]) -> None:
        self.pose = pose
        point = PreviewPoint(pose.x, pose.y, pose.heading_deg, self.t, self.step, self.line, *flags)
        self.points.append(point)

    def rotate(self, angle_deg: float) -> None:
        self.t += abs(angle_deg) / self.params.turn_rate_dps
        pose = Pose(self.pose.x, self.pose.y, wrap_deg(self.pose.heading_deg + angle_deg))
        self.emit(pose, self.checker.at(pose))

    def drive(self, distance_m: float) -> None:
        """Straight along the heading (negative: backwards), sampled every `sample_m`."""
        count = max(1, math.ceil(abs(distance_m) / self.params.sample_m))
        heading = math.radians(self.pose.heading_deg)
        start = self.pose
        for i in range(1, count + 1):
            travelled = distance_m * i / count
            end = (start.x + travelled * math.cos(heading), start.y + travelled * math.sin(heading))
            self.t += abs(distance_m) / count / self.speed
            flags = self.checker.along((self.pose.x, self.pose.y), end)
            self.emit(Pose(end[0], end[1], start.heading_deg), flags)

    def goto(self, x: float, y: float) -> None:
        dx, dy = x - self.pose.x, y - self.pose.y
        distance = math.hypot(dx, dy)
        if distance < 1e-9:
            self.emit(self.pose, self.checker.at(self.pose))
            return
        bearing = math.degrees(math.atan2(dy, dx))
        self.rotate(wrap_deg(bearing - self.pose.heading_deg))
        start = self.pose
        self.drive(distance)
        last = self.points[-1]  # land exactly on the target, not on rounding error
        self.points[-1] = PreviewPoint(
            x, y, start.heading_deg, last.t, last.step, last.line, last.outside, last.in_obstacle
        )
        self.pose = Pose(x, y, start.heading_deg)


class FootprintChecker:
    """Tests a disc of radius r at a point, or swept along a segment, against the yard."""

    @classmethod
    def for_yard(cls, yard: Yard | Mapping[str, Any], radius: float) -> FootprintChecker:
        size, obstacles, _start = _yard_parts(yard)
        return cls(size, obstacles, radius)

    def __init__(self, size: Point, obstacles: list[Polygon], radius: float) -> None:
        self.size, self.obstacles, self.radius = size, obstacles, radius

    def _outside(self, p: Point) -> bool:
        r = self.radius
        return not (r <= p[0] <= self.size[0] - r and r <= p[1] <= self.size[1] - r)

    def at(self, pose: Pose) -> tuple[bool, bool]:
        p = (pose.x, pose.y)
        return self.along(p, p)

    def along(self, a: Point, b: Point) -> tuple[bool, bool]:
        # the rectangle is convex: the segment stays inside it when both ends do
        outside = self._outside(a) or self._outside(b)
        hit = any(_segment_touches_polygon(a, b, poly, self.radius) for poly in self.obstacles)
        return outside, hit


def _segment_touches_polygon(a: Point, b: Point, polygon: Polygon, radius: float) -> bool:
    if _inside(a, polygon) or _inside(b, polygon):
        return True
    edges = zip(polygon, [*polygon[1:], polygon[0]], strict=True)
    return any(_segment_distance(a, b, p, q) <= radius for p, q in edges)


def _inside(p: Point, polygon: Polygon) -> bool:
    """Even-odd ray casting."""
    inside = False
    for (x1, y1), (x2, y2) in zip(polygon, [*polygon[1:], polygon[0]], strict=True):
        if (y1 > p[1]) != (y2 > p[1]):
            x_cross = x1 + (p[1] - y1) * (x2 - x1) / (y2 - y1)
            if p[0] < x_cross:
                inside = not inside
    return inside


def _point_segment_distance(p: Point, a: Point, b: Point) -> float:
    dx, dy = b[0] - a[0], b[1] - a[1]
    length2 = dx * dx + dy * dy
    u = 0.0 if length2 == 0 else ((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / length2
    u = min(1.0, max(0.0, u))
    return math.hypot(p[0] - (a[0] + u * dx), p[1] - (a[1] + u * dy))


def _cross(o: Point, a: Point, b: Point) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def _segment_distance(a: Point, b: Point, c: Point, d: Point) -> float:
    """Shortest distance between segments ab and cd (0 when they cross)."""
    d1, d2, d3, d4 = _cross(c, d, a), _cross(c, d, b), _cross(a, b, c), _cross(a, b, d)
    if ((d1 > 0) != (d2 > 0)) and ((d3 > 0) != (d4 > 0)) and d1 * d2 < 0 and d3 * d4 < 0:
        return 0.0
    return min(
        _point_segment_distance(a, c, d),
        _point_segment_distance(b, c, d),
        _point_segment_distance(c, a, b),
        _point_segment_distance(d, a, b),
    )


def _as_pose(value: Any) -> Pose:
    if isinstance(value, Pose):
        return value
    if isinstance(value, tuple | list):
        x, y, heading = value
        return Pose(float(x), float(y), float(heading))
    return Pose(float(value.x), float(value.y), float(value.heading_deg))  # e.g. a StartPose


def _yard_parts(yard: Any) -> tuple[Point, list[Polygon], Pose]:
    """Size, obstacle polygons and start of a `Yard` or of its JSON document."""
    if isinstance(yard, Mapping):
        size = (float(yard["size"][0]), float(yard["size"][1]))
        obstacles: list[Polygon] = [
            [(float(x), float(y)) for x, y in item["polygon"]] for item in yard.get("obstacles", [])
        ]
        start = yard.get("start", {"x": 0.0, "y": 0.0, "heading_deg": 0.0})
        pose = Pose(float(start["x"]), float(start["y"]), float(start["heading_deg"]))
        return size, obstacles, pose
    polygons: list[Polygon] = [list(obstacle.polygon) for obstacle in yard.obstacles]
    return (float(yard.size[0]), float(yard.size[1])), polygons, _as_pose(yard.start)
