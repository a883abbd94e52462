"""Queries of the objectives domain: a run's record (poses, events, uplinks) and a class's runs.

Records are read in bulk (three queries for any number of runs), as rows, not ORM objects:
recomputing a class's results reads hundreds of thousands of them (see bench/objectives.py).
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import orjson
from sqlalchemy import String, and_, false, or_, select, type_coerce
from sqlalchemy.ext.asyncio import AsyncSession

from server.accounts.models import Role, User
from server.classes.models import ClassMember
from server.link.models import LinkMessage
from server.missions.models import Mission, MissionClass
from server.objectives.models import RunPose
from server.objectives.record import (
    PoseSample,
    PoseSource,
    RoverEvent,
    RunRecord,
    Uplink,
    trusted_source,
)
from server.runs.models import Run, RunStatus
from server.yards.models import Yard

EVENTS_TOPIC = "/marsyard/events"
UPLINK_TOPICS = ("/marsyard/script", "/cmd_vel", "/teamsim/command")
# the event kinds the checker reads (see checker and evaluators)
EVENT_KINDS = ("capture", "step_failed", "collision", "mission_phase")


@dataclass(frozen=True)
class RunRow:
    id: int
    mission_id: int
    user_id: int
    status: RunStatus
    started_at: dt.datetime
    ended_at: dt.datetime | None


def _seconds(value: str | dt.datetime) -> float:
    """A stored UTC time as seconds since the epoch: SQLite hands back its text (read raw,
    without the column type's parsing, the costliest part of a row), PostgreSQL a datetime."""
    if isinstance(value, str):
        value = dt.datetime.fromisoformat(value)
    if value.tzinfo is None:
        value = value.replace(tzinfo=dt.UTC)
    return value.timestamp()


def _event(run_id: int, seq: int, sent_at: float, payload: str) -> RoverEvent:
    try:
        msg = orjson.loads(payload).get("msg") or {}
    except (orjson.JSONDecodeError, AttributeError):
        msg = {}
    pose = msg.get("pose") if isinstance(msg, dict) else None
    at = None
    if isinstance(pose, dict):
        try:
            at = (float(pose["x"]), float(pose["y"]), float(pose["theta"]))
        except (KeyError, TypeError, ValueError):
            at = None
    return RoverEvent(
        t=sent_at,
        ref=f"r{run_id}d{seq}",
        kind=str(msg.get("kind", "")) if isinstance(msg, dict) else "",
        message=str(msg.get("message", "")) if isinstance(msg, dict) else "",
        camera=str(msg.get("camera", "")) if isinstance(msg, dict) else "",
        pose=at,
    )


async def load_records(
    session: AsyncSession, runs: Sequence[RunRow], simulated: dict[int, bool]
) -> dict[int, RunRecord]:
    """The records of `runs`; `simulated` says per run whether its rover is simulated."""
    records = {
        run.id: RunRecord(
            run.id,
            run.started_at.timestamp(),
            None
            if run.status is RunStatus.active
            else (run.ended_at or run.started_at).timestamp(),
            simulated.get(run.id, False),
        )
        for run in runs
    }
    if not records:
        return records
    ids = list(records)
    # Core statements over the tables, not the ORM entities: no ORM loading per row
    pose = RunPose.__table__.c
    sources = {source.value: source for source in PoseSource}
    # only the samples of the source the checker trusts for each run (see trusted_source)
    present: dict[int, set[PoseSource]] = {}
    recorded = await session.execute(
        select(pose.run_id, pose.source).where(pose.run_id.in_(ids)).distinct()
    )
    for run_id, source in recorded:
        present.setdefault(run_id, set()).add(sources[source])
    by_source: dict[PoseSource, list[int]] = {}
    for run_id, kinds in present.items():
        trusted = trusted_source(kinds, records[run_id].simulated)
        if trusted is not None:
            by_source.setdefault(trusted, []).append(run_id)
    wanted_pose = or_(
        false(),
        *(and_(pose.run_id.in_(runs), pose.source == s.value) for s, runs in by_source.items()),
    )
    poses = await session.execute(
        select(
            pose.run_id,
            pose.id,
            pose.t,
            pose.source,
            pose.x,
            pose.y,
            pose.theta,
            pose.sigma_xy,
            pose.sigma_theta,
        )
        .where(wanted_pose)
        .order_by(pose.run_id, pose.t, pose.id)
    )
    for run_id, pose_id, t, source, x, y, theta, sigma_xy, sigma_theta in poses:
        records[run_id].poses.append(
            PoseSample(t, x, y, theta, sources[source], pose_id, sigma_xy, sigma_theta)
        )
    message = LinkMessage.__table__.c
    # of the events, only the kinds an objective reads (most are step and pool changes); the
    # link stores frames as compact JSON (orjson), so a kind reads `"kind":"capture"`
    wanted_event = or_(*(message.payload.contains(f'"kind":"{kind}"') for kind in EVENT_KINDS))
    messages = await session.execute(
        select(
            message.run_id,
            type_coerce(message.direction, String),
            message.seq,
            type_coerce(message.sent_at, String),
            message.topic,
            message.payload,
        )
        .where(
            message.run_id.in_(ids),
            message.op == "publish",
            message.bypass.is_(False),
            or_(
                and_(message.topic == EVENTS_TOPIC, wanted_event),
                message.topic.in_(UPLINK_TOPICS),
            ),
        )
        .order_by(message.run_id, message.sent_at, message.id)
    )
    for run_id, direction, seq, sent_at, topic, payload in messages:
        record = records[run_id]
        if direction == "down" and topic == EVENTS_TOPIC:
            record.events.append(_event(run_id, seq, _seconds(sent_at), payload))
        elif direction == "up":
            record.uplinks.append(Uplink(_seconds(sent_at), f"r{run_id}u{seq}", topic))
    return records


async def mission_yards(
    session: AsyncSession, mission_ids: Sequence[int]
) -> dict[int, tuple[Mission, Yard]]:
    rows = await session.execute(
        select(Mission, Yard)
        .join(Yard, Yard.id == Mission.yard_id)
        .where(Mission.id.in_(list(mission_ids)))
    )
    return {mission.id: (mission, yard) for mission, yard in rows}


async def class_missions(session: AsyncSession, class_id: int) -> list[int]:
    """The missions the class drives (not those it only observes), by id."""
    rows = await session.scalars(
        select(MissionClass.mission_id)
        .where(MissionClass.class_id == class_id, MissionClass.observer.is_(False))
        .order_by(MissionClass.mission_id)
    )
    return list(rows)


async def class_students(session: AsyncSession, class_id: int) -> list[tuple[int, str]]:
    rows = await session.execute(
        select(User.id, User.username)
        .join(ClassMember, ClassMember.user_id == User.id)
        .where(ClassMember.class_id == class_id, User.role == Role.student)
        .order_by(User.username)
    )
    return [(int(user_id), str(name)) for user_id, name in rows]


async def runs_of(
    session: AsyncSession, mission_ids: Sequence[int], user_ids: Sequence[int]
) -> list[RunRow]:
    if not mission_ids or not user_ids:
        return []
    rows = await session.execute(
        select(Run.id, Run.mission_id, Run.user_id, Run.status, Run.started_at, Run.ended_at)
        .where(Run.mission_id.in_(list(mission_ids)), Run.user_id.in_(list(user_ids)))
        .order_by(Run.id)
    )
    return [RunRow(*row) for row in rows]


def run_row(run: Any) -> RunRow:
    return RunRow(run.id, run.mission_id, run.user_id, run.status, run.started_at, run.ended_at)
