"""Objectives on real runs: a real server on a free port, a rover on /ws/rover and a student
through the run's delay lines. The rover here is a test peer speaking rosbridge that publishes
what the simulated daemon does (localizer poses, step and `capture` events; see the rover
contract): the recorder takes the poses from the live bus, and the verdicts come from the
stored record."""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from sqlalchemy import func, select, update

from server.app import create_app
from server.core.database import Database
from server.objectives.models import RunPose
from server.yards.models import Yard
from tests.server.link.conftest import (
    Peer,
    ThreadServer,
    World,
    build_world,
    fresh_settings,
)
from tests.server.objectives.scripted import yard_document
from tests.waiting import eventually

DELAY_S = 1.0
OBJECTIVES = [
    {"kind": "reach", "x": 3.0, "y": 1.0, "radius_m": 0.3},
    {"kind": "photograph", "landmark": "red-1"},
    {"kind": "no_collision"},
    {"kind": "max_scripts", "count": 1},
    {"kind": "within", "seconds": 120},
]


@pytest.fixture
async def world(tmp_path: Path, migrated_template: Path) -> AsyncIterator[World]:
    settings = fresh_settings(tmp_path, migrated_template)
    world = await build_world(settings, uplink_delay_s=DELAY_S, downlink_delay_s=DELAY_S)
    db = Database(settings.resolved_database_url)
    try:
        async with db.transaction() as session:  # the link world's yard becomes the mini yard
            await session.execute(update(Yard).values(document=yard_document("mini")))
    finally:
        await db.dispose()
    # create_app, not the link tests' link_app: that one installs a second hub today
    server = ThreadServer(create_app(settings))
    world.port = await asyncio.to_thread(server.start)
    yield world
    server.stop()


def estimate(x: float, y: float, theta: float = 0.0, sigma: float = 0.03) -> dict[str, Any]:
    covariance = [0.0] * 36
    covariance[0] = covariance[7] = sigma**2
    covariance[35] = 0.01**2
    half = theta / 2
    return {
        "header": {"frame_id": "map"},
        "pose": {
            "pose": {
                "position": {"x": x, "y": y, "z": 0.0},
                "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(half), "w": math.cos(half)},
            },
            "covariance": covariance,
        },
    }


def event(kind: str, command_id: str, **fields: Any) -> dict[str, Any]:
    return {
        "op": "publish",
        "topic": "/marsyard/events",
        "msg": {
            "kind": kind,
            "command_id": command_id,
            "step": -1,
            "message": "",
            "camera": "",
            "pose": {"x": 0.0, "y": 0.0, "theta": 0.0},
            **fields,
        },
    }


async def recorded_at(world: World, x: float, since: float) -> bool:
    """Whether the recorder has written a pose at `x` that reached the server after `since`."""
    db = Database(world.settings.resolved_database_url)
    try:
        async with db.transaction() as session:
            found = await session.scalar(
                select(func.count())
                .select_from(RunPose)
                .where(RunPose.run_id == world.run_id, RunPose.t >= since)
                .where(func.abs(RunPose.x - x) < 1e-6)
            )
    finally:
        await db.dispose()
    return bool(found)


async def drive_east(world: World, rover: Peer, start_x: float, end_x: float, steps: int) -> None:
    """The rover's localizer reports it driving east along y = 1, then parked at `end_x`
    until the recorder has that pose: it keeps one sample per 0.2 s as they reach the server,
    and a loaded machine may hand it the last two together."""
    started = time.time()
    for n in range(steps + 1):
        x = start_x + (end_x - start_x) * n / steps
        await rover.send({"op": "publish", "topic": "/localization/pose", "msg": estimate(x, 1.0)})
        await asyncio.sleep(0.25)

    async def parked() -> bool:
        if await recorded_at(world, end_x, started):
            return True
        await rover.send(
            {"op": "publish", "topic": "/localization/pose", "msg": estimate(end_x, 1.0)}
        )
        return False

    await eventually(parked, what=f"the recorder has the pose at x = {end_x}", every_s=0.3)


async def statuses_become(
    http: httpx.AsyncClient, world: World, wanted: list[str], person: Any = None
) -> dict[str, Any]:
    """The run's objectives once their statuses are `wanted` (the verdicts follow the record,
    which follows the link)."""

    async def reached() -> dict[str, Any] | None:
        body = await objectives(http, world, person)
        return body if statuses(body) == wanted else None

    return await eventually(reached, what=f"the objectives become {wanted}")


