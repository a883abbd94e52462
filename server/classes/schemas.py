from __future__ import annotations

import datetime as dt
from typing import Annotated

from fastapi import Path
from pydantic import BaseModel, ConfigDict, Field, StringConstraints

from server.accounts.models import Role
from server.core.pagination import Page

ClassName = Annotated[str, StringConstraints(min_length=1, max_length=200, strip_whitespace=True)]
# ids fit a 32-bit integer column; larger ones are refused (422) before any query
ID_MAX = 2**31 - 1
Id = Annotated[int, Field(ge=1, le=ID_MAX)]
IdPath = Annotated[int, Path(ge=1, le=ID_MAX)]


class ClassCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: ClassName


class ClassPublic(BaseModel):
    model_config = ConfigDict(from_attributes=True)
    id: int
    school_id: int
    name: str
    created_by_id: int | None
    created_at: dt.datetime


ClassList = Page[ClassPublic]


class ObservableClass(BaseModel):
    """A class a teacher may make an observer of a mission, named with its school."""

    id: int
    name: str
    school_id: int
    school_name: str


ObservableClassList = Page[ObservableClass]


class MemberAdd(BaseModel):
    model_config = ConfigDict(extra="forbid")
    user_id: Id


class MemberPublic(BaseModel):
    user_id: int
    username: str
    display_name: str
    role: Role
    added_at: dt.datetime


MemberList = Page[MemberPublic]
