from __future__ import annotations

import datetime as dt

from pydantic import BaseModel, ConfigDict, Field

from server.core.pagination import Page
from server.runs.models import RunStatus


class RunStart(BaseModel):
    model_config = ConfigDict(extra="forbid")
    take_over: bool = Field(
        default=False,
        description="teachers: end the run now driving this rover (taken_over) and start this one",
    )


class RunPublic(BaseModel):
    model_config = ConfigDict(from_attributes=True)
    id: int
    mission_id: int
    rover_id: int | None
    user_id: int
    status: RunStatus
    started_at: dt.datetime
    ended_at: dt.datetime | None
    ws_path: str = Field(description="the run's websocket, /ws/runs/{id}")
    # one name per thing, for everyone who sees the run (an observer may list no users)
    driver_name: str | None = Field(default=None, description="the driver's display name")
    rover_name: str | None = Field(default=None, description="the rover's name")


RunList = Page[RunPublic]


class RunDetail(RunPublic):
    """One run, with its mission's yard: the console asks for the mission and the yard at once."""

    yard_id: int = Field(description="the yard of the run's mission")


class PreviewStart(BaseModel):
    model_config = ConfigDict(extra="forbid")
    x: float = Field(ge=-1000, le=1000, description="m, east")
    y: float = Field(ge=-1000, le=1000, description="m, north")
    heading_deg: float = Field(ge=-3600, le=3600, description="deg, counter-clockwise from east")


class PreviewRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")
    text: str = Field(max_length=256 * 1024)
    start: PreviewStart | None = Field(
        default=None, description="where the rover is; by default the yard's start"
    )


class PreviewPoint(BaseModel):
    x: float
    y: float
    heading_deg: float
    t: float = Field(description="expected seconds since the script starts")
    step: int = Field(description="0-based step; -1 is the start")
    line: int
    outside: bool = Field(description="the way to this point leaves the yard")
    in_obstacle: bool = Field(description="the way to this point touches an obstacle")


class PreviewAnswer(BaseModel):
    points: list[PreviewPoint]
    duration_s: float
    first_problem: PreviewPoint | None = Field(
        description="the first point that leaves the yard or touches an obstacle"
    )
