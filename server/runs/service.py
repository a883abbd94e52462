"""Rules of the runs domain: starting, taking over, ending and seeing runs.

A rover has one driving (active) run at a time: a second start answers 409, unless a teacher
(or admin) of the mission's school asks to take over, which ends the other run as
`taken_over` and starts theirs. The database enforces the rule too (a partial unique index),
so two racing starts cannot both win.
"""

from __future__ import annotations

import enum
from collections.abc import Sequence
from typing import Any

from sqlalchemy import Row
from sqlalchemy.exc import IntegrityError
from sqlalchemy.ext.asyncio import AsyncSession

from server.accounts.models import Role, User
from server.core.database import utcnow
from server.core.errors import Forbidden
from server.missions import service as missions
from server.missions.models import Mission, MissionKind
from server.missions.repository import member_links
from server.missions.service import MissionAccess
from server.rovers.errors import RoverBusy
from server.runs import repository
from server.runs.errors import MissionHasNoRover, RunNotActive, RunNotFound
from server.runs.models import Run, RunStatus
from server.runs.schemas import RunPublic


class RunAccess(enum.StrEnum):
    driver = "driver"  # the one who started it (a student, or the teacher who took over)
    teacher = "teacher"  # a teacher or admin of the mission's school: may stop or end it
    observer = "observer"  # read only


def _teaches(actor: User, mission: Mission) -> bool:
    return actor.role is Role.admin or (
        actor.role is Role.teacher and actor.school_id == mission.school_id
    )


async def _observes(session: AsyncSession, actor: User, mission: Mission) -> bool:
    links = await member_links(session, mission.id, actor.id)
    return any(link.observer or actor.role is Role.observer for link in links)


async def get_run_for(session: AsyncSession, user: User, run_id: int) -> tuple[Run, RunAccess]:
    """The run (with `run.mission` loaded) and what `user` may do with it.

    Raises NotFound if the run is outside the user's scope. The websocket code calls this
    for every message, so it is a couple of indexed queries.
    """
    run = await repository.get_run(session, run_id)
    if run is None:
        raise RunNotFound()
    if run.user_id == user.id:
        return run, RunAccess.driver
    if _teaches(user, run.mission):
        return run, RunAccess.teacher
    if await _observes(session, user, run.mission):
        return run, RunAccess.observer
    raise RunNotFound()


async def list_visible_runs(
    session: AsyncSession,
    actor: User,
    *,
    mission_id: int | None,
    status: RunStatus | None,
    offset: int,
    limit: int,
) -> tuple[list[Row[*tuple[Any, ...]]], int]:
    """A page of the runs `actor` sees, as rows with the columns of `runs`."""
    return await repository.list_runs(
        session, actor, mission_id=mission_id, status=status, offset=offset, limit=limit
    )


async def start_run(session: AsyncSession, actor: User, mission_id: int, take_over: bool) -> Run:
    mission, access = await missions.get_visible_mission(session, actor, mission_id)
    if access is MissionAccess.observe:
        raise Forbidden("Observers watch runs; they do not start them")
    if mission.rover_id is None and mission.kind is not MissionKind.teamsim:
        raise MissionHasNoRover()
    if mission.rover_id is not None:
        current = await repository.active_run_on_rover(session, mission.rover_id)
        if current is not None:
            if not take_over and current.user_id == actor.id:
                raise RoverBusy(f"You are already driving this rover in run {current.id}")
            if not take_over:
                raise RoverBusy("The rover is driven by another run; a teacher may take it over")
            if not _teaches(actor, mission):
                raise Forbidden("Only a teacher of this school may take over a run")
            current.status = RunStatus.taken_over
            current.ended_at = utcnow()
            await session.flush()
    run = Run(mission_id=mission.id, rover_id=mission.rover_id, user_id=actor.id)
    run.mission = mission
    session.add(run)
    try:
        await session.flush()
    except IntegrityError as exc:  # another start won the race for this rover
        raise RoverBusy() from exc
    return run


async def end_run(session: AsyncSession, actor: User, run_id: int) -> Run:
    """The driver or a teacher ends an active run (status `ended`)."""
    run, access = await get_run_for(session, actor, run_id)
    if access is RunAccess.observer:
        raise Forbidden("Observers may not end a run")
    if run.status is not RunStatus.active:
        raise RunNotActive(f"The run is already {run.status.value}")
    run.status = RunStatus.ended
    run.ended_at = utcnow()
    await session.flush()
    return run


async def public_runs(session: AsyncSession, runs: Sequence[Any]) -> list[dict[str, Any]]:
    """The runs (or rows of `runs`) as the API shows them (the fields of `RunPublic`), each
    with its websocket and its driver's and rover's name."""
    drivers, rovers = await repository.names_of_runs(session, runs)
    return [
        {
            **{name: getattr(run, name) for name in _RUN_COLUMNS},
            "ws_path": f"/ws/runs/{run.id}",
            "driver_name": drivers.get(run.user_id),
            "rover_name": rovers.get(run.rover_id) if run.rover_id is not None else None,
        }
        for run in runs
    ]


_RUN_COLUMNS = ("id", "mission_id", "rover_id", "user_id", "status", "started_at", "ended_at")


async def public_run(session: AsyncSession, run: Run) -> RunPublic:
    return RunPublic.model_validate((await public_runs(session, [run]))[0])
