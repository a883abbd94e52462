"""Commands to a real daemon through a real server's 2 s delay lines: teleop and the deadman,
a script's events step by step, preemption by a stop, a kill -9 mid-script, a cut link."""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections.abc import Callable
from typing import Any

import httpx
import pytest

from tests.rover_agent.conftest import RoverProcess
from tests.server.link.conftest import Peer, World

DELAY_S = 2.0
CONFIG = {"yard": "mini"}


def stamp(message: dict[str, Any]) -> float:
    t = message["header"]["stamp"]
    return float(t["secs"]) + float(t["nsecs"]) * 1e-9


def position(message: dict[str, Any]) -> tuple[float, float]:
    point = (
        message["pose"]["pose"]["position"]
        if "pose" in message["pose"]
        else message["pose"]["position"]
    )
    return float(point["x"]), float(point["y"])


class Watcher:
    """A viewer's socket read in the background: every frame with the time it arrived."""

    def __init__(self, peer: Peer) -> None:
        self.peer = peer
        self.frames: list[tuple[float, dict[str, Any]]] = []
        self.task = asyncio.create_task(self._read())

    @classmethod
    async def open(cls, url: str, topics: list[str]) -> Watcher:
        peer = await Peer.connect(url)
        for topic in topics:
            await peer.send({"op": "subscribe", "id": topic, "topic": topic})
        return cls(peer)

    async def _read(self) -> None:
        with contextlib.suppress(Exception):
            while True:
                frame = await self.peer.recv(within=3600)
                self.frames.append((time.time(), frame))

    def on(self, topic: str) -> list[tuple[float, dict[str, Any]]]:
        return [(t, f["msg"]) for t, f in self.frames if f.get("topic") == topic]

    def events(self) -> list[dict[str, Any]]:
        return [m for _, m in self.on("/marsyard/events")]

    async def until(self, condition: Callable[[], bool], within: float, what: str) -> None:
        deadline = time.monotonic() + within
        while not condition():
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out waiting for {what}")
            await asyncio.sleep(0.05)

    async def close(self) -> None:
        self.task.cancel()
        await self.peer.close()


async def send_script(world: World, text: str, **fields: Any) -> dict[str, Any]:
    async with httpx.AsyncClient(
        base_url=world.http, headers=world.student.headers, timeout=60
    ) as http:
        reply = await http.post(f"/api/runs/{world.run_id}/script", json={"text": text, **fields})
    assert reply.status_code == 202, reply.text
    return dict(reply.json())


def kinds(events: list[dict[str, Any]], command_id: str | None = None) -> list[tuple[str, int]]:
    return [
        (e["kind"], e["step"])
        for e in events
        if e["kind"] != "pool_changed" and (command_id is None or e["command_id"] == command_id)
    ]


@pytest.mark.slow
async def test_teleop_moves_no_sooner_than_the_round_trip_and_the_deadman_stops_it(
    world_factory: Callable[..., Any], rover_daemon: Callable[..., RoverProcess]
) -> None:
    world: World = await world_factory(uplink_delay_s=DELAY_S, downlink_delay_s=DELAY_S)
    rover = rover_daemon(world, "link-rover", CONFIG, "--backend", "sim")
    teacher = await Watcher.open(world.run_url(world.teacher), ["/sim/ground_truth"])
    student = await Peer.connect(world.run_url(world.student))
    try:
        await teacher.until(lambda: len(teacher.on("/sim/ground_truth")) > 5, 90, "the truth")
        start = position(teacher.on("/sim/ground_truth")[-1][1])
        sent_at = time.time()
        twist = {"linear": {"x": 0.3, "y": 0.0, "z": 0.0}, "angular": {"x": 0, "y": 0, "z": 0}}
        await student.send({"op": "publish", "topic": "/cmd_vel", "msg": twist})

        def moved() -> list[tuple[float, dict[str, Any]]]:
            return [
                (t, m)
                for t, m in teacher.on("/sim/ground_truth")
                if math.dist(position(m), start) > 0.005
            ]

        await teacher.until(lambda: bool(moved()), 60, "the rover to move")
        first_moved_at = moved()[0][0]

        def standing() -> bool:  # the last second of the truth (ten frames) in one place
            last = [position(m) for _, m in teacher.on("/sim/ground_truth")[-10:]]
            return last[0] != start and all(math.dist(p, last[0]) < 1e-9 for p in last)

        await teacher.until(standing, 60, "the rover to stop")
        truth = [(stamp(m), position(m)) for _, m in teacher.on("/sim/ground_truth")]
        end = truth[-1][1]
    finally:
        await student.close()
        await teacher.close()
        assert rover.terminate() == 0, rover.log()
    # up 2 s, then the picture of it moving comes down 2 s
    assert first_moved_at - sent_at >= 2 * DELAY_S - 0.1
    # one command, then nothing: the deadman (0.5 s on the rover's clock) stops it. Judged
    # by the rover's own stamps on the truth (each 0.1 s control tick's), not by how far it
    # went: on a loaded machine late ticks run back to back, and how many of them fall in
    # the 0.5 s varies; every tick that drove must (slack: stamping after the tick).
    pairs = zip(truth[1:], truth, strict=False)
    moving = [t for (t, p), (_, q) in pairs if math.dist(p, q) > 1e-9]
    assert moving and moving[-1] - moving[0] <= 0.5 + 0.3, moving
    assert math.dist(start, end) > 0.01


