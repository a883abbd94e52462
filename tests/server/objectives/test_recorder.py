"""The pose recorder alone: on a real database and an in-process bus, with a stand-in for the
hub's table of runs (the only part of the hub it reads)."""

from __future__ import annotations

from collections.abc import AsyncIterator
from dataclasses import dataclass, field
from typing import Any

import orjson
import pytest
from sqlalchemy import func, select

from server.accounts.models import Role
from server.accounts.schemas import UserCreate
from server.accounts.service import create_user
from server.admin import hasher_for
from server.core.database import Database
from server.core.settings import Settings
from server.link.bus import InProcessBus
from server.missions.models import Mission, MissionKind
from server.objectives.models import RunPose
from server.objectives.recorder import PoseRecorder, RecorderConfig
from server.rovers.models import Rover
from server.runs.models import Run, RunStatus
from server.yards.models import Yard


@dataclass
class _Link:
    status: RunStatus
    rover_id: int | None = 1


@dataclass
class _State:
    link: _Link


@dataclass
class _Hub:
    bus: InProcessBus = field(default_factory=InProcessBus)
    active: dict[int, _State] = field(default_factory=dict)


@pytest.fixture
async def db(settings: Settings) -> AsyncIterator[Database]:
    database = Database(settings.resolved_database_url)
    async with database.transaction() as session:
        user = await create_user(
            session,
            hasher_for(settings),
            None,
            UserCreate(username="rec-student", password="pw-rec-secret", role=Role.student),
        )
        yard = Yard(name="rec-yard", kind="virtual", title="Recorder", document={})
        session.add(yard)
        await session.flush()
        rover = Rover(name="rec-rover", yard_id=yard.id, school_id=1, token_hash="1" * 64)
        session.add(rover)
        await session.flush()
        mission = Mission(
            school_id=1,
            title="Rec",
            kind=MissionKind.teleop,
            yard_id=yard.id,
            rover_id=rover.id,
            uplink_delay_s=0,
            downlink_delay_s=0,
            params={},
        )
        session.add(mission)
        await session.flush()
        session.add(Run(id=1, mission_id=mission.id, rover_id=rover.id, user_id=user.id))
    yield database
    await database.dispose()


def odom(x: float) -> str:
    msg: dict[str, Any] = {
        "pose": {
            "pose": {
                "position": {"x": x, "y": 1.0, "z": 0.0},
                "orientation": {"x": 0, "y": 0, "z": 0, "w": 1},
            }
        }
    }
    return orjson.dumps({"op": "publish", "topic": "/odom", "msg": msg}).decode()


async def stored(db: Database) -> int:
    async with db.transaction() as session:
        return int(await session.scalar(select(func.count(RunPose.id))) or 0)


async def test_samples_are_thinned_bounded_and_stop_with_the_run(db: Database) -> None:
    hub = _Hub()
    hub.active[1] = _State(_Link(RunStatus.active))
    recorder = PoseRecorder(db, hub, RecorderConfig(min_interval_s=10.0, max_per_run=3))  # type: ignore[arg-type]
    await recorder.sync()
    for n in range(50):  # 50 frames at once: one sample kept (one per 10 s)
        hub.bus.publish("live:1:/odom", odom(1.0 + n * 0.01), True)
    hub.bus.publish("live:1:/odom", "not json", True)
    await recorder.flush()
    assert await stored(db) == 1
    recorder.config = RecorderConfig(min_interval_s=0.0, max_per_run=3)
    for n in range(10):  # past the bound of 3 a run: no more, and it says so
        hub.bus.publish("live:1:/odom", odom(2.0 + n), True)
    await recorder.flush()
    assert await stored(db) == 3 and recorder.tracks[1].full
    del hub.active[1]  # ended: the hub's index no longer has it
    await recorder.sync()
    assert 1 not in recorder.tracks and hub.bus.receivers("live:1:/odom") == 0
    await recorder.stop()
