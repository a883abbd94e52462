"""The photograph objective on the real daemon's `capture` events (`--backend sim --camera
sim`): in a virtual yard the simulator's true pose (/sim/ground_truth, which only teachers
see live) places the picture; in a physical yard the truth is not trusted, and the rover's own
pose at the capture (its localizer's estimate) with the estimate's uncertainty places it."""

from __future__ import annotations

from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from sqlalchemy import update

from server.core.database import Database
from server.yards.models import Yard
from tests.server.link.conftest import World
from tests.server.objectives.curriculum import Classroom, start_daemon, until
from tests.server.objectives.test_curriculum import serve_world

PICTURE = [{"kind": "photograph", "landmark": "green-1"}]


@pytest.fixture(params=["virtual", "physical"])
async def yard_world(
    request: pytest.FixtureRequest, tmp_path: Path, migrated_template: Path
) -> AsyncIterator[tuple[World, str]]:
    world, server = await serve_world(tmp_path, migrated_template)
    db = Database(world.settings.resolved_database_url)
    try:
        async with db.transaction() as session:
            await session.execute(update(Yard).values(kind=request.param))
    finally:
        await db.dispose()
    yield world, request.param
    server.stop()


@pytest.mark.slow
async def test_a_picture_is_placed_by_the_truth_or_by_the_estimate(
    yard_world: tuple[World, str], tmp_path: Path
) -> None:
    world, kind = yard_world
    source = "truth" if kind == "virtual" else "estimate"
    async with httpx.AsyncClient(base_url=world.http, timeout=30) as http:
        room = Classroom(world, http)
        await room.call(
            "PATCH",
            f"/api/missions/{world.mission_id}",
            world.teacher,
            json={"objectives": PICTURE},
        )
        daemon = start_daemon(world, tmp_path, camera=True)
        try:
            run_id = world.run_id
            body = await until(
                lambda: room.objectives(run_id), lambda b: b["pose_source"] == source
            )
            assert body["pose_source"] == source, (body, daemon.tail())

            record_events: list[Any] = []

            async def send_and_wait(text: str) -> list[dict[str, Any]]:
                record = await room.send_and_wait(run_id, text)
                record_events[:] = [
                    (e["kind"], e.get("command_id"), e.get("message")) for e in record["events"]
                ]
                captures: list[dict[str, Any]] = record["captures"]
                return captures

            # localized, then a picture facing east from the start: green-1 is far off its axis
            captures = await send_and_wait("scan\nface 0\ncapture")
            assert len(captures) == 1, captures
            body = await room.objectives(run_id)
            assert [o["status"] for o in body["objectives"]] == ["pending"], body

            # beside the ball, facing it: met, with the second picture as the evidence
            captures = await send_and_wait("speed 0.5\ngoto 4.5 2\ngoto 4.5 6\nface 90\ncapture")
            assert len(captures) == 2, "; ".join(map(str, record_events[-12:]))
            body = await until(
                lambda: room.objectives(run_id), lambda b: b["objectives"][0]["status"] == "met"
            )
            verdict = body["objectives"][0]
            assert verdict["status"] == "met", (body, daemon.tail())
            assert verdict["evidence"] == [captures[1]["message_id"]]
            assert body["pose_source"] == source

            # the run ends: the verdict stands, with the one picture that showed the ball
            await room.call("POST", f"/api/runs/{run_id}/end", world.student)
            final = await room.objectives(run_id)
            assert final["objectives"][0]["evidence"] == [captures[1]["message_id"]]
        finally:
            daemon.stop()


FAILING = [
    {"kind": "reach", "x": 5.0, "y": 7.0, "radius_m": 0.3},
    {"kind": "max_scripts", "count": 1},
    {"kind": "within", "seconds": 20},
]


@pytest.fixture
async def served(tmp_path: Path, migrated_template: Path) -> AsyncIterator[World]:
    world, server = await serve_world(tmp_path, migrated_template)
    yield world
    server.stop()


@pytest.mark.slow
async def test_a_script_too_many_and_a_slow_run_fail_on_the_real_daemon(
    served: World, tmp_path: Path
) -> None:
    """The budgets a good template run does not fail, failed on the real daemon: a second
    script, and a run slower than its limit. (no_collision cannot be failed by this daemon: it
    refuses a script that would hit a known obstacle and stops a joystick short of one; its
    failure is checked in test_runs.py and test_checker.py.)"""
    world = served
    async with httpx.AsyncClient(base_url=world.http, timeout=30) as http:
        room = Classroom(world, http)
        await room.call(
            "PATCH",
            f"/api/missions/{world.mission_id}",
            world.teacher,
            json={"objectives": FAILING},
        )
        daemon = start_daemon(world, tmp_path, camera=False)
        try:
            run_id = world.run_id
            body = await until(
                lambda: room.objectives(run_id), lambda b: b["pose_source"] == "truth"
            )
            assert body["pose_source"] == "truth", (body, daemon.tail())
            await room.send_and_wait(run_id, "speed 0.5\ngoto 2.0 4.0\nface 0")
            await room.send_and_wait(run_id, "wait 1")  # a second script: one too many
            body = await room.objectives(run_id)
            assert body["objectives"][1]["status"] == "failed", body
            assert body["objectives"][1]["reason"] == "script 2 sent, at most 1"

            body = await until(
                lambda: room.objectives(run_id), lambda b: b["objectives"][2]["status"] == "failed"
            )
            assert body["objectives"][2]["status"] == "failed", body
            await room.call("POST", f"/api/runs/{run_id}/end", world.student)
            final = await room.objectives(run_id)
            assert [o["status"] for o in final["objectives"]] == ["failed"] * 3, final
            assert "never reached" in final["objectives"][0]["reason"]
        finally:
            daemon.stop()
