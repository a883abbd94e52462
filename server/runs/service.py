"""Rules of the runs domain: starting, taking over, ending and seeing runs.

A rover has one driving (active) run at a time: a second start answers 409, unless a teacher
(or admin) of the mission's school asks to take over, which ends the other run as
`taken_over` and starts theirs. The database enforces the rule too (a partial unique index),
so two racing starts cannot both win.
"""

from __future__ import annotations

import datetime as dt
import enum
from collections.abc import Callable, Sequence
from typing import Any

from sqlalchemy import Row
from sqlalchemy.exc import IntegrityError
from sqlalchemy.ext.asyncio import AsyncSession
from sqlalchemy.orm.attributes import set_committed_value

from server.accounts.models import Role, User
from server.core.database import utcnow
from server.core.errors import Forbidden
from server.core.unit_of_work import after_commit, held_by
from server.missions import service as missions
from server.missions.errors import MissionNotFound
from server.missions.models import Mission, MissionKind
from server.missions.service import MissionAccess
from server.rovers.errors import RoverBusy
from server.runs import repository
from server.runs.errors import MissionHasNoRover, RunNotActive, RunNotFound
from server.runs.models import Run, RunStatus, StartedRun
from server.runs.schemas import RunPublic


class RunAccess(enum.StrEnum):
    driver = "driver"  # the one who started it (a student, or the teacher who took over)
    teacher = "teacher"  # a teacher or admin of the mission's school: may stop or end it
    observer = "observer"  # read only


def _teaches(actor: User, mission: Mission) -> bool:
    return _teaches_school(actor, mission.school_id)


def _teaches_school(actor: User, school_id: int) -> bool:
    return actor.role is Role.admin or (actor.role is Role.teacher and actor.school_id == school_id)


def access_of(user: User, driver_id: int, school_id: int, observed: bool) -> RunAccess:
    """What `user` may do with a run of `driver_id` on a mission of `school_id` that they
    observe or not (`repository.observed`); NotFound if the run is outside their scope."""
    if driver_id == user.id:
        return RunAccess.driver
    if _teaches_school(user, school_id):
        return RunAccess.teacher
    if observed:
        return RunAccess.observer
    raise RunNotFound()


async def _access(
    session: AsyncSession, user: User, driver_id: int, mission_id: int, school_id: int
) -> RunAccess:
    """As `access_of`, whether `user` observes the mission read only if it matters."""
    if driver_id == user.id or _teaches_school(user, school_id):
        return access_of(user, driver_id, school_id, observed=False)
    observed = await repository.observes_mission(session, user, mission_id)
    return access_of(user, driver_id, school_id, observed)


async def get_run_for(session: AsyncSession, user: User, run_id: int) -> tuple[Run, RunAccess]:
    """The run (with `run.mission` loaded) and what `user` may do with it.

    Raises NotFound if the run is outside the user's scope. The websocket code calls this
    for every message, so it is a couple of indexed queries.
    """
    run = await repository.get_run(session, run_id)
    if run is None:
        raise RunNotFound()
    return run, await _access(session, user, run.user_id, run.mission_id, run.mission.school_id)


async def get_run_row_for(
    session: AsyncSession, user: User, run_id: int, names: bool = True
) -> tuple[Row[*tuple[Any, ...]], RunAccess]:
    """As `get_run_for`, the run as one plain row: its columns, its mission's `school_id`
    and link parameters, with `names` its driver's and rover's (see `repository.run_row`).
    For a request that only needs those (a script upload, without the names): one Core
    statement, no ORM objects."""
    row = await repository.run_row(session, run_id, names)
    if row is None:
        raise RunNotFound()
    return row, await _access(session, user, row.user_id, row.mission_id, row.school_id)


