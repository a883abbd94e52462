"""Queries of the runs domain, including who sees which run."""

from __future__ import annotations

import datetime as dt
from collections.abc import Sequence
from functools import cache
from typing import Any

from sqlalchemy import (
    ColumnElement,
    Integer,
    Row,
    Select,
    String,
    Table,
    bindparam,
    exists,
    func,
    insert,
    literal,
    literal_column,
    or_,
    select,
    true,
    union_all,
    update,
)
from sqlalchemy.ext.asyncio import AsyncSession
from sqlalchemy.orm import Session, joinedload

from server.accounts.models import Role, User
from server.classes.repository import member_class_ids
from server.core.changes import note_write
from server.core.pagination import PageRows, count_of, page_column, paged, read_page
from server.core.unit_of_work import read_rows
from server.link.models import LinkMessage
from server.missions.models import LINK_COLUMNS, Mission, MissionClass
from server.missions.repository import linked_mission_ids
from server.objectives.models import RunPose
from server.rovers.models import Rover
from server.runs.models import IS_ACTIVE, Run, RunStatus


async def get_run(session: AsyncSession, run_id: int) -> Run | None:
    """The run with its mission loaded (`run.mission`)."""
    return await session.scalar(
        select(Run).where(Run.id == run_id).options(joinedload(Run.mission))
    )


# a person as runs show them: the display name, else the username
SHOWN_NAME = func.coalesce(func.nullif(User.display_name, ""), User.username)


def _one_run(*columns: Any) -> Select[*tuple[Any, ...]]:
    """A run's columns, its mission's `school_id`, `columns`, and the names its answer shows
    (`driver_name`, `rover_name`), for the run bound as `run_id`."""
    return (
        select(
            *Run.__table__.columns,
            Mission.school_id,
            *columns,
            SHOWN_NAME.label("driver_name"),
            Rover.name.label("rover_name"),
        )
        .join(Mission, Mission.id == Run.mission_id)
        .join(User, User.id == Run.user_id)
        .outerjoin(Rover, Rover.id == Run.rover_id)
        .where(Run.id == bindparam("run_id", type_=Integer))
    )


# built once, bound at each call: with its mission's link parameters (what `RunLink.of` takes)
_RUN_ROW = _one_run(*LINK_COLUMNS)
# the same without the names (no join of the driver and the rover): what a script upload needs
_RUN_LINK_ROW = (
    select(*Run.__table__.columns, Mission.school_id, *LINK_COLUMNS)
    .join(Mission, Mission.id == Run.mission_id)
    .where(Run.id == bindparam("run_id", type_=Integer))
)
# what `GET /api/runs/{id}` shows (the fields of `RunDetail`) and who-sees-it rests on
_RUN_DETAIL = _one_run(Mission.yard_id)


async def run_detail_row(session: AsyncSession, run_id: int) -> Row[*tuple[Any, ...]] | None:
    """The run's columns, its mission's `school_id` and `yard_id`, its driver's display
    name (else username) as `driver_name` and its rover's `rover_name`, in this order, as
    one plain row (None: no such run)."""
    rows = await read_rows(session, _RUN_DETAIL, {"run_id": run_id})
    return rows[0] if rows else None


# who asks, in the statements of who sees which run (`visible_runs`)
ACTOR_ID = bindparam("actor_id", type_=Integer)
SCHOOL_ID = bindparam("school_id", type_=Integer)


def observed(asker_role: Role) -> ColumnElement[bool]:
    """Whether the mission of the run (`Run`) is one `ACTOR_ID` observes: linked to an
    observer class of theirs, or to any class of theirs for an observer (what
    `service.access_of` calls observing)."""
    linked = linked_mission_ids(ACTOR_ID, observer_only=asker_role is not Role.observer)
    return Run.mission_id.in_(linked)


# built once for each kind of asker, bound at each call (see `observes_mission`)
@cache
def _observes_mission(observer_only: bool) -> Select[tuple[bool]]:
    linked = linked_mission_ids(ACTOR_ID, observer_only=observer_only)
    return select(
        exists(linked.where(MissionClass.mission_id == bindparam("mission_id", type_=Integer)))
    )


