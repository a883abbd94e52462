"""Who may open which socket: Origin checks, rover token scope, other runs, revocation."""

from __future__ import annotations

import time
from typing import Any

import httpx
import pytest
import websockets
from websockets.exceptions import ConnectionClosed, InvalidStatus

from tests.server.link.conftest import Peer, World
from tests.waiting import HANDSHAKE_S

# runs on PostgreSQL and the Redis bus too: `pytest --backend=postgres-redis`
pytestmark = pytest.mark.backends

TWIST = {"linear": {"x": 0.1, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": 0.0}}


async def _login_cookie(world: World) -> str:
    async with httpx.AsyncClient(base_url=world.http, timeout=60) as http:
        reply = await http.post(
            "/api/auth/login",
            json={"username": world.student.username, "password": world.student.password},
        )
        assert reply.status_code == 200, reply.text
        return str(reply.cookies["marsyard_session"])


async def _refused(url: str, **kwargs: object) -> int:
    with pytest.raises(InvalidStatus) as refused:
        await websockets.connect(
            url,
            compression=None,
            open_timeout=HANDSHAKE_S,
            **kwargs,  # type: ignore[arg-type]
        )
    return refused.value.response.status_code


async def test_cookie_socket_checks_origin(world: World) -> None:
    cookie = await _login_cookie(world)
    url = world.ws(f"/ws/runs/{world.run_id}")
    header = {"Cookie": f"marsyard_session={cookie}"}
    assert await _refused(url, additional_headers=header, origin="http://evil.example") == 403
    assert await _refused(url, additional_headers=header) == 403  # no Origin at all
    # the page's own origin (the host it connects to) is allowed without configuration
    same = await Peer.connect(url, additional_headers=header, origin=world.http)
    await same.close()
    allowed = await Peer.connect(url, additional_headers=header, origin="http://testserver")
    await allowed.send({"op": "subscribe", "id": "l", "topic": "/marsyard/link"})
    assert (await allowed.recv())["topic"] == "/marsyard/link"
    await allowed.close()


async def test_rover_token_opens_only_the_rover_socket(world: World) -> None:
    assert await _refused(world.ws(f"/ws/runs/{world.run_id}?token={world.rover_token}")) == 403
    async with httpx.AsyncClient(base_url=world.http, timeout=60) as http:
        me = await http.get("/api/me", headers={"Authorization": f"Bearer {world.rover_token}"})
        assert me.status_code == 401
    assert await _refused(world.ws("/ws/rover?token=not-a-token")) == 403
    assert await _refused(world.ws("/ws/rover")) == 403
    # a user's token is not a rover's
    assert await _refused(world.ws(f"/ws/rover?token={world.student.token}")) == 403


async def test_rover_receives_only_its_own_runs_commands(world: World) -> None:
    rover = await Peer.connect(world.rover_url())
    await rover.send({"op": "subscribe", "topic": "/cmd_vel"})
    other = await Peer.connect(world.run_url(world.other, world.other_run_id))
    await other.send({"op": "set_level", "level": "info"})
    await other.send({"op": "publish", "id": "o1", "topic": "/cmd_vel", "msg": TWIST})
    assert (await other.recv())["msg"] == "queued"  # onto rover 2's line, not this one
    with pytest.raises(TimeoutError):
        await rover.recv(within=2.6)
    await rover.close()
    await other.close()


async def test_student_cannot_open_another_students_run(world: World) -> None:
    assert await _refused(world.run_url(world.student, world.other_run_id)) == 403
    assert await _refused(world.run_url(world.student, 999_999)) == 403


async def test_undelayed_view_is_for_teachers_only(world_factory: Any) -> None:
    world: World = await world_factory(downlink_delay_s=30.0)
    assert await _refused(world.run_url(world.student, undelayed="true")) == 403
    assert await _refused(world.run_url(world.observer, undelayed="true")) == 403
    teacher = await Peer.connect(world.run_url(world.teacher, undelayed="true"))
    await teacher.send({"op": "subscribe", "topic": "/odom"})
    rover = await Peer.connect(world.rover_url())
    sent = time.time()
    await rover.send({"op": "publish", "topic": "/odom", "msg": {"n": 1}})
    got = await teacher.recv()
    assert got["msg"] == {"n": 1} and time.time() - sent < 15.0  # the downlink is 30 s
    await rover.close()
    await teacher.close()


async def _closed_within(peer: Peer, seconds: float) -> float:
    started = time.monotonic()
    with pytest.raises(ConnectionClosed):
        while True:
            await peer.recv(within=seconds + 0.5)
    return time.monotonic() - started


# The sockets close on the change itself, not at the next periodic recheck (a minute away
# here); how fast is for bench/, not for a test on a shared machine.
async def test_socket_closes_on_logout(world_factory: object) -> None:
    make = world_factory
    world: World = await make(settings_overrides={"link_recheck_s": 60.0})  # type: ignore[operator]
    student = await Peer.connect(world.run_url(world.student))
    async with httpx.AsyncClient(base_url=world.http, timeout=60) as http:
        logout = await http.post("/api/auth/logout", headers=world.student.headers)
        assert logout.status_code == 204
        assert await _closed_within(student, 20.0) < 20.0
        assert student.socket.close_code == 1008


async def test_socket_closes_on_a_password_change(world_factory: object) -> None:
    world: World = await world_factory(settings_overrides={"link_recheck_s": 60.0})  # type: ignore[operator]
    student = await Peer.connect(world.run_url(world.student))
    async with httpx.AsyncClient(base_url=world.http, timeout=60) as http:
        changed = await http.patch(
            f"/api/users/{world.student.id}",
            json={"password": "a-new-long-password"},
            headers=world.student.headers,
        )
        assert changed.status_code == 200, changed.text
        assert await _closed_within(student, 20.0) < 20.0


async def test_rover_may_publish_only_down_topics(world: World) -> None:
    rover = await Peer.connect(world.rover_url())
    await rover.send({"op": "set_level", "level": "error"})
    await rover.send({"op": "publish", "id": "r1", "topic": "/cmd_vel", "msg": TWIST})
    reply = await rover.recv()
    assert reply["id"] == "r1" and "not a topic a rover may publish" in reply["msg"]
    await rover.send({"op": "subscribe", "id": "r2", "topic": "/odom"})
    reply = await rover.recv()
    assert reply["id"] == "r2" and "not a command topic" in reply["msg"]
    await rover.close()


async def test_a_newer_rover_connection_replaces_the_older(world: World) -> None:
    old = await Peer.connect(world.rover_url())
    new = await Peer.connect(world.rover_url())
    with pytest.raises(ConnectionClosed):
        await old.recv()
    assert old.socket.close_code == 4000
    await new.close()
