from __future__ import annotations

import datetime as dt
from typing import Annotated, Any

from fastapi import Path, Response
from pydantic import BaseModel, ConfigDict, Field, StringConstraints, TypeAdapter
from typing_extensions import TypedDict

from server.accounts.models import Role
from server.core.pagination import Page

ClassName = Annotated[str, StringConstraints(min_length=1, max_length=200, strip_whitespace=True)]
# ids fit a 32-bit integer column; larger ones are refused (422) before any query
ID_MAX = 2**31 - 1
Id = Annotated[int, Field(ge=1, le=ID_MAX)]
IdPath = Annotated[int, Path(ge=1, le=ID_MAX)]


# (shared by the domains' read endpoints, as `Id` is)
def _row_type(model: type[BaseModel]) -> Any:
    fields = {name: field.annotation for name, field in model.model_fields.items()}
    return TypedDict(f"{model.__name__}Row", fields)  # type: ignore[operator]


def row_serializer(model: type[BaseModel]) -> TypeAdapter[Any]:
    """A serializer of dicts with the fields of `model`, in its order, to the JSON `model`
    gives (the same field types, so the same formats), with no validation pass: for rows
    read from typed columns, already of those types. A value of another type is an error
    (`dump_json(..., warnings="error")`), never a silently different answer."""
    return TypeAdapter(_row_type(model))


def json_response(serializer: TypeAdapter[Any], value: Any) -> Response:
    """`value` (of `serializer`'s dicts) as a JSON response; a value of a type other than
    its field's is an error, not an answer."""
    return Response(serializer.dump_json(value, warnings="error"), media_type="application/json")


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
