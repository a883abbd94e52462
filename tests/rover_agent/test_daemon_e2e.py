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
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from server.core.migrate import upgrade_to_head
from server.core.settings import Settings
from tests.server.conftest import make_settings
from tests.server.link.conftest import Peer, ThreadServer, World, build_world, link_app

REPO = Path(__file__).resolve().parents[2]
DELAY_S = 1.0


@pytest.fixture
def settings(tmp_path: Path) -> Settings:
    data_dir = tmp_path / "data"
    data_dir.mkdir()
    upgrade_to_head(f"sqlite+aiosqlite:///{data_dir / 'marsyard.db'}")
    return make_settings(data_dir, link_recheck_s=0.5)


@pytest.fixture
def served(settings: Settings) -> Iterator[ThreadServer]:
    server = ThreadServer(link_app(settings))
    yield server
    server.stop()


def start_daemon(world: World, tmp_path: Path) -> subprocess.Popen[bytes]:
    token = tmp_path / "rover.token"
    token.write_text(world.rover_token + "\n")
    argv = [sys.executable, "-m", "rover_agent.cli", "--server", world.http, "--rover"]
    argv += ["link-rover", "--token-file", str(token), "--backend", "sim"]
    argv += ["--state-file", str(tmp_path / "rover.state.json")]
    log = (tmp_path / "daemon.log").open("wb")
    return subprocess.Popen(argv, cwd=REPO, stdout=log, stderr=subprocess.STDOUT)


def stamped(message: dict[str, Any]) -> float:
    """A message's stamp on the rover's clock: its header's, or an event's own."""
    t = message["header"]["stamp"] if "header" in message else message["stamp"]
    return float(t["secs"]) + float(t["nsecs"]) * 1e-9


def position(frame: dict[str, Any]) -> tuple[float, float]:
    point = frame["msg"]["pose"]["pose"]["position"]
    return float(point["x"]), float(point["y"])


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

        async with httpx.AsyncClient(base_url=world.http, headers=world.student.headers) as http:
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
