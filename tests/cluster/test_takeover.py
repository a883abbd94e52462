"""kill -9 of the process that owns a run's lines, with 500 commands accepted and not yet due:
another process takes the lines over and the rover (on a process that lives) gets every one
exactly once, in order."""

from __future__ import annotations

import asyncio
import os
import signal
from collections.abc import Awaitable, Callable
from typing import Any

import orjson
import psycopg
import pytest
import websockets
from sqlalchemy.engine import make_url

from server.link.lease import LEASE_NAMESPACE
from tests.cluster.conftest import Cluster, Process, wait_for
from tests.waiting import HANDSHAKE_S

COMMANDS = 500
UPLINK_S = 30.0  # long enough that all 500 are accepted before the first is due
ACCEPTED_WITHIN_S = 20.0
FAST = {  # 500 commands at once are within every limit here
    f"MARSYARD_LINK_{name}": "5000"
    for name in (
        "COMMANDS_PER_S",
        "COMMAND_BURST",
        "USER_COMMANDS_PER_S",
        "USER_COMMAND_BURST",
        "RUN_COMMANDS_PER_S",
        "RUN_COMMAND_BURST",
        "VIEWER_FRAMES_PER_S",
        "VIEWER_FRAME_BURST",
    )
}


def owner_pid(database_url: str, run_id: int) -> int | None:
    """The pid of the `marsyard serve` holding the run's lease (its lock connection's name)."""
    dsn = make_url(database_url).set(drivername="postgresql").render_as_string(False)
    with psycopg.connect(dsn, autocommit=True) as conn:
        row = conn.execute(
            "SELECT a.application_name FROM pg_locks l JOIN pg_stat_activity a USING (pid)"
            " WHERE l.locktype = 'advisory' AND l.granted AND l.classid = %s AND l.objid = %s",
            (LEASE_NAMESPACE, run_id),
        ).fetchone()
    if row is None or not str(row[0]).startswith("marsyard-lease pid="):
        return None
    return int(str(row[0]).split("=", 1)[1])


def delivered_rows(database_url: str, run_id: int) -> int:
    dsn = make_url(database_url).set(drivername="postgresql").render_as_string(False)
    with psycopg.connect(dsn, autocommit=True) as conn:
        row = conn.execute(
            "SELECT count(*) FROM link_messages WHERE run_id = %s AND direction = 'up'"
            " AND status IN ('delivered', 'late')",
            (run_id,),
        ).fetchone()
    return int(row[0]) if row else 0


@pytest.mark.slow
async def test_kill_9_of_the_owner_loses_no_command_and_repeats_none(
    cluster_factory: Callable[..., Awaitable[Cluster]], migrated_postgres_db: str
) -> None:
    cluster = await cluster_factory(env=FAST, uplink_delay_s=UPLINK_S)
    world = cluster.world
    found: list[int] = []

    def owned() -> bool:
        pid = owner_pid(migrated_postgres_db, world.run_id)
        if pid is not None:
            found[:] = [pid]
        return pid is not None

    await wait_for(owned, 60, "a process owning the run's lines")
    by_pid = {p.popen.pid: p for p in cluster.processes}
    owner = by_pid[found[0]]
    survivors: list[Process] = [p for p in cluster.processes if p is not owner]

    # the rover on a process that lives; the student on the owner (its acks are fast there)
    rover = await websockets.connect(
        survivors[0].ws("/ws/rover"),
        additional_headers={"Authorization": f"Bearer {world.rover_token}"},
        compression=None,
        open_timeout=HANDSHAKE_S,
    )
    got: list[dict[str, Any]] = []

    async def receive() -> None:
        async for frame in rover:
            message = orjson.loads(frame)
            if message.get("op") == "publish" and message.get("topic") == "/cmd_vel":
                got.append(message)

    receiving = asyncio.create_task(receive())
    try:
        await rover.send(orjson.dumps({"op": "subscribe", "topic": "/cmd_vel"}).decode())
        student = await websockets.connect(
            owner.ws(f"/ws/runs/{world.run_id}?token={world.student.token}"),
            compression=None,
            open_timeout=HANDSHAKE_S,
        )
        await student.send('{"op": "set_level", "level": "info"}')
        for n in range(COMMANDS):
            twist = {"linear": {"x": n, "y": 0, "z": 0}, "angular": {"x": 0, "y": 0, "z": 0}}
            frame = {"op": "publish", "topic": "/cmd_vel", "msg": twist, "id": f"c{n}"}
            await student.send(orjson.dumps(frame).decode())
        acknowledged: set[str] = set()
        async with asyncio.timeout(ACCEPTED_WITHIN_S):  # all accepted well before any is due
            while len(acknowledged) < COMMANDS:
                status = orjson.loads(await student.recv())
                if status.get("op") == "status":
                    assert status.get("level") == "info", status
                    acknowledged.add(str(status["id"]))
        assert got == []  # none was due yet

        os.kill(owner.popen.pid, signal.SIGKILL)
        owner.popen.wait()

        await wait_for(
            lambda: len(got) >= COMMANDS, UPLINK_S + 90, f"{COMMANDS} commands at the rover"
        )
        # done: every row is marked delivered, so nothing of them is sent again (a second
        # copy of any would have come in among the first 500 and broken their order)
        await wait_for(
            lambda: delivered_rows(migrated_postgres_db, world.run_id) == COMMANDS,
            60,
            "every command marked delivered",
        )
        xs = [message["msg"]["linear"]["x"] for message in got]
        assert xs == list(range(COMMANDS))  # every one, once, in order
        assert len({message["id"] for message in got}) == COMMANDS
        new_owner = owner_pid(migrated_postgres_db, world.run_id)
        assert new_owner in {p.popen.pid for p in survivors}
    finally:
        receiving.cancel()
        await rover.close()
