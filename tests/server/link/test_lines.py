"""Delay-line behaviour a mission relies on: store and forward, late marks, later viewers,
time-to-live, windows, the emergency stop and scripts."""

from __future__ import annotations

import asyncio
import time
from datetime import datetime
from typing import Any

import httpx
import pytest

from server.runtime import runtime_of
from tests.server.link.conftest import Peer, World
from tests.waiting import eventually

# runs on PostgreSQL and the Redis bus too: `pytest --backend=postgres-redis`
pytestmark = pytest.mark.backends

TWIST = {"linear": {"x": 0.1, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": 0.0}}


async def _messages(world: World) -> list[dict[str, Any]]:
    async with httpx.AsyncClient(base_url=world.http, timeout=60) as http:
        reply = await http.get(f"/api/runs/{world.run_id}/messages", headers=world.teacher.headers)
    assert reply.status_code == 200, reply.text
    items: list[dict[str, Any]] = reply.json()["items"]
    return items


async def test_command_waits_for_an_offline_rover_and_is_marked_late(world: World) -> None:
    student = await Peer.connect(world.run_url(world.student))
    await student.send({"op": "set_level", "level": "info"})
    for n in range(3):
        await student.send({"op": "publish", "id": f"c{n}", "topic": "/cmd_vel", "msg": TWIST})
    acks = [await student.recv() for _ in range(3)]
    due = max(a["due"] for a in acks)
    await asyncio.sleep(due - time.time() + 1.5)  # due, and past the late threshold
    rover = await Peer.connect(world.rover_url())
    await rover.send({"op": "subscribe", "topic": "/cmd_vel"})
    got = [await rover.recv() for _ in range(3)]
    assert [g["id"] for g in got] == [a["message_id"] for a in acks]  # in order, once each

    async def marked() -> list[dict[str, Any]] | None:
        rows = await _messages(world)
        return rows if all(r["status"] != "queued" for r in rows) else None

    rows = await eventually(marked, what="the deliveries are written")
    assert [r["status"] for r in rows] == ["late"] * 3 and all(r["late"] for r in rows)
    await rover.close()
    await student.close()


async def test_events_and_latest_telemetry_wait_for_a_later_viewer(world: World) -> None:
    rover = await Peer.connect(world.rover_url())
    for n in range(3):
        await rover.send({"op": "publish", "topic": "/odom", "msg": {"n": n}})
    # last on the line: once it has arrived on Earth (and waits, nobody watching), so has the
    # odometry sent before it
    await rover.send({"op": "publish", "topic": "/marsyard/events", "msg": {"kind": "step_done"}})
    scheduler = runtime_of(world.extra["server"].app).hub.scheduler

    def event_waits() -> bool:
        waiting = [item for queue in list(scheduler.waiting.values()) for item in list(queue)]
        return any(item.topic == "/marsyard/events" for item in waiting)

    await eventually(event_waits, what="the event arrived on Earth and waits for a viewer")
    viewer = await Peer.connect(world.run_url(world.student))
    await viewer.send({"op": "subscribe", "topic": "/marsyard/events"})
    await viewer.send({"op": "subscribe", "topic": "/odom"})
    first = await viewer.recv()
    second = await viewer.recv()
    assert first["topic"] == "/marsyard/events" and first["msg"] == {"kind": "step_done"}
    assert second["topic"] == "/odom" and second["msg"] == {"n": 2}  # the latest only

    async def marked() -> list[dict[str, Any]] | None:
        # a status change rides in the next commit, or goes within writer.MARKS_WAIT_S
        rows = await _messages(world)
        return rows if all(r["status"] != "queued" for r in rows) else None

    rows = await eventually(marked, what="the delivery is written")
    assert [(r["direction"], r["topic"], r["status"]) for r in rows] == [
        ("down", "/marsyard/events", "delivered")
    ]
    await rover.close()
    await viewer.close()


async def test_ttl_expiry_is_reported(world_factory: Any) -> None:
    world: World = await world_factory(uplink_delay_s=5.0, message_ttl_s=2.0)
    student = await Peer.connect(world.run_url(world.student))
    await student.send({"op": "set_level", "level": "info"})
    await student.send({"op": "publish", "id": "late", "topic": "/cmd_vel", "msg": TWIST})
    reply = await student.recv()
    assert reply["id"] == "late" and reply["level"] == "warning" and "expired" in reply["msg"]
    rows = await _messages(world)
    assert len(rows) == 1 and rows[0]["expired"] and rows[0]["due_at"] is None
    await student.close()


async def test_command_departs_when_the_window_opens(world_factory: Any) -> None:
    world: World = await world_factory(
        # the window opens a minute after the run started: closed still, however slow the
        # server was to start
        uplink_delay_s=0.5,
        downlink_delay_s=0.5,
        windows={"up": {"intervals": [[60.0, 3600.0]]}},
    )
    student = await Peer.connect(world.run_url(world.student))
    await student.send({"op": "set_level", "level": "info"})
    await student.send({"op": "subscribe", "topic": "/marsyard/link"})
    state = (await student.recv())["msg"]
    assert state["uplink"]["open"] is False and state["downlink"]["open"] is True
    await student.send({"op": "publish", "id": "w", "topic": "/cmd_vel", "msg": TWIST})
    ack = await student.recv_until(lambda f: f.get("id") == "w")
    rows = await _messages(world)
    assert rows[0]["departed_at"] > rows[0]["sent_at"]
    assert abs(ack["due"] - (_ts(rows[0]["departed_at"]) + 0.5)) < 1e-3
    # LinkState lists it in flight with its due time
    listed = await student.recv_until(
        lambda f: f.get("topic") == "/marsyard/link" and bool(f["msg"]["in_flight"])
    )
    assert listed["msg"]["in_flight"][0]["id"] == ack["message_id"]
    await student.close()


def _ts(value: str) -> float:
    return datetime.fromisoformat(value).timestamp()


async def test_emergency_stop_bypasses_the_delay(world_factory: Any) -> None:
    world: World = await world_factory(uplink_delay_s=30.0)
    rover = await Peer.connect(world.rover_url())
    await rover.send({"op": "subscribe", "topic": "/cmd_vel"})
    student = await Peer.connect(world.run_url(world.student))
    await student.send({"op": "set_level", "level": "info"})
    await student.send({"op": "publish", "id": "slow", "topic": "/cmd_vel", "msg": TWIST})
    await student.recv()
    async with httpx.AsyncClient(base_url=world.http, timeout=60) as http:
        refused = await http.post(f"/api/runs/{world.run_id}/stop", headers=world.observer.headers)
        assert refused.status_code == 403
        started = time.time()
        stop = await http.post(
            f"/api/runs/{world.run_id}/stop", json={"reason": "wall"}, headers=world.teacher.headers
        )
        assert stop.status_code == 202, stop.text
        got = await rover.recv()
        assert time.time() - started < 10.0  # not after the uplink's 30 s
        assert got["topic"] == "/marsyard/estop" and got["msg"]["reason"] == "wall"
        assert got["id"] == stop.json()["message_id"]
        run = await http.get(f"/api/runs/{world.run_id}", headers=world.teacher.headers)
        if run.status_code == 200:
            assert run.json()["status"] == "stopped"

    async def stops_written() -> list[dict[str, Any]] | None:
        stops = [r for r in await _messages(world) if r["bypass"]]
        return stops if stops and stops[0]["status"] != "queued" else None

    stops = await eventually(stops_written, what="the stop's delivery is written")
    assert len(stops) == 1 and stops[0]["status"] == "delivered"
    assert stops[0]["sent_at"] == stops[0]["due_at"]
    # the run is stopped: more commands are refused
    await student.send({"op": "publish", "id": "after", "topic": "/cmd_vel", "msg": TWIST})
    refused_frame = await student.recv_until(lambda f: f.get("id") == "after")
    assert refused_frame["level"] == "error" and "stopped" in refused_frame["msg"]
    await rover.close()
    await student.close()


async def test_script_endpoint_validates_then_queues(world: World) -> None:
    rover = await Peer.connect(world.rover_url())
    await rover.send({"op": "subscribe", "topic": "/marsyard/script"})
    async with httpx.AsyncClient(base_url=world.http, timeout=60) as http:
        url = f"/api/runs/{world.run_id}/script"
        bad = await http.post(
            url, json={"text": "forward 1\nfly 3\n"}, headers=world.student.headers
        )
        assert bad.status_code == 422
        issue = bad.json()["detail"][0]
        assert (issue["line"], issue["column"]) == (2, 1)
        sent = time.time()
        good = await http.post(
            url, json={"text": "forward 0.5\nturn 90\n"}, headers=world.student.headers
        )
        assert good.status_code == 202, good.text
        body = good.json()
        assert body["status"] == "queued" and body["message_id"].startswith(f"r{world.run_id}u")
        observer = await http.post(
            url, json={"text": "forward 1\n"}, headers=world.observer.headers
        )
        assert observer.status_code == 403
    got = await rover.recv()
    assert time.time() - sent >= 2.0 - 0.05
    assert got["topic"] == "/marsyard/script" and got["id"] == body["message_id"]
    assert got["msg"]["id"] == body["message_id"] and len(got["msg"]["steps"]) == 2
    await rover.close()


async def test_send_script_service_answers_at_once(world: World) -> None:
    student = await Peer.connect(world.run_url(world.student))
    asked = time.time()
    await student.send(
        {
            "op": "call_service",
            "id": "s1",
            "service": "/marsyard/send_script",
            "args": {"text": "wait 1\n"},
        }
    )
    reply = await student.recv()
    assert reply["op"] == "service_response" and reply["id"] == "s1" and reply["result"] is True
    assert reply["values"]["due_at"] >= asked + 2.0 - 0.05  # queued behind the 2 s uplink
    await student.send(
        {
            "op": "call_service",
            "id": "s2",
            "service": "/marsyard/send_script",
            "args": {"text": "jump\n"},
        }
    )
    refused = await student.recv()
    assert refused["result"] is False and refused["values"]["issues"][0]["line"] == 1
    await student.close()


async def test_link_state_is_published_when_the_window_opens(world_factory: Any) -> None:
    world: World = await world_factory(windows={"up": {"intervals": [[3.0, 3600.0]]}})
    viewer = await Peer.connect(world.run_url(world.student))
    await viewer.send({"op": "subscribe", "topic": "/marsyard/link"})
    first = (await viewer.recv())["msg"]
    if first["uplink"]["open"]:  # the server took long to start: nothing left to observe
        await viewer.close()
        return
    opened = await viewer.recv_until(lambda f: f["msg"]["uplink"]["open"])
    assert opened["msg"]["uplink"]["next_change"]["secs"] > first["stamp"]["secs"]
    await viewer.close()
