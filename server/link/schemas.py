"""Schemas of the link's REST endpoints."""

from __future__ import annotations

import datetime as dt
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from server.core.pagination import Page
from server.link.models import MessageStatus
from server.link.topics import Direction, Priority


class ScriptSubmit(BaseModel):
    """A script and its place in the rover's command pool: a higher priority preempts a
    running script, which resumes afterwards or, with `preempt: "cancel"`, is cancelled."""

    text: str = Field(max_length=256 * 1024)
    priority: int = Field(default=50, ge=0, le=100)
    preempt: Literal["resume", "cancel"] = "resume"


class QueuedMessage(BaseModel):
    """A message accepted into a delay line (committed): its id and when it is due."""

    message_id: str
    seq: int
    sent_at: dt.datetime
    due_at: dt.datetime | None
    status: MessageStatus


class StopRequest(BaseModel):
    reason: str = Field(default="", max_length=200)


class LinkMessagePublic(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    message_id: str
    run_id: int
    direction: Direction
    seq: int
    op: str
    topic: str
    priority: Priority
    client_id: str | None
    user_id: int | None
    size_bytes: int
    status: MessageStatus
    late: bool
    expired: bool
    bypass: bool
    sent_at: dt.datetime
    departed_at: dt.datetime | None
    due_at: dt.datetime | None
    delivered_at: dt.datetime | None
    note: str


LinkMessageList = Page[LinkMessagePublic]
