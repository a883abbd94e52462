"""The objective language: JSON objects, each with a `kind` and its fields (docs/objectives.md).

    {"kind": "reach", "x": 2.0, "y": 1.0, "radius_m": 0.3, "stay_s": 2}
    {"kind": "reach", "landmark": "red-1", "radius_m": 0.6}
    {"kind": "reach", "zone": [[4, 6], [6, 6], [6, 8], [4, 8]]}
    {"kind": "photograph", "landmark": "red-1"}            (with `camera`: only that camera)
    {"kind": "waypoints", "points": [[1, 1], [2, 1]], "radius_m": 0.3}
    {"kind": "within", "seconds": 600}                     (or "uplinks": 3, or both)
    {"kind": "no_collision"}
    {"kind": "max_scripts", "count": 3}
    {"kind": "milestone", "name": "map_3d_complete"}       (team-sim runs)

Pydantic validates the shape (a field of the wrong type is refused with its name);
`validate.check_objectives` then checks them against the yard and the mission's kind.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Discriminator, Field, TypeAdapter, model_validator

MAX_OBJECTIVES = 20
MAX_POINTS = 50
MAX_ZONE_VERTICES = 64

Metres = Annotated[float, Field(ge=-1000, le=1000, allow_inf_nan=False, description="[m]")]
Radius = Annotated[float, Field(gt=0, le=100, allow_inf_nan=False, description="[m]")]
Point = tuple[Metres, Metres]
Name = Annotated[str, Field(min_length=1, max_length=64)]


class _Objective(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    title: str = Field(default="", max_length=200, description="what the student reads")


class Reach(_Objective):
    """Be inside a region and stay there `stay_s` seconds without leaving it."""

    kind: Literal["reach"]
    landmark: Name | None = Field(default=None, description="within radius_m of a landmark")
    x: Metres | None = None
    y: Metres | None = None
    radius_m: Radius = 0.5
    zone: list[Point] | None = Field(
        default=None, min_length=3, max_length=MAX_ZONE_VERTICES, description="a polygon [m]"
    )
    stay_s: float = Field(default=0.0, ge=0, le=3600, allow_inf_nan=False)

    @model_validator(mode="after")
    def _one_region(self) -> Reach:
        point = self.x is not None or self.y is not None
        if point and (self.x is None or self.y is None):
            raise ValueError("a point region needs both x and y")
        given = [
            name
            for name, on in (
                ("landmark", self.landmark is not None),
                ("x, y", point),
                ("zone", self.zone is not None),
            )
            if on
        ]
        if len(given) != 1:
            raise ValueError(
                "give exactly one region: landmark, x and y, or zone"
                + (f" (got {' and '.join(given)})" if given else "")
            )
        return self


class Photograph(_Objective):
    """Take a picture (a `capture` event) with `landmark` in view; no landmark: any picture."""

    kind: Literal["photograph"]
    landmark: Name | None = None
    camera: Name | None = Field(default=None, description="only pictures of this camera count")
    max_range_m: Radius = 3.0
    fov_deg: float = Field(
        default=60.0, gt=0, le=180, description="the rover camera's horizontal field of view"
    )


class Waypoints(_Objective):
    """Pass within radius_m of each point, in the order given."""

    kind: Literal["waypoints"]
    points: list[Point] = Field(min_length=1, max_length=MAX_POINTS)
    radius_m: Radius = 0.3


class Within(_Objective):
    """The mission's other objectives all met within `seconds` of the start and/or with at
    most `uplinks` commands sent up (without other objectives: the run ends within them)."""

    kind: Literal["within"]
    seconds: float | None = Field(default=None, gt=0, le=366 * 86400, allow_inf_nan=False)
    uplinks: int | None = Field(default=None, ge=1, le=100_000)

    @model_validator(mode="after")
    def _a_bound(self) -> Within:
        if self.seconds is None and self.uplinks is None:
            raise ValueError("give seconds, uplinks or both")
        return self


class NoCollision(_Objective):
    """Never touch an obstacle (met when the run ends without touching one)."""

    kind: Literal["no_collision"]


class MaxScripts(_Objective):
    """The mission's other objectives all met with at most `count` scripts sent."""

    kind: Literal["max_scripts"]
    count: int = Field(ge=1, le=10_000)


MILESTONES = {
    "occupancy_grid": "occupancy grid complete",
    "imaging": "imaging complete",
    "first_images": "first images at the base",
    "all_images": "all images at the base",
    "map_3d_complete": "3D map complete",
}


class Milestone(_Objective):
    """A team-sim run reaches a milestone (the simulation's `mission_phase` event)."""

    kind: Literal["milestone"]
    name: Literal["occupancy_grid", "imaging", "first_images", "all_images", "map_3d_complete"]


Objective = Annotated[
    Reach | Photograph | Waypoints | Within | NoCollision | MaxScripts | Milestone,
    Discriminator("kind"),
]
Objectives = Annotated[list[Objective], Field(max_length=MAX_OBJECTIVES)]
OBJECTIVES = TypeAdapter(list[Objective])
KINDS = ("reach", "photograph", "waypoints", "within", "no_collision", "max_scripts", "milestone")
# the objectives that bound the others, decided when the others are met
BUDGETS = ("within", "max_scripts")


def parse_objectives(raw: list[dict[str, object]]) -> list[Objective]:
    """Stored JSON to objectives (validated again: a stored list is always valid)."""
    return OBJECTIVES.validate_python(raw)
