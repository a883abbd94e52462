"""Runs: start one on a mission, see them, end them. The link adds /script, /messages, /stop."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Body, Query, status

from server.classes.schemas import ID_MAX, IdPath
from server.core.pagination import PageDep
from server.deps import CurrentUser, SessionDep
from server.runs import service
from server.runs.models import RunStatus
from server.runs.schemas import RunList, RunPublic, RunStart

router = APIRouter(prefix="/api", tags=["runs"])


@router.post(
    "/missions/{mission_id}/runs", response_model=RunPublic, status_code=status.HTTP_201_CREATED
)
async def start_run(
    mission_id: IdPath,
    session: SessionDep,
    user: CurrentUser,
    body: Annotated[RunStart | None, Body()] = None,
) -> RunPublic:
    """Starts driving the mission's rover; connect to `ws_path` next. 409 if another run
    drives the rover, unless a teacher sends `take_over: true`."""
    take_over = body.take_over if body else False
    return RunPublic.model_validate(await service.start_run(session, user, mission_id, take_over))


@router.get("/runs", response_model=RunList)
async def list_runs(
    session: SessionDep,
    user: CurrentUser,
    page: PageDep,
    mission_id: Annotated[int | None, Query(ge=1, le=ID_MAX)] = None,
    status: RunStatus | None = None,
) -> RunList:
    """The runs the caller sees, newest first: their own, their school's (teachers), those of
    missions they observe."""
    rows, total = await service.list_visible_runs(
        session, user, mission_id=mission_id, status=status, offset=page.offset, limit=page.limit
    )
    items = [RunPublic.model_validate(row) for row in rows]
    return RunList(items=items, total=total, offset=page.offset, limit=page.limit)


@router.get("/runs/{run_id}", response_model=RunPublic)
async def get_run(run_id: IdPath, session: SessionDep, user: CurrentUser) -> RunPublic:
    run, _access = await service.get_run_for(session, user, run_id)
    return RunPublic.model_validate(run)


@router.post("/runs/{run_id}/end", response_model=RunPublic)
async def end_run(run_id: IdPath, session: SessionDep, user: CurrentUser) -> RunPublic:
    """The driver or a teacher ends the run; 409 if it has already ended."""
    return RunPublic.model_validate(await service.end_run(session, user, run_id))