@pytest.mark.slow
async def test_script_events_step_by_step_and_a_stop_preempts_it(
    world_factory: Callable[..., Any], rover_daemon: Callable[..., RoverProcess]
) -> None:
    world: World = await world_factory(uplink_delay_s=DELAY_S, downlink_delay_s=DELAY_S)
    rover = rover_daemon(world, "link-rover", CONFIG, "--backend", "sim")
    student = await Watcher.open(world.run_url(world.student), ["/marsyard/events"])
    try:
        first = await send_script(world, "forward 0.2\nturn 45\nwait 0.5")
        await student.until(
            lambda: any(e["kind"] == "script_done" for e in student.events()), 90, "script_done"
        )
        script_id = first["message_id"]
        assert kinds(student.events(), script_id) == [
            ("script_started", -1),
            ("step_started", 0),
            ("step_done", 0),
            ("step_started", 1),
            ("step_done", 1),
            ("step_started", 2),
            ("step_done", 2),
            ("script_done", -1),
        ]
        # each step's events come back as it happens, not all at the end
        times = [t for t, m in student.on("/marsyard/events") if m["command_id"] == script_id]
        assert times[-1] - times[0] > 1.0

        long = await send_script(world, "forward 3")
        await student.until(
            lambda: any(
                e["kind"] == "step_started" and e["command_id"] == long["message_id"]
                for e in student.events()
            ),
            90,
            "the long script to start",
        )
        stop = await send_script(world, "wait 0.1", priority=100, preempt="cancel")
        await student.until(
            lambda: any(
                e["kind"] == "script_done" and e["command_id"] == stop["message_id"]
                for e in student.events()
            ),
            90,
            "the stop",
        )
        pool = [
            (e["command_id"], e["status"])
            for e in student.events()
            if e["kind"] == "pool_changed"
            and e["command_id"] in (long["message_id"], stop["message_id"])
        ]
        assert pool[-3:] == [
            (long["message_id"], "cancelled"),
            (stop["message_id"], "active"),
            (stop["message_id"], "complete"),
        ]
        failed = [e for e in student.events() if e["kind"] == "script_failed"]
        assert [e["command_id"] for e in failed] == [long["message_id"]]
        assert "cancelled by" in failed[0]["message"]
    finally:
        await student.close()
        assert rover.terminate() == 0, rover.log()


@pytest.mark.slow
async def test_a_daemon_killed_mid_script_runs_no_command_twice(
    world_factory: Callable[..., Any], rover_daemon: Callable[..., RoverProcess]
) -> None:
    world: World = await world_factory(uplink_delay_s=0.5, downlink_delay_s=0.5)
    rover = rover_daemon(world, "link-rover", CONFIG, "--backend", "sim")
    student = await Watcher.open(world.run_url(world.student), ["/marsyard/events", "/odom"])
    try:
        sent = await send_script(world, "forward 1.5")
        script_id = sent["message_id"]
        await student.until(
            lambda: ("step_started", 0) in kinds(student.events(), script_id), 90, "the step"
        )
        await asyncio.sleep(1.5)
        rover.kill()  # kill -9, mid-move
        await asyncio.sleep(1.0)
        rover.start()  # the same state file
        await student.until(
            lambda: ("script_failed", -1) in kinds(student.events(), script_id), 90, "the report"
        )
        await asyncio.sleep(3.0)
        later = await send_script(world, "turn 10")
        await student.until(
            lambda: ("script_done", -1) in kinds(student.events(), later["message_id"]),
            90,
            "a new script after the restart",
        )
    finally:
        await student.close()
        assert rover.terminate() == 0, rover.log()
    events = [e for e in student.events() if e["command_id"] == script_id]
    assert kinds(events) == [
        ("script_started", -1),
        ("step_started", 0),
        ("script_failed", -1),
    ], "the interrupted script ran again or was not reported"
    assert "restarted" in events[-1]["message"]
    async with httpx.AsyncClient(
        base_url=world.http, headers=world.student.headers, timeout=60
    ) as http:
        reply = await http.get(f"/api/runs/{world.run_id}/messages", params={"limit": 500})
    down = [m for m in reply.json()["items"] if m["direction"] == "down"]
    ids = [m["client_id"] for m in down]
    assert len(ids) == len(set(ids)), "an event was stored twice"
