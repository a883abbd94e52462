"""Yards: the shipped ones and those an admin adds."""

from __future__ import annotations

from typing import Annotated, Any

import orjson
from fastapi import APIRouter, Body, Query, Response, status

from server.classes.schemas import ID_MAX, IdPath
from server.core.pagination import PageDep, PlainPage
from server.deps import CurrentAdmin, CurrentUser, SessionDep
from server.yards import service
from server.yards.schemas import YardList, YardPublic

router = APIRouter(prefix="/api/yards", tags=["yards"])
_YARD_PAGE = PlainPage(YardPublic)

YARD_EXAMPLE = {
    "name": "hall",
    "kind": "physical",
    "title": "School hall",
    "size": [10.0, 8.0],
    "walls": [[[0, 0], [10, 0], [10, 8], [0, 8], [0, 0]]],
    "landmarks": [],
    "start": {"x": 1.0, "y": 1.0, "heading_deg": 90},
    "paths": {},
}


@router.get("", response_model=YardList)
async def list_yards(session: SessionDep, user: CurrentUser, page: PageDep) -> Response:
    """The shared yards and the caller's school's own, each with its map."""
    rows, total = await service.list_visible_yards(session, user, page.offset, page.limit)
    # plain values of typed columns, written by orjson as the schema writes them; the map as
    # its document's stored text, compact JSON as orjson (and so the schema) writes it: no
    # parse and no second writing of a map of many points, the dearest part of the list
    items = _YARD_PAGE.items(rows)
    for item in items:
        item["map"] = orjson.Fragment(item["map"])
    return _YARD_PAGE.response(items, total, page)


@router.get("/{yard_id}", response_model=YardPublic)
async def get_yard(yard_id: IdPath, session: SessionDep, user: CurrentUser) -> YardPublic:
    return YardPublic.model_validate(await service.get_visible_yard(session, user, yard_id))


@router.post("", response_model=YardPublic, status_code=status.HTTP_201_CREATED)
async def create_yard(
    document: Annotated[dict[str, Any], Body(examples=[YARD_EXAMPLE])],
    session: SessionDep,
    admin: CurrentAdmin,
    school_id: Annotated[int | None, Query(ge=1, le=ID_MAX)] = None,
) -> YardPublic:
    """Adds a yard from its document (the format of `localization.yard`; 422 names the
    field that is wrong). `?school_id=` keeps it to one school; without it, every school
    sees it."""
    return YardPublic.model_validate(await service.create_yard(session, document, school_id))
