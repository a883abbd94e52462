"""Queries of the runs domain, including who sees which run."""

from __future__ import annotations

from typing import Any

from sqlalchemy import ColumnElement, Row, and_, func, literal, or_, select, true, union_all
from sqlalchemy.ext.asyncio import AsyncSession
from sqlalchemy.orm import joinedload

from server.accounts.models import Role, User
from server.core.pagination import fetch_page
from server.link.models import LinkMessage
from server.missions.models import Mission
from server.missions.repository import linked_mission_ids
from server.objectives.models import RunPose
from server.rovers.models import Rover
from server.runs.models import Run, RunStatus


async def get_run(session: AsyncSession, run_id: int) -> Run | None:
    """The run with its mission loaded (`run.mission`)."""
    return await session.scalar(
        select(Run).where(Run.id == run_id).options(joinedload(Run.mission))
    )


async def active_run_on_rover(session: AsyncSession, rover_id: int) -> Run | None:
    return await session.scalar(
        select(Run).where(Run.rover_id == rover_id, Run.status == RunStatus.active)
    )


async def active_runs_of_mission(session: AsyncSession, mission_id: int) -> int:
    count = await session.scalar(
        select(func.count(Run.id)).where(
            Run.mission_id == mission_id, Run.status == RunStatus.active
        )
    )
    return int(count or 0)


def visible_runs(actor: User) -> ColumnElement[bool]:
    """The condition on `Run` (joined to its `Mission`) of the runs `actor` sees: their own,
    their school's as a teacher, and those of missions they observe."""
    if actor.role is Role.admin:
        return true()
    observed = Mission.id.in_(
        linked_mission_ids(actor.id, observer_only=actor.role is not Role.observer)
    )
    own = Run.user_id == actor.id
    if actor.role is Role.teacher:
        return or_(own, Mission.school_id == actor.school_id, observed)
    return or_(own, observed)


async def list_runs(
    session: AsyncSession,
    actor: User,
    *,
    mission_id: int | None,
    status: RunStatus | None,
    offset: int,
    limit: int,
) -> tuple[list[Run], int]:
    conditions = [visible_runs(actor)]
    if mission_id is not None:
        conditions.append(Run.mission_id == mission_id)
    if status is not None:
        conditions.append(Run.status == status)
    where = and_(*conditions)
    base = select(Run).join(Mission, Mission.id == Run.mission_id).where(where)
    return await fetch_page(session, base.order_by(Run.id.desc()), offset=offset, limit=limit)


async def link_messages_of_run(session: AsyncSession, run_id: int, limit: int) -> list[Row[Any]]:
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


async def names_of_runs(
    session: AsyncSession, runs: list[Run]
) -> tuple[dict[int, str], dict[int, str]]:
    """The display names (else usernames) of the runs' drivers and the names of their
    rovers: ({user id: name}, {rover id: name}), in one statement whatever the runs."""
    user_ids = {run.user_id for run in runs}
    rover_ids = {run.rover_id for run in runs if run.rover_id is not None}
    if not user_ids:
        return {}, {}
    drivers = select(
        literal("user"), User.id, func.coalesce(func.nullif(User.display_name, ""), User.username)
    ).where(User.id.in_(user_ids))
    rovers = select(literal("rover"), Rover.id, Rover.name).where(Rover.id.in_(rover_ids))
    names: dict[str, dict[int, str]] = {"user": {}, "rover": {}}
    for kind, key, name in await session.execute(union_all(drivers, rovers)):
        names[kind][key] = name
    return names["user"], names["rover"]
