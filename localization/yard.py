"""Yards: the one JSON description of a place, read by the simulator, the localizer and the server.

A yard document (metres and degrees; x east, y north, heading counter-clockwise from east)::

    {"name": "mini", "kind": "virtual", "title": "Mini Mars Yard", "size": [6.0, 8.0],
     "walls": [[[0, 0], [6, 0], [6, 8], [0, 8], [0, 0]]],
     "obstacles": [{"polygon": [[2, 2], [2.5, 2], [2.5, 2.6]], "height": 0.3}],
     "landmarks": [
        {"id": "red-1", "kind": "sphere", "x": 0.2, "y": 4.0, "z": 0.15, "diameter": 0.2,
         "color": {"hsv": [0, 200, 180], "spread": [8, 40, 40]}},
        {"id": "tag-7", "kind": "apriltag", "x": 3.0, "y": 7.95, "z": 0.3, "size": 0.16,
         "family": "tag36h11", "tag_id": 7, "facing_deg": 270}],
     "cameras": [{"name": "ne", "x": 5.8, "y": 7.8, "z": 2.2, "heading_deg": 225,
                  "pitch_deg": -35, "fov_deg": 70, "resolution": [640, 480]}],
     "start": {"x": 1.0, "y": 1.0, "heading_deg": 90},
     "paths": {"lap": [[1, 1], [5, 1], [5, 7], [1, 7], [1, 1]]}}

Colours are OpenCV HSV (hue 0..180, saturation and value 0..255). `load_yard` accepts a shipped
name (see `shipped_yard_names`) or a file path; a wrong or missing field raises `YardError`
naming the file and the field.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

YARDS_DIR = Path(__file__).with_name("yards")
Point = tuple[float, float]


class YardError(ValueError):
    """A yard document is malformed; the message names the file and the field."""


@dataclass(frozen=True)
class ColorModel:
    """A landmark's colour: mean OpenCV HSV and the spread (one standard deviation) of each."""

    hsv: tuple[float, float, float]
    spread: tuple[float, float, float]


@dataclass(frozen=True)
class SphereLandmark:
    """A coloured ball of known diameter [m] whose centre is at (x, y, z) [m]."""

    id: str
    x: float
    y: float
    z: float
    diameter: float
    color: ColorModel
    kind: str = "sphere"


@dataclass(frozen=True)
class TagLandmark:
    """An AprilTag: centre (x, y, z) [m], black-square side `size` [m], facing `facing_deg`."""

    id: str
    x: float
    y: float
    z: float
    size: float
    family: str
    tag_id: int
    facing_deg: float
    kind: str = "apriltag"


Landmark = SphereLandmark | TagLandmark


@dataclass(frozen=True)
class Obstacle:
    """A prism: a polygon on the floor [m] extruded to `height` [m]."""

    polygon: tuple[Point, ...]
    height: float


@dataclass(frozen=True)
class YardCamera:
    """A fixed camera of the yard."""

    name: str
    x: float
    y: float
    z: float
    heading_deg: float
    pitch_deg: float
    fov_deg: float
    resolution: tuple[int, int]


@dataclass(frozen=True)
class StartPose:
    x: float
    y: float
    heading_deg: float


@dataclass(frozen=True)
class Yard:
    """A parsed yard document; `to_dict()` gives the JSON document back."""

    name: str
    kind: str
    title: str
    size: tuple[float, float]
    walls: tuple[tuple[Point, ...], ...]
    obstacles: tuple[Obstacle, ...]
    landmarks: tuple[Landmark, ...]
    cameras: tuple[YardCamera, ...]
    start: StartPose
    paths: dict[str, tuple[Point, ...]]

    def landmark(self, landmark_id: str) -> Landmark:
        """The landmark of that id (KeyError if none)."""
        for landmark in self.landmarks:
            if landmark.id == landmark_id:
                return landmark
        raise KeyError(landmark_id)

    def spheres(self) -> tuple[SphereLandmark, ...]:
        return tuple(lm for lm in self.landmarks if isinstance(lm, SphereLandmark))

    def tags(self) -> tuple[TagLandmark, ...]:
        return tuple(lm for lm in self.landmarks if isinstance(lm, TagLandmark))

    def to_dict(self) -> dict[str, Any]:
        """The yard's JSON document (plain dicts, lists, numbers and strings)."""
        return {
            "name": self.name,
            "kind": self.kind,
            "title": self.title,
            "size": list(self.size),
            "walls": [[list(p) for p in wall] for wall in self.walls],
            "obstacles": [
                {"polygon": [list(p) for p in o.polygon], "height": o.height}
                for o in self.obstacles
            ],
            "landmarks": [_landmark_dict(lm) for lm in self.landmarks],
            "cameras": [
                {
                    "name": c.name,
                    "x": c.x,
                    "y": c.y,
                    "z": c.z,
                    "heading_deg": c.heading_deg,
                    "pitch_deg": c.pitch_deg,
                    "fov_deg": c.fov_deg,
                    "resolution": list(c.resolution),
                }
                for c in self.cameras
            ],
            "start": {"x": self.start.x, "y": self.start.y, "heading_deg": self.start.heading_deg},
            "paths": {name: [list(p) for p in points] for name, points in self.paths.items()},
        }


