"""A real server killed with SIGKILL while commands are in flight, restarted on the same data.

Every acknowledged command reaches the rover after the restart exactly once and in order; a
command sent but not yet acknowledged when the server died may be there or not, but only as a
contiguous tail (the line is first in, first out).
"""

from __future__ import annotations

import asyncio
import os
import re
import signal
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

import httpx
import pytest

from server.core.settings import Settings
from tests.server.link.conftest import Peer, World, build_world, fresh_settings
from tests.waiting import eventually

TWIST = {"linear": {"x": 0.1, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": 0.0}}
ACKED = 1000
SENT = 1200
PORT_RE = re.compile(r"Uvicorn running on http://127\.0\.0\.1:(\d+)")


class ServerProcess:
    """`marsyard serve` on port 0 in a subprocess; the port read from its log."""

    def __init__(self, settings: Settings) -> None:
        env = {
            **os.environ,
            "MARSYARD_ENVIRONMENT": "test",
            "MARSYARD_DATA_DIR": str(settings.data_dir),
            "MARSYARD_SQLITE_SYNCHRONOUS": "FULL",
            "MARSYARD_LINK_COMMANDS_PER_S": "1000000",
            "MARSYARD_LINK_COMMAND_BURST": "1000000",
            "MARSYARD_LINK_USER_COMMANDS_PER_S": "1000000",
            "MARSYARD_LINK_USER_COMMAND_BURST": "1000000",
            "MARSYARD_LINK_RUN_COMMANDS_PER_S": "1000000",
            "MARSYARD_LINK_RUN_COMMAND_BURST": "1000000",
            "MARSYARD_LINK_VIEWER_FRAMES_PER_S": "1000000",
            "MARSYARD_LINK_VIEWER_FRAME_BURST": "1000000",
            "MARSYARD_ARGON2_MEMORY_KIB": "64",
            "MARSYARD_ARGON2_TIME_COST": "1",
        }
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "server.cli", "serve", "--port", "0"],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.log: list[str] = []
        self.port: int | None = None
        self._found = threading.Event()
        threading.Thread(target=self._drain, daemon=True).start()

    def _drain(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.log.append(line)
            match = PORT_RE.search(line)
            if match:
                self.port = int(match.group(1))
                self._found.set()

    def wait_port(self, within: float = 60.0) -> int:
        if not self._found.wait(within) or self.port is None:
            raise RuntimeError("server did not start:\n" + "".join(self.log[-30:]))
        return self.port

    def kill(self) -> None:
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(10)

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()


async def _send_and_kill(world: World, server: ServerProcess) -> list[dict[str, Any]]:
    student = await Peer.connect(world.run_url(world.student))
    await student.send({"op": "set_level", "level": "info"})
    acks: list[dict[str, Any]] = []

    async def sender() -> None:
        for n in range(SENT):
            await student.send({"op": "publish", "id": f"c{n}", "topic": "/cmd_vel", "msg": TWIST})

    sending = asyncio.create_task(sender())
    while len(acks) < ACKED:
        frame = await student.recv(within=30)
        assert frame["level"] == "info", frame
        acks.append(frame)
    server.kill()  # mid-stream: the rest are in the socket, the writer, or nowhere
    sending.cancel()
    return acks


async def _stored(world: World) -> list[dict[str, Any]]:
    async with httpx.AsyncClient(base_url=world.http, timeout=60) as http:
        rows: list[dict[str, Any]] = []
        while True:
            page = await http.get(
                f"/api/runs/{world.run_id}/messages",
                params={"offset": len(rows), "limit": 500},
                headers=world.teacher.headers,
            )
            rows.extend(page.json()["items"])
            if len(rows) >= page.json()["total"]:
                return rows


async def _collect(peer: Peer, count: int, quiet_s: float) -> list[dict[str, Any]]:
    """The `count` frames expected (each given the usual generous wait), then any more that
    come before `quiet_s` of silence: duplicates would."""
    got = [await peer.recv() for _ in range(count)]
    while True:
        try:
            got.append(await peer.recv(within=quiet_s))
        except TimeoutError:
            return got


@pytest.mark.slow
async def test_kill_9_loses_duplicates_and_reorders_nothing(
    tmp_path: Path, migrated_template: Path
) -> None:
    settings = fresh_settings(tmp_path, migrated_template)
    world = await build_world(settings, uplink_delay_s=3.0, downlink_delay_s=0.0)
    first = ServerProcess(settings)
    second: ServerProcess | None = None
    try:
        world.port = await asyncio.to_thread(first.wait_port)
        acks = await _send_and_kill(world, first)
        assert [a["id"] for a in acks] == [f"c{n}" for n in range(ACKED)]  # acked in order

        second = ServerProcess(settings)
        world.port = await asyncio.to_thread(second.wait_port)
        # what the first server committed before it died, all of which must now arrive
        stored = len(await _stored(world))
        assert stored >= ACKED
        rover = await Peer.connect(world.rover_url())
        await rover.send({"op": "subscribe", "topic": "/cmd_vel"})
        delivered = await _collect(rover, stored, quiet_s=5.0)
        await rover.close()

        ids = [frame["id"] for frame in delivered]
        assert len(ids) == len(set(ids)), "a command was delivered twice"
        acked_ids = [a["message_id"] for a in acks]
        assert ids[:ACKED] == acked_ids, "an acknowledged command was lost or reordered"
        # anything past the acknowledged ones is the contiguous tail of what was sent
        seqs = [int(i.split("u")[1]) for i in ids]
        assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))
        assert len(ids) <= SENT

        async def marked() -> list[dict[str, Any]] | None:
            rows = await _stored(world)
            return rows if all(r["status"] != "queued" for r in rows) else None

        rows = await eventually(marked, what="every delivery is written")
        assert [r["message_id"] for r in rows] == ids  # the table agrees, message by message
        assert {r["status"] for r in rows} <= {"delivered", "late"}
        assert all(r["delivered_at"] is not None for r in rows)
    finally:
        first.stop()
        if second is not None:
            second.stop()
