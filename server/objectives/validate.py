"""Objectives checked against the mission they belong to: its yard's map and its kind.

Errors are the API's 422 shape, naming the field: `{"loc": ["body", "objectives", 0,
"landmark"], "msg": ..., "type": "value_error"}`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from server.objectives import language as lang
from server.objectives.yardmap import YardMap

# what a team-sim run records: no rover, no poses, no pictures
TEAMSIM_KINDS = frozenset({"within", "max_scripts", "milestone"})


def _error(index: int, field: str | None, message: str) -> dict[str, Any]:
    loc: list[Any] = ["body", "objectives", index]
    if field is not None:
        loc.append(field)
    return {"loc": loc, "msg": message, "type": "value_error"}


def objective_errors(
    objectives: Sequence[lang.Objective], yard: YardMap, mission_kind: str
) -> list[dict[str, Any]]:
    """Every problem of `objectives` on a mission of `mission_kind` in `yard` ([]: none)."""
    errors: list[dict[str, Any]] = []
    known = ", ".join(sorted(yard.landmarks)) or "none"
    for i, objective in enumerate(objectives):
        if mission_kind == "teamsim" and objective.kind not in TEAMSIM_KINDS:
            errors.append(
                _error(
                    i,
                    "kind",
                    f"a {objective.kind} objective cannot be checked on a teamsim mission "
                    f"(it may use {', '.join(sorted(TEAMSIM_KINDS))})",
                )
            )
            continue
        if mission_kind != "teamsim" and isinstance(objective, lang.Milestone):
            errors.append(_error(i, "kind", "milestone objectives are for teamsim missions"))
            continue
        landmark = getattr(objective, "landmark", None)
        if landmark is not None and landmark not in yard.landmarks:
            errors.append(
                _error(i, "landmark", f"no landmark {landmark!r} in yard {yard.name} ({known})")
            )
        if isinstance(objective, lang.Photograph) and objective.camera is not None:
            if objective.camera in yard.cameras or objective.camera == "front":
                pass
            else:
                cameras = ", ".join(["front", *sorted(yard.cameras)])
                errors.append(_error(i, "camera", f"no camera {objective.camera!r} ({cameras})"))
        for field, points in _points(objective):
            for j, (x, y) in enumerate(points):
                if not yard.contains(x, y):
                    width, height = yard.size
                    errors.append(
                        _error(
                            i,
                            field,
                            f"point {j} ({x:g}, {y:g}) is outside yard {yard.name} "
                            f"(0..{width:g} x 0..{height:g} m)",
                        )
                    )
    return errors


def _points(objective: lang.Objective) -> list[tuple[str, list[tuple[float, float]]]]:
    if isinstance(objective, lang.Reach):
        if objective.zone is not None:
            return [("zone", list(objective.zone))]
        if objective.x is not None and objective.y is not None:
            return [("x", [(objective.x, objective.y)])]
    if isinstance(objective, lang.Waypoints):
        return [("points", list(objective.points))]
    return []
