"""Plane geometry of the yard map for the checker: polygons, segments, discs. Pure functions.

Points are (x, y) [m]; polygons are vertex lists, closed implicitly.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

Point = tuple[float, float]
Polygon = Sequence[Point]


def inside_polygon(x: float, y: float, polygon: Polygon) -> bool:
    """Even-odd rule (ray cast to +x)."""
    inside = False
    n = len(polygon)
    for i in range(n):
        x1, y1 = polygon[i]
        x2, y2 = polygon[(i + 1) % n]
        if (y1 > y) != (y2 > y) and x < x1 + (y - y1) * (x2 - x1) / (y2 - y1):
            inside = not inside
    return inside


def distance_to_segment(x: float, y: float, a: Point, b: Point) -> float:
    ax, ay = a
    dx, dy = b[0] - ax, b[1] - ay
    length2 = dx * dx + dy * dy
    t = 0.0 if length2 == 0 else max(0.0, min(1.0, ((x - ax) * dx + (y - ay) * dy) / length2))
    return math.hypot(x - (ax + t * dx), y - (ay + t * dy))


def distance_to_polygon(x: float, y: float, polygon: Polygon) -> float:
    """0 inside, else the distance to the nearest edge [m]."""
    if inside_polygon(x, y, polygon):
        return 0.0
    n = len(polygon)
    return min(distance_to_segment(x, y, polygon[i], polygon[(i + 1) % n]) for i in range(n))


def _cross(o: Point, a: Point, b: Point) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def segments_cross(p1: Point, p2: Point, q1: Point, q2: Point) -> bool:
    """Proper crossing or touching of segments p1p2 and q1q2."""
    d1, d2 = _cross(q1, q2, p1), _cross(q1, q2, p2)
    d3, d4 = _cross(p1, p2, q1), _cross(p1, p2, q2)
    if ((d1 > 0) != (d2 > 0)) and ((d3 > 0) != (d4 > 0)) and d1 and d2 and d3 and d4:
        return True

    def on(o: Point, a: Point, b: Point, d: float) -> bool:
        return (
            d == 0
            and min(o[0], a[0]) <= b[0] <= max(o[0], a[0])
            and min(o[1], a[1]) <= b[1] <= max(o[1], a[1])
        )

    return on(q1, q2, p1, d1) or on(q1, q2, p2, d2) or on(p1, p2, q1, d3) or on(p1, p2, q2, d4)


def segment_hits_polygon(a: Point, b: Point, polygon: Polygon) -> bool:
    """Whether the segment ab enters the polygon (crosses an edge or lies inside)."""
    if inside_polygon(*a, polygon) or inside_polygon(*b, polygon):
        return True
    n = len(polygon)
    return any(segments_cross(a, b, polygon[i], polygon[(i + 1) % n]) for i in range(n))


def wrap(angle: float) -> float:
    """An angle in (-pi, pi] [rad]."""
    return math.atan2(math.sin(angle), math.cos(angle))