async def observes_mission(session: AsyncSession, actor: User, mission_id: int) -> bool:
    """Whether `actor` observes the mission (as `observed`), in one Core statement."""
    statement = _observes_mission(actor.role is not Role.observer)
    rows = await read_rows(session, statement, {ACTOR_ID.key: actor.id, "mission_id": mission_id})
    return bool(rows[0][0])


async def run_row(
    session: AsyncSession, run_id: int, names: bool = True
) -> Row[*tuple[Any, ...]] | None:
    """The run's columns, its mission's `school_id` and link parameters, and with `names`
    its driver's display name (else username) as `driver_name` and its rover's `rover_name`,
    as one plain row (None: no such run)."""
    rows = await read_rows(session, _RUN_ROW if names else _RUN_LINK_ROW, {"run_id": run_id})
    return rows[0] if rows else None


# built once, bound at each call: what starting a run on a mission needs to know, for one
# actor (see `start_facts`)
_START_ACTOR = bindparam("actor_id", type_=Integer)
_ACTOR_LINKS = select(MissionClass.mission_id).where(
    MissionClass.mission_id == Mission.id,
    MissionClass.class_id.in_(member_class_ids(_START_ACTOR)),
)
_ACTIVE_ON_ROVER = select(Run.id, Run.user_id).where(
    Run.rover_id == Mission.rover_id, Run.status == IS_ACTIVE
)
_START_FACTS = (
    select(
        Mission.id,
        Mission.school_id,
        Mission.created_by_id,
        Mission.kind,
        Mission.rover_id,
        *LINK_COLUMNS,
        Rover.name.label("rover_name"),
        exists(_ACTOR_LINKS).label("linked"),
        exists(_ACTOR_LINKS.where(MissionClass.observer.is_(False))).label("drive_linked"),
        _ACTIVE_ON_ROVER.with_only_columns(Run.id).scalar_subquery().label("active_run_id"),
        _ACTIVE_ON_ROVER.with_only_columns(Run.user_id).scalar_subquery().label("active_user_id"),
    )
    .outerjoin(Rover, Rover.id == Mission.rover_id)
    .where(Mission.id == bindparam("mission_id", type_=Integer))
)


async def start_facts(
    session: AsyncSession, mission_id: int, actor_id: int
) -> Row[*tuple[Any, ...]] | None:
    """In one statement, what a start of a run on the mission by `actor_id` rests on: the
    mission's `id`, `school_id`, `created_by_id`, `kind`, `rover_id` and `rover_name`, and
    its link parameters (what `RunLink.of` takes: the new run's lines); whether the actor
    takes part through one of its classes (`linked`) and through a class that is not an
    observer class (`drive_linked`); and the run driving its rover now (`active_run_id`,
    `active_user_id`, None: none). None: no such mission."""
    rows = await read_rows(
        session, _START_FACTS, {"mission_id": mission_id, _START_ACTOR.key: actor_id}
    )
    return rows[0] if rows else None


RUNS: Table = Run.__table__  # type: ignore[assignment]
# a run's row written by one statement on the unit of work's connection, noted for the change
# feed as the ORM's flush of it would be (`note_write`): the flush cost three times as much.
# Each runs on a kept greenlet (the session's `run_sync`, `database.KeptGreenletSession`):
# a new one a call, as `AsyncSession.run_sync` makes, cost more than the statement's own work
_INSERT_RUN = insert(RUNS).returning(RUNS.c.id)
_END_RUN = (
    update(RUNS)
    .where(RUNS.c.id == bindparam("b_id", type_=Integer), RUNS.c.status == IS_ACTIVE)
    .values(status=bindparam("b_status"), ended_at=bindparam("b_ended_at"))
)


