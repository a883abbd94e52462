"""Queries of the link: the stored lines, a run's messages, the run a rover drives."""

from __future__ import annotations

from collections.abc import Iterable
from functools import cache
from typing import Any

from sqlalchemy import ColumnElement, Integer, Select, and_, bindparam, func, select, update
from sqlalchemy.ext.asyncio import AsyncSession
from sqlalchemy.orm import aliased

from server.accounts.models import Role, User
from server.core.pagination import enum_as_text, page_datetime, paged
from server.core.unit_of_work import read_rows, read_values
from server.link.models import LinkMessage, MessageStatus
from server.link.runlink import RunLink
from server.link.topics import Direction
from server.missions.models import LINK_COLUMNS, Mission
from server.runs.models import IS_ACTIVE, Run
from server.runs.repository import ACTOR_ID, SCHOOL_ID, visible_runs

# built once, bound at each call: what the link keeps of runs (`RunLink.of`), a row a run
_RUN_LINKS = (
    select(
        Run.id,
        Run.mission_id,
        Run.rover_id,
        Run.user_id,
        Run.status,
        Run.started_at,
        *LINK_COLUMNS,
    )
    .join(Mission, Mission.id == Run.mission_id)
    .where(Run.id.in_(bindparam("run_ids", expanding=True)))
)


async def run_links(session: AsyncSession, run_ids: Iterable[int]) -> dict[int, RunLink]:
    """The links of the runs `run_ids` that exist, by run id, in one statement whatever
    their number (a change event may name many runs)."""
    rows = await read_rows(session, _RUN_LINKS, {"run_ids": sorted(set(run_ids))})
    return {
        row.id: RunLink.of(
            row.id, row.mission_id, row.rover_id, row.user_id, row.status, row.started_at, row
        )
        for row in rows
    }


async def runs_with_queued(session: AsyncSession) -> list[int]:
    rows = await session.scalars(
        select(LinkMessage.run_id).where(LinkMessage.status == MessageStatus.queued).distinct()
    )
    return sorted(int(r) for r in rows)


async def queued_messages(session: AsyncSession, run_id: int | None = None) -> list[LinkMessage]:
    """Messages still on a line (all runs, or one), in line order."""
    query = select(LinkMessage).where(LinkMessage.status == MessageStatus.queued)
    if run_id is not None:
        query = query.where(LinkMessage.run_id == run_id)
    rows = await session.scalars(
        query.order_by(LinkMessage.run_id, LinkMessage.direction, LinkMessage.seq)
    )
    return list(rows)


async def recent_events(session: AsyncSession, run_id: int, limit: int) -> list[LinkMessage]:
    """The run's latest events sent down under a sender's id (a rover's events), newest
    first: a resend of one of them is not stored again."""
    rows = await session.scalars(
        select(LinkMessage)
        .where(
            LinkMessage.run_id == run_id,
            LinkMessage.direction == Direction.down,
            LinkMessage.op == "publish",
            LinkMessage.client_id.is_not(None),
        )
        .order_by(LinkMessage.seq.desc())
        .limit(limit)
    )
    return list(rows)


# built once, bound at each call
_LINE_TOTALS = (
    select(
        LinkMessage.direction,
        func.max(LinkMessage.seq),
        func.count().filter(LinkMessage.status == MessageStatus.queued),
    )
    .where(LinkMessage.run_id == bindparam("run_id", type_=Integer))
    .group_by(LinkMessage.direction)
)


async def line_totals(session: AsyncSession, run_id: int) -> dict[Direction, tuple[int, int]]:
    """Each of the run's lines that carried a message: (its last seq, how many of its
    messages are still queued), in one statement (none for a run just started)."""
    rows = await read_rows(session, _LINE_TOTALS, {"run_id": run_id})
    return {Direction(direction): (int(last), int(queued)) for direction, last, queued in rows}


# what the messages list shows of a message, in this order (see `service.public_items`; the
# run's id is the one asked for, not a column of every row)
SHOWN_COLUMNS = (
    LinkMessage.id,
    enum_as_text(LinkMessage.direction),
    LinkMessage.seq,
    LinkMessage.op,
    LinkMessage.topic,
    enum_as_text(LinkMessage.priority),
    LinkMessage.client_id,
    LinkMessage.user_id,
    LinkMessage.size_bytes,
    enum_as_text(LinkMessage.status),
    LinkMessage.bypass,
    page_datetime(LinkMessage.sent_at),
    page_datetime(LinkMessage.departed_at),
    page_datetime(LinkMessage.due_at),
    page_datetime(LinkMessage.delivered_at),
    LinkMessage.note,
)
_RUN_ID = bindparam("run_id", type_=Integer)
_DIRECTION = bindparam("direction", type_=LinkMessage.__table__.c.direction.type)
_COUNTED = aliased(LinkMessage, name="counted")


def _of_line(messages: Any, by_direction: bool) -> ColumnElement[bool]:
    """The run's messages, of `messages` (the table or an alias of it), on the line bound
    as `direction` if `by_direction`."""
    of_run = messages.run_id == _RUN_ID
    return and_(of_run, messages.direction == _DIRECTION) if by_direction else of_run


