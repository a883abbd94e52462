"""End to end: a real server, `marsyard-rover --backend sim` as a subprocess, a student's run.

The student watches /odom and /marsyard/events through the run's 1 s delay lines, sends
`forward 0.3` with POST /api/runs/{id}/script, sees the step events and the odometry move by
about 0.3 m; SIGTERM then stops the daemon cleanly (exit status 0).
"""

from __future__ import annotations

import asyncio
import math
import signal
import subprocess
import time
from pathlib import Path
from typing import Any

import httpx
import pytest

from server.core.settings import Settings
from tests.rover_agent.link_daemon import position, stamped, start_link_daemon
from tests.server.link.conftest import Peer, ThreadServer, World, build_world

DELAY_S = 1.0


def start_daemon(world: World, tmp_path: Path) -> subprocess.Popen[bytes]:
    return start_link_daemon(world, tmp_path, "--backend", "sim")


@pytest.mark.slow
async def test_a_script_drives_the_sim_rover_through_a_delayed_run(
    settings: Settings, served: ThreadServer, tmp_path: Path
) -> None:
    world = await build_world(settings, uplink_delay_s=DELAY_S, downlink_delay_s=DELAY_S)
    world.port = await asyncio.to_thread(served.start)
    daemon = start_daemon(world, tmp_path)
    student = await Peer.connect(world.run_url(world.student))
    try:
        for topic in ("/odom", "/marsyard/events"):
            await student.send({"op": "subscribe", "id": topic, "topic": topic})
        first = await student.recv_until(lambda f: f.get("topic") == "/odom", within=30)
        start = position(first)

        async with httpx.AsyncClient(
            base_url=world.http, headers=world.student.headers, timeout=60
        ) as http:
            reply = await http.post(
                f"/api/runs/{world.run_id}/script", json={"text": "forward 0.3"}
            )
        assert reply.status_code == 202, reply.text

        events: list[dict[str, Any]] = []
        last = first
        deadline = time.monotonic() + 90
        while not any(e["kind"] == "script_done" for e in events):
            frame = await student.recv(within=max(0.1, deadline - time.monotonic()))
            if frame.get("topic") == "/marsyard/events":
                events.append(frame["msg"])
            elif frame.get("topic") == "/odom":
                last = frame
        # odometry the rover sent after the script was done (it follows on the same line)
        done_at = stamped(next(e for e in events if e["kind"] == "script_done"))
        while stamped(last["msg"]) <= done_at + 0.2:
            frame = await student.recv()
            if frame.get("topic") == "/odom":
                last = frame

        kinds = [(e["kind"], e["step"]) for e in events if e["kind"] != "pool_changed"]
        assert kinds == [
            ("script_started", -1),
            ("step_started", 0),
            ("step_done", 0),
            ("script_done", -1),
        ]
        moved = math.dist(start, position(last))
        assert moved == pytest.approx(0.3, abs=0.05)

        daemon.send_signal(signal.SIGTERM)
        assert daemon.wait(timeout=20) == 0, (tmp_path / "daemon.log").read_text()
        log = (tmp_path / "daemon.log").read_text()
        assert "signal: stopping" in log and "not sent before closing" not in log
    finally:
        await student.close()
        if daemon.poll() is None:
            daemon.kill()
            daemon.wait()
