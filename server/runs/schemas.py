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


RunList = Page[RunPublic]
