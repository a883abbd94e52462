from __future__ import annotations

import datetime as dt
from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field, StringConstraints

from server.accounts.models import Role
from server.core.pagination import Page

Username = Annotated[
    str, StringConstraints(min_length=3, max_length=64, pattern=r"^[A-Za-z0-9_.@-]+$")
]
Password = Annotated[str, StringConstraints(min_length=8, max_length=256)]
DisplayName = Annotated[str, StringConstraints(max_length=200)]
SchoolName = Annotated[str, StringConstraints(min_length=1, max_length=200, strip_whitespace=True)]


class SchoolCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: SchoolName


class SchoolPublic(BaseModel):
    model_config = ConfigDict(from_attributes=True)
    id: int
    name: str
    created_at: dt.datetime


SchoolList = Page[SchoolPublic]


class UserCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")
    username: Username
    password: Password
    role: Role
    display_name: DisplayName | None = None
    school_id: int | None = Field(default=None, ge=1, le=2**31 - 1)
    may_own_rovers: bool = False


class UserUpdate(BaseModel):
    """Every field optional; only the fields sent are applied."""

    model_config = ConfigDict(extra="forbid")
    display_name: DisplayName | None = None
    password: Password | None = None
    role: Role | None = None
    is_active: bool | None = None
    may_own_rovers: bool | None = None


class UserPublic(BaseModel):
    model_config = ConfigDict(from_attributes=True)
    id: int
    username: str
    display_name: str
    role: Role
    school_id: int
    is_active: bool
    may_own_rovers: bool
    created_at: dt.datetime


UserList = Page[UserPublic]


class LoginRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")
    username: Annotated[str, StringConstraints(min_length=1, max_length=64)]
    password: Annotated[str, StringConstraints(min_length=1, max_length=256)]


class LoginResponse(BaseModel):
    user: UserPublic
    csrf_token: str


class TokenResponse(BaseModel):
    access_token: str
    token_type: str = "bearer"


# --- many students at once, generated passwords ---------------------------------------

MAX_BULK_USERS = 100


class BulkPerson(BaseModel):
    model_config = ConfigDict(extra="forbid")
    username: Username
    display_name: DisplayName | None = None


class BulkUserCreate(BaseModel):
    """A class list: every account is made with a generated password, or none is."""

    model_config = ConfigDict(extra="forbid")
    people: Annotated[list[BulkPerson], Field(min_length=1, max_length=MAX_BULK_USERS)]
    role: Role = Role.student
    class_id: int | None = Field(default=None, ge=1, le=2**31 - 1, description="join this class")
    school_id: int | None = Field(default=None, ge=1, le=2**31 - 1, description="admins only")


class UserWithPassword(BaseModel):
    """An account and its generated password, shown in this answer only."""

    user: UserPublic
    password: str


class BulkUserCreated(BaseModel):
    items: list[UserWithPassword]
