"""A scripted student without a network: a script's expected path in the yard (the preview's
kinematics) turned into the record a simulated rover would leave: true poses, a `capture`
event per picture, step events where the rover would hit something, one uplink per script."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from rover_agent.script import parse_script
from rover_agent.script.preview import Pose, PreviewParams, preview
from rover_agent.script.program import Capture
from server.objectives.record import PoseSample, PoseSource, RoverEvent, RunRecord, Uplink

YARDS = Path(__file__).resolve().parents[3] / "localization" / "yards"


def yard_document(name: str = "mini") -> dict[str, Any]:
    document: dict[str, Any] = json.loads((YARDS / f"{name}.json").read_text())
    return document


def drive(
    record: RunRecord,
    text: str,
    yard: dict[str, Any],
    *,
    at: float,
    start: Pose | None = None,
    every_s: float = 0.2,
) -> Pose:
    """Append what the rover does running `text` sent at `at` (a 1 s delay up); returns its
    final pose."""
    program = parse_script(text)
    record.uplinks.append(
        Uplink(at, f"r{record.run_id}u{len(record.uplinks) + 1}", "/marsyard/script")
    )
    points = preview(program, yard, start, PreviewParams(sample_m=0.05))
    begin = at + 1.0
    last_t = -math.inf
    for n, point in enumerate(points):
        t = begin + point.t
        if t - last_t >= every_s or n == len(points) - 1:
            last_t = t
            record.poses.append(
                PoseSample(
                    t,
                    point.x,
                    point.y,
                    math.radians(point.heading_deg),
                    PoseSource.truth,
                    len(record.poses) + 1,
                )
            )
        if point.in_obstacle:
            record.events.append(
                RoverEvent(
                    t, f"e{len(record.events)}", "step_failed", "blocked: the rover hit an obstacle"
                )
            )
            break
    for step in program.expand():
        if isinstance(step.operation, Capture):
            shot = [p for p in points if p.step == step.index][-1]
            record.events.append(
                RoverEvent(
                    begin + shot.t,
                    f"r{record.run_id}d{len(record.events) + 1}",
                    "capture",
                    camera=step.operation.camera or "front",
                    pose=(shot.x, shot.y, math.radians(shot.heading_deg)),
                )
            )
    final = points[-1]
    return Pose(final.x, final.y, final.heading_deg)