async def insert_run(
    session: AsyncSession,
    *,
    mission_id: int,
    rover_id: int | None,
    user_id: int,
    started_at: dt.datetime,
) -> int:
    """A new active run: its id. Raises IntegrityError if another run drives the rover."""
    params = {
        "mission_id": mission_id,
        "rover_id": rover_id,
        "user_id": user_id,
        "status": RunStatus.active,
        "started_at": started_at,
        "ended_at": None,
    }
    return await session.run_sync(_insert_run, params)


def _insert_run(session: Session, params: dict[str, Any]) -> int:
    run_id = int(session.connection().execute(_INSERT_RUN, params).scalar_one())
    note_write(session, RUNS, [run_id], new=True)
    return run_id


async def end_active_run(
    session: AsyncSession, run_id: int, status: RunStatus, ended_at: dt.datetime
) -> bool:
    """The run, if still active, takes `status` and `ended_at`; False: it was not active."""
    params = {"b_id": run_id, "b_status": status, "b_ended_at": ended_at}
    return await session.run_sync(_end_active_run, params)


def _end_active_run(session: Session, params: dict[str, Any]) -> bool:
    ended = session.connection().execute(_END_RUN, params).rowcount == 1
    if ended:
        note_write(session, RUNS, [params["b_id"]], keys=("status", "ended_at"))
    return ended


# the driver's end of their own active run, the run as it is then, with its rover's name
_END_OWN_RUN = _END_RUN.where(RUNS.c.user_id == bindparam("b_user_id", type_=Integer)).returning(
    *(RUNS.c[name] for name in ("id", "mission_id", "rover_id", "user_id", "started_at")),
    select(Rover.name).where(Rover.id == RUNS.c.rover_id).scalar_subquery().label("rover_name"),
)


async def end_own_active_run(
    session: AsyncSession, run_id: int, user_id: int, status: RunStatus, ended_at: dt.datetime
) -> Row[*tuple[Any, ...]] | None:
    """The run, if still active and driven by `user_id`, takes `status` and `ended_at`: its
    `id`, `mission_id`, `rover_id`, `user_id`, `started_at` and `rover_name`, by one
    statement. None: no such run of theirs, or it was not active (nothing changed)."""
    params = {"b_id": run_id, "b_user_id": user_id, "b_status": status, "b_ended_at": ended_at}
    return await session.run_sync(_end_own_active_run, params)


def _end_own_active_run(session: Session, params: dict[str, Any]) -> Row[*tuple[Any, ...]] | None:
    row = session.connection().execute(_END_OWN_RUN, params).first()
    if row is not None:
        note_write(session, RUNS, [params["b_id"]], keys=("status", "ended_at"))
    return row


async def active_run_on_rover(session: AsyncSession, rover_id: int) -> Run | None:
    return await session.scalar(
        select(Run).where(Run.rover_id == rover_id, Run.status == IS_ACTIVE)
    )


async def active_runs_of_mission(session: AsyncSession, mission_id: int) -> int:
    count = await session.scalar(
        select(func.count(Run.id)).where(Run.mission_id == mission_id, Run.status == IS_ACTIVE)
    )
    return int(count or 0)


def visible_runs(role: Role) -> ColumnElement[bool]:
    """The condition on `Run` (joined to its `Mission`) of the runs an actor of `role` sees,
    the actor being `ACTOR_ID` of `SCHOOL_ID`: their own, their school's as a teacher, and
    those of missions they observe."""
    if role is Role.admin:
        return true()
    # both terms on `runs`' own indexed columns: SQLite then reads a student's runs by index
    # (their own by `user_id`, the observed by `mission_id`), not by a scan of every run of
    # every school (the mission's id as `Mission.id`, on the joined table, kept it from that)
    own = Run.user_id == ACTOR_ID
    if role is Role.teacher:
        return or_(own, Mission.school_id == SCHOOL_ID, observed(role))
    return or_(own, observed(role))


