from __future__ import annotations

import datetime as dt
from collections.abc import Mapping, Sequence
from typing import Annotated, Any

import orjson
from fastapi import Path, Response
from pydantic import BaseModel, ConfigDict, Field, StringConstraints, TypeAdapter
from sqlalchemy import Row
from typing_extensions import TypedDict

from server.accounts.models import Role
from server.core.pagination import Page, PageParams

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


def page_serializer(model: type[BaseModel]) -> TypeAdapter[Any]:
    """`row_serializer` of a page (`Page[model]`'s JSON) of such dicts."""
    page = {"items": list[_row_type(model)], "total": int, "offset": int, "limit": int}  # type: ignore[misc]
    return TypeAdapter(TypedDict(f"{model.__name__}RowPage", page))  # type: ignore[operator]


def as_dicts(
    rows: Sequence[Row[*tuple[Any, ...]]],
    model: type[BaseModel],
    renamed: Mapping[str, str] | None = None,
) -> list[dict[str, Any]]:
    """Rows as dicts of `model`'s fields in its order (for `row_serializer`), each field
    from the row's column of its name (or of the name `renamed` gives it)."""
    if not rows:
        return []
    columns = rows[0]._fields
    renamed = renamed or {}
    fields = [name for name in model.model_fields if renamed.get(name, name) in columns]
    at = [columns.index(renamed.get(name, name)) for name in fields]
    return [{name: row[i] for name, i in zip(fields, at, strict=True)} for row in rows]


def json_response(serializer: TypeAdapter[Any], value: Any) -> Response:
    """`value` (of `serializer`'s dicts) as a JSON response; a value of a type other than
    its field's is an error, not an answer."""
    return Response(serializer.dump_json(value, warnings="error"), media_type="application/json")


def page_json(
    serializer: TypeAdapter[Any], items: list[dict[str, Any]], total: int, page: PageParams
) -> Response:
    """A page of `items` (dicts of `page_serializer`'s model) as a JSON response."""
    listed = {"items": items, "total": total, "offset": page.offset, "limit": page.limit}
    return json_response(serializer, listed)


def plain_page_json(items: list[dict[str, Any]], total: int, page: PageParams) -> Response:
    """A page of `items` as JSON, written by orjson: for the busiest lists, whose rows are
    dicts of a schema's fields in its order holding only plain JSON values (str, int, float,
    bool, None, lists and dicts of them), string enums, UTC datetimes and `orjson.Fragment`s
    of JSON the schema itself wrote (a nested model's `model_dump_json()`). For those orjson
    writes what pydantic writes, byte for byte (shortest round-trip floats, dates as
    `...Z`; tests/server/domains/test_read_answers.py holds every list to its schema's
    JSON), at a fifth of the cost of `page_json`. Unlike `page_json` nothing checks a value
    against its field's type: the caller's columns give the types."""
    listed = {"items": items, "total": total, "offset": page.offset, "limit": page.limit}
    return Response(orjson.dumps(listed, option=orjson.OPT_UTC_Z), media_type="application/json")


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
