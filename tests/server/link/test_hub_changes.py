"""The hub follows runs by change events: a run ended or started through the API reaches it
at once (the fallback poll is set far beyond the test's deadline), and the fallback still
catches a change written to the database behind the server's back."""

from __future__ import annotations

import asyncio
import sqlite3
import time
from collections.abc import Callable
from typing import Any

import httpx

from server.link.hub import Hub
from server.runs.models import Run, RunStatus
from server.runtime import runtime_of
from tests.server.link.conftest import Peer, World

NEVER_S = 3600.0  # a fallback period no test waits for
DEADLINE_S = 10.0


def hub_of(world: World) -> Hub:
    return runtime_of(world.extra["server"].app).hub


async def until(condition: Callable[[], bool], what: str, within_s: float = DEADLINE_S) -> None:
    deadline = time.monotonic() + within_s
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"not within {within_s} s: {what}")
        await asyncio.sleep(0.02)


def drives(hub: Hub, rover_id: int) -> int | None:
    cached = hub.rover_runs.get(rover_id)
    return None if cached is None else cached[0]


def status_of(hub: Hub, run_id: int) -> RunStatus | None:
    link = hub.cached_run(run_id)
    return None if link is None else link.status


async def connected(world: World) -> tuple[Peer, Peer]:
    """The rover and the driving student, connected (the hub then holds the run)."""
    rover = await Peer.connect(world.rover_url())
    viewer = await Peer.connect(world.run_url(world.student))
    hub = hub_of(world)
    await until(lambda: world.rover_id in hub.rovers, "the rover is connected")
    await until(lambda: status_of(hub, world.run_id) is RunStatus.active, "the run is held")
    return rover, viewer


async def test_a_run_ended_and_started_through_the_api_reaches_the_hub_at_once(
    world_factory: Callable[..., Any],
) -> None:
    world: World = await world_factory({"changes_fallback_s": NEVER_S})
    hub = hub_of(world)
    rover, viewer = await connected(world)
    try:
        assert drives(hub, world.rover_id) == world.run_id
        async with httpx.AsyncClient(base_url=world.http, timeout=15) as http:
            ended = await http.post(f"/api/runs/{world.run_id}/end", headers=world.student.headers)
            assert ended.status_code == 200, ended.text
            await until(lambda: drives(hub, world.rover_id) is None, "the rover drives nothing")
            await until(
                lambda: status_of(hub, world.run_id) is RunStatus.ended, "the run's link ended"
            )

            started = await http.post(
                f"/api/missions/{world.mission_id}/runs", headers=world.student.headers
            )
            assert started.status_code == 201, started.text
            new_run = started.json()["id"]
            await until(lambda: drives(hub, world.rover_id) == new_run, "the rover drives it")
    finally:
        await viewer.close()
        await rover.close()


async def test_a_command_on_a_new_run_waits_for_the_rover_not_for_the_old_run_s_end(
    world_factory: Callable[..., Any],
) -> None:
    """A command sent the moment a new run starts, while the hub still holds the rover as
    driving its previous run (the change is on its way), is delivered, not expired."""
    world: World = await world_factory(
        {"changes_fallback_s": NEVER_S}, uplink_delay_s=0.0, downlink_delay_s=0.0
    )
    hub = hub_of(world)
    rover, viewer = await connected(world)
    await rover.send({"op": "subscribe", "topic": "/cmd_vel"})
    await viewer.close()
    try:
        async with httpx.AsyncClient(base_url=world.http, timeout=15) as http:
            ended = await http.post(f"/api/runs/{world.run_id}/end", headers=world.student.headers)
            assert ended.status_code == 200, ended.text
            await until(lambda: drives(hub, world.rover_id) is None, "the rover drives nothing")
            started = await http.post(
                f"/api/missions/{world.mission_id}/runs", headers=world.student.headers
            )
            assert started.status_code == 201, started.text
            new_run = started.json()["id"]
            await until(lambda: drives(hub, world.rover_id) == new_run, "the rover drives it")
        # as if the change had not arrived yet: the hub last saw the rover on the old run
        hub.rover_runs[world.rover_id] = (world.run_id, time.monotonic())
        student = await Peer.connect(world.run_url(world.student, new_run))
        await student.send({"op": "set_level", "level": "info"})
        twist = {"linear": {"x": 0.2, "y": 0.0, "z": 0.0}, "angular": {"x": 0, "y": 0, "z": 0}}
        await student.send({"op": "publish", "id": "c1", "topic": "/cmd_vel", "msg": twist})
        command = await rover.recv_until(lambda f: f.get("topic") == "/cmd_vel", within=20)
        assert command["msg"]["linear"]["x"] == 0.2
        assert drives(hub, world.rover_id) == new_run
        await student.close()
    finally:
        await rover.close()