# the statements of `list_runs`, built once for each role and filter and bound at each call
@cache
def _runs(
    role: Role, by_mission: bool, status: RunStatus | None
) -> tuple[Select[*tuple[Any, ...]], Select[int]]:
    query = (
        select(*map(page_column, Run.__table__.columns))
        .join(Mission, Mission.id == Run.mission_id)
        .where(visible_runs(role))
    )
    if by_mission:
        query = query.where(Run.mission_id == bindparam("mission_id", type_=Integer))
    if status is not None:
        # written into the SQL, as IS_ACTIVE is (a bound status is prepared again each time on
        # SQLite); four statuses, so four statements at most per role and mission filter
        query = query.where(Run.status == literal_column(f"'{RunStatus(status).name}'"))
    # the names each run shows come with the page (one statement, not a second for names);
    # the count needs none of them
    named = (
        query.add_columns(
            SHOWN_NAME.label("driver_name"),
            Rover.name.label("rover_name"),
        )
        .join(User, User.id == Run.user_id)
        .outerjoin(Rover, Rover.id == Run.rover_id)
    )
    return paged(named.order_by(Run.id.desc())), count_of(query)


async def list_runs(
    session: AsyncSession,
    actor: User,
    *,
    mission_id: int | None,
    status: RunStatus | None,
    offset: int,
    limit: int,
) -> tuple[PageRows, int]:
    """A page of the runs `actor` sees, newest first, as rows with the columns of `runs`,
    `driver_name` (the display name, else the username) and `rover_name`."""
    page, count = _runs(actor.role, mission_id is not None, status)
    params = {ACTOR_ID.key: actor.id, SCHOOL_ID.key: actor.school_id, "mission_id": mission_id}
    return await read_page(session, page, count, params, offset=offset, limit=limit)


async def link_messages_of_run(
    session: AsyncSession, run_id: int, limit: int
) -> list[Row[*tuple[Any, ...]]]:
    """The run's stored messages (commands up, events down) in sending order, at most `limit`:
    plain rows with the table's columns, not ORM objects (a record may hold many thousands)."""
    columns = LinkMessage.__table__.columns
    result = await session.execute(
        select(*columns)
        .where(LinkMessage.run_id == run_id)
        .order_by(LinkMessage.sent_at, LinkMessage.id)
        .limit(limit)
    )
    return list(result.all())


async def run_poses(
    session: AsyncSession, run_id: int, sources: list[str], until: float
) -> list[tuple[str, float, float, float, float, float, float]]:
    """The pose recorder's samples of the run from `sources` up to `until` [s, epoch], in time
    order: rows of (source, t, x, y, theta, sigma_xy, sigma_theta)."""
    result = await session.execute(
        select(
            RunPose.source,
            RunPose.t,
            RunPose.x,
            RunPose.y,
            RunPose.theta,
            RunPose.sigma_xy,
            RunPose.sigma_theta,
        )
        .where(RunPose.run_id == run_id, RunPose.source.in_(sources), RunPose.t <= until)
        .order_by(RunPose.t, RunPose.id)
    )
    return [tuple(row) for row in result.all()]  # type: ignore[misc]


# built once, bound at each call
_NAMES_OF_RUNS = union_all(
    select(
        literal("user", String),
        User.id,
        SHOWN_NAME,
    ).where(User.id.in_(bindparam("user_ids", expanding=True))),
    select(literal("rover", String), Rover.id, Rover.name).where(
        Rover.id.in_(bindparam("rover_ids", expanding=True))
    ),
)


async def names_of_runs(
    session: AsyncSession, runs: Sequence[Any]
) -> tuple[dict[int, str], dict[int, str]]:
    """The display names (else usernames) of the runs' drivers and the names of their
    rovers: ({user id: name}, {rover id: name}), in one statement whatever the runs (runs
    or rows with their `user_id` and `rover_id`)."""
    user_ids = sorted({run.user_id for run in runs})
    rover_ids = sorted({run.rover_id for run in runs if run.rover_id is not None})
    if not user_ids:
        return {}, {}
    names: dict[str, dict[int, str]] = {"user": {}, "rover": {}}
    params = {"user_ids": user_ids, "rover_ids": rover_ids}
    for kind, key, name in await read_rows(session, _NAMES_OF_RUNS, params):
        names[kind][key] = name
    return names["user"], names["rover"]
