"""The objectives domain's API shapes: verdicts of a run, templates, a class's results."""

from __future__ import annotations

import datetime as dt
from typing import Any

from pydantic import BaseModel, Field

from server.objectives.checker import Status
from server.runs.models import RunStatus


class ObjectiveVerdict(BaseModel):
    index: int
    kind: str
    title: str
    status: Status
    at: dt.datetime | None = Field(description="when it was decided")
    evidence: list[str] = Field(description="message ids (r12d7) and pose samples (pose:40)")
    reason: str | None = Field(description="why it failed")


class RunObjectives(BaseModel):
    run_id: int
    mission_id: int
    run_status: RunStatus
    met: int
    total: int
    scripts: int = Field(description="scripts sent up in the run")
    uplinks: int = Field(description="commands sent up in the run (scripts and teleop)")
    pose_source: str | None = Field(description="truth, estimate or odom: what placed the rover")
    objectives: list[ObjectiveVerdict]


class TemplatePublic(BaseModel):
    slug: str
    title: str
    teaches: str
    description: str
    yard: str = Field(description="the shipped yard whose places the objectives name")
    kind: str
    uplink_delay_s: float
    downlink_delay_s: float
    windows: dict[str, Any] | None
    params: dict[str, Any]
    objectives: list[dict[str, Any]]


class TemplateList(BaseModel):
    items: list[TemplatePublic]
    total: int


class ResultRow(BaseModel):
    """One student on one mission: their best attempt (most objectives met, then fastest)."""

    username: str
    user_id: int
    mission_id: int
    mission_title: str
    attempts: int
    best: int | None = Field(description="objectives met in the best attempt (None: no attempt)")
    objectives: int = Field(description="how many objectives the mission has")
    complete: bool = Field(description="every objective met in one attempt")
    best_run_id: int | None
    time_s: float | None = Field(
        description="best attempt: start to its last objective met, else its length"
    )
    scripts: int | None = Field(description="scripts the best attempt sent")


class ClassResults(BaseModel):
    class_id: int
    items: list[ResultRow]
    total: int


CSV_COLUMNS = (
    "username",
    "user_id",
    "mission_id",
    "mission_title",
    "attempts",
    "best",
    "objectives",
    "complete",
    "best_run_id",
    "time_s",
    "scripts",
)
