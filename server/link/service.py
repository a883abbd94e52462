"""Rules of the link's REST side: scripts into the uplink, the messages list, the emergency stop."""

from __future__ import annotations

import logging
import time
from collections.abc import Iterable, Sequence
from typing import Any

from sqlalchemy.ext.asyncio import AsyncSession

from rover_agent.msgs import EmergencyStop, Time
from rover_agent.script import ScriptError, ScriptLimits, parse_script
from server.accounts.models import Role, User
from server.core.database import utcnow
from server.core.errors import Unprocessable
from server.link import repository
from server.link.errors import NotDriving, RunHasNoRover, RunNotActive, TeachersOnly
from server.link.hub import Hub
from server.link.models import MessageStatus
from server.link.protocol import encode_publish
from server.link.runlink import RunLink
from server.link.scheduler import Item, to_datetime
from server.link.schemas import QueuedMessage, ScriptSubmit
from server.link.topics import Direction, Priority
from server.runs.errors import RunNotFound
from server.runs.models import RunStatus
from server.runs.service import RunAccess, get_run_for, get_run_row_for

log = logging.getLogger(__name__)
SCRIPT_TOPIC = "/marsyard/script"
# the script language's default limits, checked once (a script's parse would check them again)
SCRIPT_LIMITS = ScriptLimits()


class ScriptRefused(Unprocessable):
    """422 with every issue of the script: `[{"line", "column", "message"}]`."""

    def __init__(self, issues: list[dict[str, Any]]) -> None:
        super().__init__(issues)
        self.issues = issues


def _queued(item: Item) -> dict[str, Any]:
    return {
        "message_id": item.message_id,
        "seq": item.seq,
        "sent_at": to_datetime(item.sent),
        "due_at": to_datetime(item.due),
        "status": MessageStatus.expired if item.due is None else MessageStatus.queued,
    }


async def queue_script(
    hub: Hub,
    link: RunLink,
    user_id: int,
    text: str,
    session: AsyncSession | None = None,
    *,
    priority: int = 50,
    preempt: str = "resume",
) -> dict[str, Any]:
    """Validate a script and put it on the uplink; its id and due time.

    Committed by the group writer before returning, or with `session` by that request's unit
    of work (before its response). Raises ScriptRefused with line and column of each problem.
    """
    try:
        program = parse_script(text, SCRIPT_LIMITS)
    except ScriptError as exc:
        raise ScriptRefused([issue.to_dict() for issue in exc.issues]) from exc
    if link.rover_id is None:
        raise RunHasNoRover()
    holder: dict[str, Any] = {}

    def build(message_id: str) -> str:
        holder["msg"] = {**program.to_message(message_id), "priority": priority, "preempt": preempt}
        return encode_publish(SCRIPT_TOPIC, holder["msg"], message_id)

    item, future = await hub.send(
        link,
        Direction.up,
        topic=SCRIPT_TOPIC,
        op="publish",
        priority=Priority.command,
        channel=f"rover:{link.rover_id}:{SCRIPT_TOPIC}",
        build=build,
        size_bytes=len(text),
        user_id=user_id,
        session=session,
    )
    if future is not None:
        await future
    queued = _queued(item)
    return {**queued, "sent_at": item.sent, "due_at": item.due, "status": queued["status"].value}


async def _link_for_driver(session: AsyncSession, hub: Hub, user: User, run_id: int) -> RunLink:
    """The run's link, for its driver or a teacher: read once, as one plain row, in the
    request's unit of work (the hub takes it as read, see `Hub.link_of`)."""
    run, access = await get_run_row_for(session, user, run_id, names=False)
    if access is RunAccess.observer:
        raise NotDriving()
    if run.status is not RunStatus.active:
        raise RunNotActive(f"The run is {run.status.value}")
    link = RunLink.of(
        run.id, run.mission_id, run.rover_id, run.user_id, run.status, run.started_at, run
    )
    return await hub.link_of(link)


