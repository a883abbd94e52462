"""The ten shipped missions, after chapter 4 of the dissertation: from a first look to
autonomous operations across a Mars-like link. A teacher instantiates one for a class with
`POST /api/missions {"template": slug, "yard_id", "rover_id", "class_ids"}`; the template
fills every field the request leaves out.

The objectives name places of the `mini` yard (the classroom); on another yard a template is
refused with the field that does not fit, unless the request gives its own `objectives`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal, get_args

from server.objectives.language import OBJECTIVES


@dataclass(frozen=True)
class Template:
    slug: str
    title: str
    teaches: str
    description: str
    kind: str
    uplink_delay_s: float
    downlink_delay_s: float
    objectives: list[dict[str, Any]]
    windows: dict[str, Any] | None = None
    params: dict[str, Any] = field(default_factory=dict)
    yard: str = "mini"

    def mission_fields(self) -> dict[str, Any]:
        """The fields of MissionCreate the template sets."""
        return {
            "title": self.title,
            "description": f"{self.description}\n\nTeaches: {self.teaches}",
            "kind": self.kind,
            "uplink_delay_s": self.uplink_delay_s,
            "downlink_delay_s": self.downlink_delay_s,
            "windows": self.windows,
            "params": dict(self.params),
            "objectives": [dict(o) for o in self.objectives],
        }


TEMPLATES: tuple[Template, ...] = (
    Template(
        "first-look",
        "1. A first look",
        "logging in, the run page, choosing a camera and taking a picture",
        "Log in, open the run, choose a camera and take a picture.",
        "teleop",
        0,
        0,
        [{"kind": "photograph", "title": "Take a picture with any camera"}],
    ),
    Template(
        "drive-to-landmark",
        "2. Drive to a landmark",
        "driving with the joystick and judging distance from the camera",
        "With no delay, drive to the red ball in the south-east corner and stop beside it.",
        "teleop",
        0,
        0,
        [
            {
                "kind": "reach",
                "landmark": "red-1",
                "radius_m": 0.8,
                "stay_s": 2,
                "title": "Stop within 0.8 m of red-1 for 2 s",
            },
            {"kind": "no_collision", "title": "Touch nothing"},
        ],
    ),
    Template(
        "drive-back-5s",
        "3. There and back with a 5 s delay",
        "why a delay makes joystick driving hard: move, wait, look",
        "Five seconds each way. Drive to the yellow ball by the south wall and back to the start.",
        "teleop",
        5,
        5,
        [
            {
                "kind": "waypoints",
                "points": [[4.0, 0.8], [1.0, 1.0]],
                "radius_m": 0.4,
                "title": "To the yellow ball, then home",
            },
            {"kind": "no_collision"},
            {"kind": "within", "seconds": 900, "title": "Within 15 minutes"},
        ],
    ),
    Template(
        "square-by-script",
        "4. A square by script",
        "the script language: forward, turn, repeat",
        "Drive a 1 m square with one script: east, north, west and south again.",
        "script",
        2,
        2,
        [
            # forward and turn are measured on the wheels, which slip: a correct script, from
            # the corner, misses the last one by 7 to 10 cm typically and by up to 26 cm in
            # 1 of 100 slip draws; 0.2 m failed 1 good student in 15. 0.3 m, as lesson 9 asks
            # of a rover driving by its camera's estimate, still fails a square a side short.
            {
                "kind": "waypoints",
                "points": [[2, 1], [2, 2], [1, 2], [1, 1]],
                "radius_m": 0.3,
                "title": "The square's corners in order",
            },
            {"kind": "max_scripts", "count": 1, "title": "One script"},
        ],
    ),
    Template(
        "find-the-ball",
        "5. Find the green ball",
        "searching with the camera and naming what you see",
        "Somewhere in the yard is a green ball by the north wall: find it and photograph it.",
        "script",
        2,
        2,
        [
            {"kind": "photograph", "landmark": "green-1", "title": "A picture of green-1"},
            {"kind": "no_collision"},
            {"kind": "max_scripts", "count": 6},
        ],
    ),
    Template(
        "moon-slalom",
        "6. Moon relay slalom (1.3 s)",
        "driving ahead of the picture: the Moon's 1.3 s light time",
        "The Moon is 1.3 light-seconds away. Slalom round the big rock without touching it.",
        "teleop",
        1.3,
        1.3,
        [
            {
                "kind": "waypoints",
                "points": [[2.2, 3.0], [3.8, 4.0], [2.2, 5.0]],
                "radius_m": 0.35,
                "title": "West, east, west of the rock",
            },
            {"kind": "no_collision"},
            {"kind": "within", "seconds": 900},
        ],
    ),
    Template(
        "windowed",
        "7. A communication window",
        "planning around windows: the uplink opens 20 s in every minute",
        "The uplink is open only 20 s in every minute. Reach the north-east corner.",
        "script",
        2,
        2,
        [
            {
                "kind": "reach",
                "zone": [[4, 6], [5.5, 6], [5.5, 7.5], [4, 7.5]],
                "title": "Park in the north-east corner",
            },
            {"kind": "max_scripts", "count": 3},
        ],
        windows={"up": {"period_s": 60, "open_s": 20, "offset_s": 0}, "down": None},
    ),
    Template(
        "mars-closest",
        "8. Mars at closest approach (3 min)",
        "autonomy: plan the whole traverse, send one script, wait and check",
        "Three minutes each way, as at Mars's closest approach: reach the target with one script.",
        "script",
        180,
        180,
        [
            {"kind": "reach", "x": 3.0, "y": 6.5, "radius_m": 0.4, "title": "Reach (3, 6.5)"},
            {"kind": "no_collision"},
            {"kind": "max_scripts", "count": 1},
        ],
    ),
    Template(
        "localize-then-go",
        "9. Localize first, then go",
        "visual localization: scan for landmarks, then drive by the estimate",
        "Start unsure of where you are: scan until localized, then go to the point by the "
        "estimate.",
        "script",
        5,
        5,
        [
            {
                "kind": "reach",
                "x": 4.5,
                "y": 2.5,
                "radius_m": 0.3,
                "stay_s": 1,
                "title": "Stop at (4.5, 2.5)",
            },
            {"kind": "max_scripts", "count": 2},
        ],
    ),
    Template(
        "team-mapping",
        "10. Team mapping of a building",
        "a heterogeneous team over intermittent links; steering a base's command pool",
        "Steer the base of a team (a drone, two ground rovers) until the 3D map is complete.",
        "teamsim",
        2,
        2,
        [
            {"kind": "milestone", "name": "map_3d_complete", "title": "The 3D map is complete"},
            {"kind": "max_scripts", "count": 20, "title": "At most 20 commands"},
        ],
        params={"case": 3, "seed": 1},
    ),
)

BY_SLUG = {template.slug: template for template in TEMPLATES}
TemplateSlug = Literal[
    "first-look",
    "drive-to-landmark",
    "drive-back-5s",
    "square-by-script",
    "find-the-ball",
    "moon-slalom",
    "windowed",
    "mars-closest",
    "localize-then-go",
    "team-mapping",
]
assert set(get_args(TemplateSlug)) == set(BY_SLUG), "TemplateSlug must list every template"

for _template in TEMPLATES:  # a template that does not parse is a bug: fail on import
    OBJECTIVES.validate_python(_template.objectives)
