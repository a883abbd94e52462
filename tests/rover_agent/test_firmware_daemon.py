"""End to end on the real firmware: a real server, `marsyard-rover --backend serial:PORT` as a
subprocess, the firmware built with avr-gcc running in simavr behind the port, a student's run.

The same daemon and the same script as the simulated rover's end-to-end test: `forward 0.3`
turns the emulated wheels, the firmware's encoder counts come back as /odom, and the rover
stops when odometry says 0.3 m; /marsyard/status carries the battery the firmware measured.
"""

from __future__ import annotations

import asyncio
import json
import math
import signal
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from rover_agent.firmware.emulator import EmulatedRover, build_firmware, simavr_missing
from server.core.settings import Settings
from tests.rover_agent.link_daemon import position, stamped, start_link_daemon
from tests.rover_agent.serial_support import FakeFirmware
from tests.server.link.conftest import Peer, ThreadServer, World, build_world

MISSING = simavr_missing()

pytestmark = pytest.mark.slow
needs_simavr = pytest.mark.skipif(
    MISSING is not None, reason=f"the firmware cannot be emulated here: {MISSING}"
)


@pytest.fixture
def emulated(tmp_path: Path) -> Iterator[EmulatedRover]:
    elf, harness = build_firmware(tmp_path / "firmware")
    rover = EmulatedRover(elf, harness, tmp_path / "ttyACM0")
    yield rover
    rover.close()


def start_daemon(world: World, tmp_path: Path, port: Path | str) -> subprocess.Popen[bytes]:
    # a little faster than the default, so the move's time limit leaves room for an emulator
    # that runs slower than real time on a loaded machine
    (tmp_path / "rover.json").write_text(json.dumps({"default_speed_mps": 0.3}))
    backend = ("--backend", f"serial:{port}", "--camera", "none")
    return start_link_daemon(world, tmp_path, *backend, "--config", str(tmp_path / "rover.json"))


@needs_simavr
async def test_a_script_drives_the_emulated_firmware_through_the_daemon(
    settings: Settings, served: ThreadServer, emulated: EmulatedRover, tmp_path: Path
) -> None:
    world = await build_world(settings, uplink_delay_s=0.0, downlink_delay_s=0.0)
    world.port = await asyncio.to_thread(served.start)
    daemon = start_daemon(world, tmp_path, emulated.link)
    student = await Peer.connect(world.run_url(world.student))
    log = tmp_path / "daemon.log"
    try:
        for topic in ("/odom", "/marsyard/events", "/marsyard/status"):
            await student.send({"op": "subscribe", "id": topic, "topic": topic})
        # the first status may go out before the firmware's first report has come in
        status = await student.recv_until(
            lambda f: f.get("topic") == "/marsyard/status" and f["msg"]["battery_voltage"] > 0,
            within=60,
        )
        assert status["msg"]["battery_voltage"] == pytest.approx(7.4, abs=0.1), log.read_text()
        first = await student.recv_until(lambda f: f.get("topic") == "/odom")
        start = position(first)

        async with httpx.AsyncClient(
            base_url=world.http, headers=world.student.headers, timeout=60
        ) as http:
            reply = await http.post(
                f"/api/runs/{world.run_id}/script", json={"text": "forward 0.3"}
            )
        assert reply.status_code == 202, reply.text

        events: list[dict[str, Any]] = []
        last, moving_seen = first, False
        deadline = time.monotonic() + 90
        while not any(e["kind"] in ("script_done", "script_failed") for e in events):
            frame = await student.recv(within=max(0.1, deadline - time.monotonic()))
            moving_seen = moving_seen or emulated.motors[0] > 0
            if frame.get("topic") == "/marsyard/events":
                events.append(frame["msg"])
            elif frame.get("topic") == "/odom":
                last = frame
        kinds = [e["kind"] for e in events if e["kind"] != "pool_changed"]
        assert kinds[-1] == "script_done", (events, log.read_text())
        assert moving_seen
        assert await emulated.wait_motors(lambda m: m == (0, 0), 30.0)
        # odometry from after the wheels stopped (the firmware's last counts included)
        stopped_at = time.time()
        while stamped(last["msg"]) <= stopped_at + 0.5:
            frame = await student.recv()
            if frame.get("topic") == "/odom":
                last = frame
        # the move ends when odometry says 0.3 m; what the wheels roll on until the stop
        # reaches the chip is the loop's latency (on a loaded machine, with a slow emulator,
        # up to about a second at 0.3 m/s)
        assert 0.28 <= math.dist(start, position(last)) <= 0.6

        daemon.send_signal(signal.SIGTERM)
        assert daemon.wait(timeout=20) == 0, log.read_text()
        assert emulated.motors == (0, 0)
    finally:
        await student.close()
        if daemon.poll() is None:
            daemon.kill()
            daemon.wait()


async def test_a_pulled_cable_shows_in_the_status_and_the_rover_recovers(
    settings: Settings, served: ThreadServer, tmp_path: Path
) -> None:
    """The fake firmware (fast to unplug): the daemon's status names the lost port while the
    cable is out, and is healthy again once it is back, without a restart."""
    world = await build_world(settings, uplink_delay_s=0.0, downlink_delay_s=0.0)
    world.port = await asyncio.to_thread(served.start)
    firmware = FakeFirmware(tmp_path / "ttyACM-fake")
    firmware.plug()
    daemon = start_daemon(world, tmp_path, firmware.link)
    student = await Peer.connect(world.run_url(world.student))
    log = tmp_path / "daemon.log"

    def status(predicate: Any) -> Any:
        return lambda f: f.get("topic") == "/marsyard/status" and predicate(f["msg"])

    try:
        await student.send({"op": "subscribe", "id": "s", "topic": "/marsyard/status"})
        await student.recv_until(status(lambda m: m["battery_voltage"] > 0), within=30)
        firmware.unplug()
        lost = await student.recv_until(status(lambda m: "lost" in m["health_message"]))
        assert "ttyACM-fake" in lost["msg"]["health_message"] and lost["msg"]["health"] == "error"
        firmware.plug()
        await student.recv_until(status(lambda m: "lost" not in m["health_message"]))
        assert daemon.poll() is None, log.read_text()  # the same process all along
        daemon.send_signal(signal.SIGTERM)
        assert daemon.wait(timeout=20) == 0, log.read_text()
    finally:
        await student.close()
        if daemon.poll() is None:
            daemon.kill()
            daemon.wait()
        firmware.unplug()