async def send_script(
    session: AsyncSession, hub: Hub, user: User, run_id: int, submitted: ScriptSubmit
) -> QueuedMessage:
    link = await _link_for_driver(session, hub, user, run_id)
    accepted = await queue_script(
        hub,
        link,
        user.id,
        submitted.text,
        session,
        priority=submitted.priority,
        preempt=submitted.preempt,
    )
    return QueuedMessage(
        message_id=accepted["message_id"],
        seq=accepted["seq"],
        sent_at=to_datetime(accepted["sent_at"]) or utcnow(),
        due_at=to_datetime(accepted["due_at"]),
        status=MessageStatus(accepted["status"]),
    )


# (as plain text: a member of an enum class is looked up on it, three times a compare)
_LATE, _EXPIRED = MessageStatus.late.value, MessageStatus.expired.value


def public_items(run_id: int, rows: Iterable[Sequence[Any]]) -> list[dict[str, Any]]:
    """The stored messages of run `run_id` (`repository.message_page`'s rows: the run's
    count, then `repository.SHOWN_COLUMNS`) as the API shows them: the fields of
    `schemas.LinkMessagePublic`, in order, as they are written (the enums as their stored
    text, their values: the two compare equal, so either is taken).
    Each row unpacked once, in the comprehension itself (no call a row), not read by name,
    and the run's id from the request, not a column of every row: a page polled every few
    seconds converts many."""
    return [
        {
            "id": id_,
            "message_id": f"r{run_id}{direction[0]}{seq}",
            "run_id": run_id,
            "direction": direction,
            "seq": seq,
            "op": op,
            "topic": topic,
            "priority": priority,
            "client_id": client_id,
            "user_id": user_id,
            "size_bytes": size_bytes,
            "status": status,
            "late": status == _LATE,
            "expired": status == _EXPIRED,
            "bypass": bypass,
            "sent_at": sent_at,
            "departed_at": departed_at,
            "due_at": due_at,
            "delivered_at": delivered_at,
            "note": note,
        }
        for (
            _total,
            id_,
            direction,
            seq,
            op,
            topic,
            priority,
            client_id,
            user_id,
            size_bytes,
            status,
            bypass,
            sent_at,
            departed_at,
            due_at,
            delivered_at,
            note,
        ) in rows
    ]


async def list_messages(
    session: AsyncSession,
    user: User,
    run_id: int,
    *,
    direction: Direction | None,
    offset: int,
    limit: int,
) -> tuple[list[dict[str, Any]], int]:
    """A page of the run's messages as the API shows them (`public`) and how many the run
    has, if `user` may see the run (NotFound as `get_run_for`): the page, the count and the
    access check in one statement."""
    found = await repository.message_page(
        session, run_id, user, direction=direction, offset=offset, limit=limit
    )
    if found is None:
        raise RunNotFound()
    total, rows = found
    return public_items(run_id, rows), total


async def emergency_stop(
    session: AsyncSession, hub: Hub, user: User, run_id: int, reason: str
) -> QueuedMessage:
    """Past the delay and the windows, to the rover at once; the run becomes `stopped`.

    Commands still on the uplink of the run are then expired, not delivered.
    """
    run, access = await get_run_for(session, user, run_id)
    if access is not RunAccess.teacher and user.role not in (Role.teacher, Role.admin):
        raise TeachersOnly()
    if access is RunAccess.observer:
        raise TeachersOnly()
    if run.rover_id is None:
        raise RunHasNoRover()
    link = await hub.ensure_run(run_id, refresh=True)
    if run.status is RunStatus.active:
        run.status = RunStatus.stopped
        run.ended_at = utcnow()
    log.warning("emergency stop of run %s (rover %s) by user %s", run_id, run.rover_id, user.id)
    # stored in this request's transaction, released the moment it commits
    item = await hub.emergency_stop(session, link, user.id, estop_message(user, reason))
    await session.flush()
    return QueuedMessage(**_queued(item))


def estop_message(user: User, reason: str) -> dict[str, Any]:
    return EmergencyStop(
        stamp=Time.from_seconds(time.time()), reason=reason, issued_by=user.username
    ).to_ros()