# the statements of `message_page`, built once for each filter and role of asker and bound
# at each call. Each row: how many messages the run has (a subquery SQL runs once), then a
# message of the page (nulls, for a run with none), of a run the asker sees (the runs list's
# condition, `runs.repository.visible_runs`: no row for a run out of sight, as for none, so
# the asker's access is no column of every row); in the order of the index on (run_id,
# sent_at, id), so a page is read, never sorted: a run page polls its newest page, which
# for a long run is full and far from the start. The second statement is the first's
# count alone, for a page past the end.
@cache
def message_statements(
    by_direction: bool, asker_role: Role
) -> tuple[Select[*tuple[Any, ...]], Select[*tuple[Any, ...]]]:
    total = (
        select(func.count())
        .select_from(_COUNTED)
        .where(_of_line(_COUNTED, by_direction))
        .scalar_subquery()
    )
    seen = (
        select(total.label("total"))
        .select_from(Run)
        .join(Mission, Mission.id == Run.mission_id)
        .where(Run.id == _RUN_ID, visible_runs(asker_role))
    )
    page = paged(
        seen.add_columns(*SHOWN_COLUMNS)
        .outerjoin(LinkMessage, _of_line(LinkMessage, by_direction))
        .order_by(LinkMessage.sent_at, LinkMessage.id)
    )
    return page, seen


async def message_page(
    session: AsyncSession,
    run_id: int,
    asker: User,
    *,
    direction: Direction | None,
    offset: int,
    limit: int,
) -> tuple[int, list[Any]] | None:
    """How many messages the run has (on the line `direction`, if given) and a page of them
    in sending order, as plain tuples of that count, then `SHOWN_COLUMNS` (a run page polls
    this: no ORM objects, and no tuple made again without the count). One statement (a
    second for a page past the end); None: no such run, or one `asker` does not see
    (`runs.service.access_of` as SQL: `visible_runs`)."""
    page, seen = message_statements(direction is not None, asker.role)
    params = {
        "run_id": run_id,
        "direction": direction,
        ACTOR_ID.key: asker.id,
        SCHOOL_ID.key: asker.school_id,
    }
    rows = await read_values(session, page, {**params, "offset": offset, "limit": limit})
    if not rows:  # past the end of the page (or no such run in sight)
        rows = await read_values(session, seen, params)
        if not rows:
            return None
    first = rows[0]
    if len(first) == 1 or first[1] is None:  # no message here
        return first[0], []
    return first[0], rows


async def active_run_ids(session: AsyncSession) -> list[int]:
    rows = await session.scalars(select(Run.id).where(Run.status == IS_ACTIVE))
    return sorted(int(r) for r in rows)


async def active_run_id_of_rover(session: AsyncSession, rover_id: int) -> int | None:
    value = await session.scalar(
        select(Run.id).where(Run.rover_id == rover_id, Run.status == IS_ACTIVE)
    )
    return None if value is None else int(value)


# built once, bound at each call
_ROVERS_OF_RUNS = select(Run.rover_id).where(
    Run.id.in_(bindparam("run_ids", expanding=True)), Run.rover_id.is_not(None)
)
_ACTIVE_RUNS_OF_ROVERS = select(Run.rover_id, Run.id).where(
    Run.rover_id.in_(bindparam("rover_ids", expanding=True)), Run.status == IS_ACTIVE
)


async def rovers_of_runs(session: AsyncSession, run_ids: Iterable[int]) -> set[int]:
    """The rovers that the runs `run_ids` drive or drove."""
    rows = await read_rows(session, _ROVERS_OF_RUNS, {"run_ids": sorted(set(run_ids))})
    return {int(rover_id) for (rover_id,) in rows}


async def active_runs_of_rovers(session: AsyncSession, rover_ids: Iterable[int]) -> dict[int, int]:
    """Rover id -> the run it drives now, of those of `rover_ids` that drive one, in one
    statement."""
    rows = await read_rows(session, _ACTIVE_RUNS_OF_ROVERS, {"rover_ids": sorted(set(rover_ids))})
    return {int(rover_id): int(run_id) for rover_id, run_id in rows}


RUN_ENDED_NOTE = "the run ended before it arrived"


async def expire_ended_runs(session: AsyncSession, run_id: int | None = None) -> int:
    """Messages still queued on the lines of a run that is no longer active (all such runs,
    or one) are expired, never loaded again; the emergency stop is kept (it still goes)."""
    ended = select(Run.id).where(Run.status != IS_ACTIVE)
    if run_id is not None:
        ended = ended.where(Run.id == run_id)
    result = await session.execute(
        update(LinkMessage)
        .where(
            LinkMessage.status == MessageStatus.queued,
            LinkMessage.bypass.is_(False),
            LinkMessage.run_id.in_(ended),
        )
        .values(status=MessageStatus.expired, note=RUN_ENDED_NOTE)
        .execution_options(synchronize_session=False)
    )
    return int(getattr(result, "rowcount", 0) or 0)