async def objectives(http: httpx.AsyncClient, world: World, person: Any = None) -> dict[str, Any]:
    reply = await http.get(
        f"/api/runs/{world.run_id}/objectives", headers=(person or world.student).headers
    )
    assert reply.status_code == 200, reply.text
    body: dict[str, Any] = reply.json()
    return body


def statuses(body: dict[str, Any]) -> list[str]:
    return [o["status"] for o in body["objectives"]]


@pytest.mark.slow
async def test_objectives_met_then_failed_on_a_delayed_run(world: World) -> None:
    async with httpx.AsyncClient(base_url=world.http, timeout=30) as http:
        patched = await http.patch(
            f"/api/missions/{world.mission_id}",
            json={"objectives": OBJECTIVES},
            headers=world.teacher.headers,
        )
        assert patched.status_code == 200, patched.text
        rover = await Peer.connect(world.rover_url())
        await rover.send({"op": "subscribe", "topic": "/marsyard/script"})
        await drive_east(world, rover, 1.0, 1.0, 4)  # parked at the start: the recorder has the run
        assert statuses(await objectives(http, world)) == ["pending"] * 5

        sent = await http.post(
            f"/api/runs/{world.run_id}/script",
            json={"text": "goto 3 1\nface 10\ncapture"},
            headers=world.student.headers,
        )
        assert sent.status_code == 202, sent.text
        script = await rover.recv()
        assert script["topic"] == "/marsyard/script"
        command_id = script.get("id", "")
        await rover.send(event("script_started", command_id))
        await drive_east(world, rover, 1.0, 3.0, 8)
        await rover.send(
            event(
                "capture",
                command_id,
                camera="front",
                pose={"x": 3.0, "y": 1.0, "theta": math.radians(10)},
            )
        )
        await rover.send(event("script_done", command_id))

        body = await statuses_become(http, world, ["met", "met", "pending", "met", "met"])
        assert body["pose_source"] == "estimate" and body["scripts"] == 1
        reach, photo = body["objectives"][0], body["objectives"][1]
        assert reach["evidence"][0].startswith("pose:") and reach["at"] is not None
        messages = (
            await http.get(
                f"/api/runs/{world.run_id}/messages?limit=200", headers=world.student.headers
            )
        ).json()["items"]
        capture_ids = [m["message_id"] for m in messages if m["topic"] == "/marsyard/events"]
        assert photo["evidence"][0] in capture_ids

        # a second script does not undo what is met; bumping into the rock fails no_collision
        again = await http.post(
            f"/api/runs/{world.run_id}/script",
            json={"text": "forward 1"},
            headers=world.student.headers,
        )
        assert again.status_code == 202
        await rover.recv()
        await rover.send(event("step_failed", "c2", message="blocked: the rover hit an obstacle"))
        wanted = ["met", "met", "failed", "met", "met"]
        body = await statuses_become(http, world, wanted, world.teacher)
        assert "hit an obstacle" in body["objectives"][2]["reason"]

        hidden = await http.get(f"/api/runs/{world.run_id}/objectives", headers=world.other.headers)
        assert hidden.status_code == 404
        await rover.close()


@pytest.mark.slow
async def test_an_ended_run_decides_what_is_pending(world: World) -> None:
    async with httpx.AsyncClient(base_url=world.http, timeout=30) as http:
        await http.patch(
            f"/api/missions/{world.mission_id}",
            json={"objectives": OBJECTIVES},
            headers=world.teacher.headers,
        )
        rover = await Peer.connect(world.rover_url())
        await rover.send({"op": "subscribe", "topic": "/marsyard/script"})
        for text in ("goto 2 1", "goto 2.5 1"):
            reply = await http.post(
                f"/api/runs/{world.run_id}/script",
                json={"text": text},
                headers=world.student.headers,
            )
            assert reply.status_code == 202
            await rover.recv()
        await drive_east(world, rover, 1.0, 2.5, 6)  # short of the target
        await statuses_become(http, world, ["pending", "pending", "pending", "failed", "pending"])
        ended = await http.post(f"/api/runs/{world.run_id}/end", headers=world.student.headers)
        assert ended.status_code == 200
        body = await objectives(http, world)
        assert statuses(body) == ["failed", "failed", "met", "failed", "failed"], body
        assert "closest 0.50 m" in body["objectives"][0]["reason"]
        assert body["objectives"][1]["reason"] == "no picture was taken"
        assert body["objectives"][3]["reason"] == "script 2 sent, at most 1"
        await rover.close()