async def run_detail_for(session: AsyncSession, user: User, run_id: int) -> dict[str, Any]:
    """The run as `GET /api/runs/{id}` shows it (the fields of `RunDetail`, in order), if
    `user` may see it (NotFound as `get_run_for`): one statement with the names and the
    mission's yard, for a driver or a teacher; an observer's links are read too."""
    row = await repository.run_detail_row(session, run_id)
    if row is None:
        raise RunNotFound()
    # unpacked once, not read by name: each name is a lookup on the row (the fourteen cost
    # ten times the unpacking)
    (
        id_,
        mission_id,
        rover_id,
        user_id,
        status,
        started_at,
        ended_at,
        school_id,
        yard_id,
        driver_name,
        rover_name,
    ) = row
    await _access(session, user, user_id, mission_id, school_id)
    detail = _public(
        id_, mission_id, rover_id, user_id, status, started_at, ended_at, driver_name, rover_name
    )
    detail["yard_id"] = yard_id
    return detail


async def list_visible_runs(
    session: AsyncSession,
    actor: User,
    *,
    mission_id: int | None,
    status: RunStatus | None,
    offset: int,
    limit: int,
) -> tuple[list[dict[str, Any]], int]:
    """A page of the runs `actor` sees, as the API shows them (the fields of `RunPublic`, in
    order, each with its websocket and its driver's and rover's name)."""
    rows, total = await repository.list_runs(
        session, actor, mission_id=mission_id, status=status, offset=offset, limit=limit
    )
    return list(map(_public_of_page_row, rows)), total


def _public_of_page_row(row: Any) -> dict[str, Any]:
    """The fields of `RunPublic`, in order, of a row of `repository.list_runs` (its columns
    in `RunPublic`'s order, less `ws_path`), unpacked once: each name read of a row is a
    lookup."""
    return _public(*row)


def _public(
    id_: int,
    mission_id: int,
    rover_id: int,
    user_id: int,
    status: RunStatus,
    started_at: Any,
    ended_at: Any,
    driver_name: str | None,
    rover_name: str | None,
) -> dict[str, Any]:
    """The fields of `RunPublic`, in order, each run's websocket path made of its id."""
    return {
        "id": id_,
        "mission_id": mission_id,
        "rover_id": rover_id,
        "user_id": user_id,
        "status": status,
        "started_at": started_at,
        "ended_at": ended_at,
        "ws_path": f"/ws/runs/{id_}",
        "driver_name": driver_name,
        "rover_name": rover_name,
    }


async def start_run(
    session: AsyncSession, actor: User, mission_id: int, take_over: bool
) -> StartedRun:
    return (await start(session, actor, mission_id, take_over))[0]


async def start(
    session: AsyncSession,
    actor: User,
    mission_id: int,
    take_over: bool,
    started: Callable[[StartedRun, Row[*tuple[Any, ...]]], None] | None = None,
) -> tuple[StartedRun, str | None]:
    """Start a run of `actor` on the mission: the run (as written, not held by `session`)
    and its rover's name. What it rests on (the mission, the actor's access to it, the run
    driving its rover) is read in one statement; the access is the missions domain's rule
    (`missions.access_through`).
    `started(run, mission)` is called once that has committed, `mission` a row of the
    mission's link parameters (the link's hub of this process: it holds the new run's
    lines at once, instead of reading them on its first message).

    The run is written by one INSERT (`repository.insert_run`), noted for the change feed
    as the ORM's flush of it would be."""
    facts = await repository.start_facts(session, mission_id, actor.id)
    links = [] if facts is None else [not facts.drive_linked] if facts.linked else []
    access = None if facts is None else missions.access_through(actor, facts, links)
    if facts is None or access is None:
        raise MissionNotFound()
    if access is MissionAccess.observe:
        raise Forbidden("Observers watch runs; they do not start them")
    if facts.rover_id is None and facts.kind is not MissionKind.teamsim:
        raise MissionHasNoRover()
    if facts.active_run_id is not None:
        if not take_over and facts.active_user_id == actor.id:
            raise RoverBusy(f"You are already driving this rover in run {facts.active_run_id}")
        if not take_over:
            raise RoverBusy("The rover is driven by another run; a teacher may take it over")
        if not _teaches_school(actor, facts.school_id):
            raise Forbidden("Only a teacher of this school may take over a run")
        current = await session.get(Run, facts.active_run_id)
        if current is not None:
            current.status = RunStatus.taken_over
            current.ended_at = utcnow()
            await session.flush()
    columns = {
        "mission_id": facts.id,
        "rover_id": facts.rover_id,
        "user_id": actor.id,
        "started_at": utcnow(),
    }
    try:
        run_id = await repository.insert_run(session, **columns)
    except IntegrityError as exc:  # another start won the race for this rover
        raise RoverBusy() from exc
    # the run as written, not held by the session (attaching it cost more than the INSERT),
    # nor an ORM object at all (making one cost more than the INSERT too)
    run = StartedRun(id=run_id, **columns)
    if started is not None:
        after_commit(session, lambda: started(run, facts))
    return run, facts.rover_name