def _landmark_dict(lm: Landmark) -> dict[str, Any]:
    if isinstance(lm, SphereLandmark):
        return {
            "id": lm.id,
            "kind": "sphere",
            "x": lm.x,
            "y": lm.y,
            "z": lm.z,
            "diameter": lm.diameter,
            "color": {"hsv": list(lm.color.hsv), "spread": list(lm.color.spread)},
        }
    return {
        "id": lm.id,
        "kind": "apriltag",
        "x": lm.x,
        "y": lm.y,
        "z": lm.z,
        "size": lm.size,
        "family": lm.family,
        "tag_id": lm.tag_id,
        "facing_deg": lm.facing_deg,
    }


def shipped_yard_names() -> list[str]:
    """Names of the yards shipped in `localization/yards/`, sorted."""
    return sorted(path.stem for path in YARDS_DIR.glob("*.json"))


def load_yard(name_or_path: str | os.PathLike[str]) -> Yard:
    """Load a shipped yard by name (e.g. "mini") or a yard file by path."""
    text = os.fspath(name_or_path)
    path = YARDS_DIR / f"{text}.json" if text in shipped_yard_names() else Path(text)
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
    except OSError as error:
        known = ", ".join(shipped_yard_names())
        raise YardError(
            f"{path}: cannot read ({error.strerror}); shipped yards: {known}"
        ) from error
    except json.JSONDecodeError as error:
        raise YardError(f"{path}: invalid JSON at line {error.lineno} col {error.colno}") from error
    return yard_from_dict(document, str(path))


def yard_from_dict(document: Any, source: str = "<yard>") -> Yard:
    """Validate a yard document; errors name `source` and the field."""
    r = _Reader(source)
    doc = r.obj(document, "")
    size = r.numbers(r.get(doc, "size", ""), "size", 2)
    if size[0] <= 0 or size[1] <= 0:
        r.fail("size", "must be positive")
    landmarks = tuple(
        r.landmark(item, f"landmarks[{i}]")
        for i, item in enumerate(r.list(r.get(doc, "landmarks", ""), "landmarks"))
    )
    ids = [lm.id for lm in landmarks]
    for i, landmark_id in enumerate(ids):
        if ids.index(landmark_id) != i:
            r.fail(f"landmarks[{i}].id", f"duplicate id {landmark_id!r}")
    paths_doc = r.obj(r.get(doc, "paths", ""), "paths")
    start = r.obj(r.get(doc, "start", ""), "start")
    return Yard(
        name=r.string(r.get(doc, "name", ""), "name"),
        kind=r.choice(r.get(doc, "kind", ""), "kind", ("virtual", "physical")),
        title=r.string(r.get(doc, "title", ""), "title"),
        size=(size[0], size[1]),
        walls=tuple(
            r.points(wall, f"walls[{i}]")
            for i, wall in enumerate(r.list(r.get(doc, "walls", ""), "walls"))
        ),
        obstacles=tuple(
            r.obstacle(item, f"obstacles[{i}]")
            for i, item in enumerate(r.list(doc.get("obstacles", []), "obstacles"))
        ),
        landmarks=landmarks,
        cameras=tuple(
            r.camera(item, f"cameras[{i}]")
            for i, item in enumerate(r.list(doc.get("cameras", []), "cameras"))
        ),
        start=StartPose(
            r.number(r.get(start, "x", "start"), "start.x"),
            r.number(r.get(start, "y", "start"), "start.y"),
            r.number(r.get(start, "heading_deg", "start"), "start.heading_deg"),
        ),
        paths={name: r.points(points, f"paths.{name}") for name, points in paths_doc.items()},
    )