async def test_the_fallback_catches_a_run_ended_behind_the_servers_back(
    world_factory: Callable[..., Any],
) -> None:
    world: World = await world_factory({"changes_fallback_s": 0.5})
    hub = hub_of(world)
    rover, viewer = await connected(world)
    try:
        # as the command line or another process would: no event reaches this server
        with sqlite3.connect(world.settings.data_dir / "marsyard.db") as elsewhere:
            elsewhere.execute("UPDATE runs SET status = 'ended' WHERE id = ?", (world.run_id,))
        await until(lambda: drives(hub, world.rover_id) is None, "the rover drives nothing")
        await until(lambda: status_of(hub, world.run_id) is RunStatus.ended, "the run's link ended")
    finally:
        await viewer.close()
        await rover.close()


async def test_a_rovers_socket_closes_at_once_when_its_token_is_rotated(
    world_factory: Callable[..., Any],
) -> None:
    world: World = await world_factory({"changes_fallback_s": NEVER_S, "link_recheck_s": NEVER_S})
    hub = hub_of(world)
    rover = await Peer.connect(world.rover_url())
    try:
        await until(lambda: world.rover_id in hub.rovers, "the rover is connected")
        async with httpx.AsyncClient(base_url=world.http, timeout=15) as http:
            rotated = await http.post(
                f"/api/rovers/{world.rover_id}/token", headers=world.teacher.headers
            )
            assert rotated.status_code == 200, rotated.text
        await asyncio.wait_for(rover.socket.wait_closed(), DEADLINE_S)
        assert rover.socket.close_code == 1008
    finally:
        await rover.close()


async def test_an_observers_socket_closes_at_once_when_the_mission_drops_their_class(
    world_factory: Callable[..., Any],
) -> None:
    world: World = await world_factory({"changes_fallback_s": NEVER_S, "link_recheck_s": NEVER_S})
    observer = await Peer.connect(world.run_url(world.observer))
    driver = await Peer.connect(world.run_url(world.student))
    try:
        hub = hub_of(world)
        await until(lambda: hub.mission_of(world.run_id) == world.mission_id, "the run is held")
        async with httpx.AsyncClient(base_url=world.http, timeout=15) as http:
            changed = await http.patch(
                f"/api/missions/{world.mission_id}",
                json={"observer_class_ids": []},
                headers=world.teacher.headers,
            )
            assert changed.status_code == 200, changed.text
        await asyncio.wait_for(observer.socket.wait_closed(), DEADLINE_S)
        assert observer.socket.close_code == 1008
        # the driver was re-checked too, and keeps watching: their access did not change
        await driver.send({"op": "call_service", "id": "t", "service": "/rosapi/get_time"})
        reply = await driver.recv_until(lambda f: f.get("op") == "service_response")
        assert reply["id"] == "t" and reply["result"] is True
    finally:
        await observer.close()
        await driver.close()


async def test_a_run_started_here_and_changed_again_by_another_unit_of_work_is_read_again(
    world_factory: Callable[..., Any],
) -> None:
    """The hub takes a run it was told of as its unit of work committed (`run_started`)
    without reading it again on that commit's event; a later change of the run (here
    another unit of work of the server's, not the runs API) is still read."""
    world: World = await world_factory({"changes_fallback_s": NEVER_S})
    hub = hub_of(world)
    rover, viewer = await connected(world)
    try:
        async with httpx.AsyncClient(base_url=world.http, timeout=15) as http:
            ended = await http.post(f"/api/runs/{world.run_id}/end", headers=world.student.headers)
            assert ended.status_code == 200, ended.text
            started = await http.post(
                f"/api/missions/{world.mission_id}/runs", headers=world.student.headers
            )
            assert started.status_code == 201, started.text
        new_run = started.json()["id"]
        assert drives(hub, world.rover_id) == new_run  # told as it committed
        db = runtime_of(world.extra["server"].app).db
        async with db.transaction() as session:
            run = await session.get(Run, new_run)
            assert run is not None
            run.status = RunStatus.stopped
        await until(lambda: drives(hub, world.rover_id) is None, "the rover drives nothing")
        await until(lambda: status_of(hub, new_run) is RunStatus.stopped, "the run's link stopped")
    finally:
        await viewer.close()
        await rover.close()