async def end_run(
    session: AsyncSession,
    actor: User,
    run_id: int,
    ended: Callable[[int], None] | None = None,
) -> RunPublic:
    """The driver or a teacher ends an active run (status `ended`); the run as the API
    shows it. `ended(run_id)` is called once that has committed (the link's hub of this
    process: it need not read the run again when the change event comes).

    The driver's own active run is ended by one UPDATE that returns it
    (`repository.end_own_active_run`); any other (a teacher's end, or an end that changes
    nothing and answers why) reads the run as one plain row and ends it by one UPDATE that
    only an active run takes (`repository.end_active_run`: a second end racing this one
    answers 409). Either is noted for the change feed as the ORM's flush would be."""
    ended_at = utcnow()
    own = await repository.end_own_active_run(session, run_id, actor.id, RunStatus.ended, ended_at)
    if own is not None:
        return _ended(session, own, actor.display_name or actor.username, ended_at, ended)
    row, access = await get_run_row_for(session, actor, run_id)
    if access is RunAccess.observer:
        raise Forbidden("Observers may not end a run")
    if row.status is not RunStatus.active:
        raise RunNotActive(f"The run is already {row.status.value}")
    if not await repository.end_active_run(session, row.id, RunStatus.ended, ended_at):
        raise RunNotActive("The run has already ended")
    return _ended(session, row, row.driver_name, ended_at, ended)


def _ended(
    session: AsyncSession,
    row: Any,
    driver_name: str | None,
    ended_at: dt.datetime,
    ended: Callable[[int], None] | None,
) -> RunPublic:
    """The run of `row` (its `id`, `mission_id`, `rover_id`, `user_id`, `started_at` and
    `rover_name`) just ended at `ended_at`, as the API shows it; the session's copy of it, if
    it holds one, sees it ended; `ended(run_id)` is called once that has committed."""
    held = held_by(session, Run, row.id)
    if isinstance(held, Run):  # the session holds the run: it sees it ended, as stored
        set_committed_value(held, "status", RunStatus.ended)
        set_committed_value(held, "ended_at", ended_at)
    if ended is not None:
        run_id = row.id
        after_commit(session, lambda: ended(run_id))
    return RunPublic.model_validate(
        {
            "id": row.id,
            "mission_id": row.mission_id,
            "rover_id": row.rover_id,
            "user_id": row.user_id,
            "status": RunStatus.ended,
            "started_at": row.started_at,
            "ended_at": ended_at,
            "ws_path": f"/ws/runs/{row.id}",
            "driver_name": driver_name,
            "rover_name": row.rover_name,
        }
    )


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


def public_started(run: StartedRun, driver: User, rover_name: str | None) -> RunPublic:
    """`public_run` of a run `driver` has just started, the names known: no statement."""
    return RunPublic.model_validate(
        {
            **{name: getattr(run, name) for name in _RUN_COLUMNS},
            "ws_path": f"/ws/runs/{run.id}",
            "driver_name": driver.display_name or driver.username,
            "rover_name": rover_name,
        }
    )


async def public_run(session: AsyncSession, run: Run) -> RunPublic:
    return RunPublic.model_validate((await public_runs(session, [run]))[0])