class _Reader:
    """Field checks that raise YardError naming the source and the field."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, field: str, problem: str) -> None:
        raise YardError(f"{self.source}: {field}: {problem}")

    def get(self, doc: dict[str, Any], key: str, prefix: str) -> Any:
        if key not in doc:
            self.fail(f"{prefix}.{key}" if prefix else key, "missing")
        return doc[key]

    def obj(self, value: Any, field: str) -> dict[str, Any]:
        if not isinstance(value, dict):
            self.fail(field or "document", "expected an object")
        return value

    def list(self, value: Any, field: str) -> list[Any]:
        if not isinstance(value, list):
            self.fail(field, "expected a list")
        return value

    def string(self, value: Any, field: str) -> str:
        if not isinstance(value, str) or not value:
            self.fail(field, "expected a non-empty string")
        return value

    def choice(self, value: Any, field: str, options: tuple[str, ...]) -> str:
        if value not in options:
            self.fail(field, f"expected one of {', '.join(options)}, got {value!r}")
        return str(value)

    def number(self, value: Any, field: str, positive: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            self.fail(field, f"expected a number, got {value!r}")
        if positive and value <= 0:
            self.fail(field, "must be positive")
        return float(value)

    def numbers(self, value: Any, field: str, count: int) -> tuple[float, ...]:
        items = self.list(value, field)
        if len(items) != count:
            self.fail(field, f"expected {count} numbers")
        return tuple(self.number(v, f"{field}[{i}]") for i, v in enumerate(items))

    def points(self, value: Any, field: str) -> tuple[Point, ...]:
        items = self.list(value, field)
        if len(items) < 2:
            self.fail(field, "expected at least two points")
        points = [self.numbers(p, f"{field}[{i}]", 2) for i, p in enumerate(items)]
        return tuple((p[0], p[1]) for p in points)

    def obstacle(self, value: Any, field: str) -> Obstacle:
        doc = self.obj(value, field)
        polygon = self.points(self.get(doc, "polygon", field), f"{field}.polygon")
        if len(polygon) < 3:
            self.fail(f"{field}.polygon", "expected at least three points")
        return Obstacle(polygon, self.number(self.get(doc, "height", field), f"{field}.height"))

    def camera(self, value: Any, field: str) -> YardCamera:
        doc = self.obj(value, field)
        num = {
            key: self.number(self.get(doc, key, field), f"{field}.{key}")
            for key in ("x", "y", "z", "heading_deg", "pitch_deg", "fov_deg")
        }
        resolution = self.numbers(self.get(doc, "resolution", field), f"{field}.resolution", 2)
        return YardCamera(
            name=self.string(self.get(doc, "name", field), f"{field}.name"),
            resolution=(int(resolution[0]), int(resolution[1])),
            **num,
        )

    def landmark(self, value: Any, field: str) -> Landmark:
        doc = self.obj(value, field)
        kind = self.choice(self.get(doc, "kind", field), f"{field}.kind", ("sphere", "apriltag"))
        landmark_id = self.string(self.get(doc, "id", field), f"{field}.id")
        x, y, z = (self.number(self.get(doc, k, field), f"{field}.{k}") for k in ("x", "y", "z"))
        if kind == "sphere":
            color = self.obj(self.get(doc, "color", field), f"{field}.color")
            hsv = self.numbers(self.get(color, "hsv", f"{field}.color"), f"{field}.color.hsv", 3)
            spread = self.numbers(
                self.get(color, "spread", f"{field}.color"), f"{field}.color.spread", 3
            )
            if min(spread) <= 0:
                self.fail(f"{field}.color.spread", "must be positive")
            diameter = self.number(self.get(doc, "diameter", field), f"{field}.diameter", True)
            model = ColorModel((hsv[0], hsv[1], hsv[2]), (spread[0], spread[1], spread[2]))
            return SphereLandmark(landmark_id, x, y, z, diameter, model)
        family = self.choice(self.get(doc, "family", field), f"{field}.family", ("tag36h11",))
        tag_id = self.get(doc, "tag_id", field)
        if isinstance(tag_id, bool) or not isinstance(tag_id, int) or not 0 <= tag_id < 587:
            self.fail(f"{field}.tag_id", "expected an integer 0..586")
        return TagLandmark(
            id=landmark_id,
            x=x,
            y=y,
            z=z,
            size=self.number(self.get(doc, "size", field), f"{field}.size", True),
            family=family,
            tag_id=tag_id,
            facing_deg=self.number(self.get(doc, "facing_deg", field), f"{field}.facing_deg"),
        )
