"""Faults a rover meets: the link cut mid-script, a camera that fails, a restart that must not
run a command twice; each against a real server."""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest

from localization.yard import load_yard
from rover_agent.backends import BackendContext, make_backend
from rover_agent.cameras import CameraContext, CameraError, make_camera
from rover_agent.cli import build_localizer
from rover_agent.config import RoverConfig
from rover_agent.daemon import Daemon
from rover_agent.link import Backoff, LinkClient, LinkCore
from rover_agent.state import StateStore
from tests.rover_agent.conftest import RoverProcess
from tests.rover_agent.test_daemon import script_inbound
from tests.rover_agent.test_rover_commands import Watcher, kinds, send_script
from tests.server.link.conftest import World, until_advertised

MINI = load_yard("mini")


class CuttableLink:
    """A TCP forwarder between a rover and the server whose cable can be pulled."""

    def __init__(self, target_port: int) -> None:
        self.target_port = target_port
        self.writers: list[asyncio.StreamWriter] = []
        self.refusing = False
        self.server: asyncio.Server | None = None

    async def start(self) -> int:
        self.server = await asyncio.start_server(self._client, "127.0.0.1", 0)
        return int(self.server.sockets[0].getsockname()[1])

    async def _client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        if self.refusing:
            writer.close()
            return
        up_reader, up_writer = await asyncio.open_connection("127.0.0.1", self.target_port)
        self.writers += [writer, up_writer]

        async def pump(source: asyncio.StreamReader, sink: asyncio.StreamWriter) -> None:
            with contextlib.suppress(OSError):
                while data := await source.read(65536):
                    sink.write(data)
                    await sink.drain()
            sink.close()

        await asyncio.gather(pump(reader, up_writer), pump(up_reader, writer))

    def cut(self) -> None:
        self.refusing = True
        for writer in self.writers:
            writer.transport.abort()
        self.writers.clear()

    def mend(self) -> None:
        self.refusing = False

    async def close(self) -> None:
        self.cut()
        if self.server is not None:
            self.server.close()
            await self.server.wait_closed()


@pytest.mark.slow
async def test_a_cut_link_mid_script_loses_no_event_and_repeats_none(
    world_factory: Callable[..., Any], rover_daemon: Callable[..., RoverProcess]
) -> None:
    world: World = await world_factory(uplink_delay_s=1.0, downlink_delay_s=1.0)
    cable = CuttableLink(world.port)
    proxy_port = await cable.start()
    via_cable = World(**{**world.__dict__, "port": proxy_port})
    rover = rover_daemon(via_cable, "link-rover", {"yard": "mini"}, "--backend", "sim")
    student = await Watcher.open(world.run_url(world.student), ["/marsyard/events"])
    try:
        await until_advertised(world, "/marsyard/events")  # the rover is connected
        sent = await send_script(world, "forward 0.4\nturn 90\nforward 0.4\nturn -90")
        script_id = sent["message_id"]
        await student.until(
            lambda: ("step_started", 0) in kinds(student.events(), script_id), 90, "the start"
        )
        cable.cut()  # pulled mid-script: the rover drives on by itself
        await asyncio.sleep(6.0)
        cable.mend()
        await student.until(
            lambda: ("script_done", -1) in kinds(student.events(), script_id), 120, "the end"
        )
        await asyncio.sleep(2.0)  # anything repeated would have arrived by now
    finally:
        await student.close()
        assert rover.terminate() == 0, rover.log()
        await cable.close()
    assert kinds(student.events(), script_id) == [
        ("script_started", -1),
        *[(kind, step) for step in range(4) for kind in ("step_started", "step_done")],
        ("script_done", -1),
    ]
    assert "link down" in rover.log()
    async with httpx.AsyncClient(
        base_url=world.http, headers=world.student.headers, timeout=60
    ) as http:
        reply = await http.get(f"/api/runs/{world.run_id}/messages", params={"limit": 500})
    ids = [m["client_id"] for m in reply.json()["items"] if m["direction"] == "down"]
    assert len(ids) == len(set(ids)), "an event was stored twice"


class FlakyCamera:
    """The sim camera, failing on every other picture as an unplugged USB camera would."""

    def __init__(self, inner: Any) -> None:
        self.inner, self.count = inner, 0
        self.name, self.model, self.fixed_pose = inner.name, inner.model, None

    @property
    def taken(self) -> float:
        return float(self.inner.taken)

    def trigger(self) -> None:
        self.inner.trigger()

    def grab(self) -> np.ndarray:
        self.count += 1
        if self.count % 2 == 0:
            raise CameraError("no frame from /dev/video0 (unplugged?)")
        return np.asarray(self.inner.grab())

    def close(self) -> None:
        self.inner.close()


@pytest.mark.slow
async def test_a_failing_camera_is_reported_and_the_rover_drives_on(
    world_factory: Callable[..., Any], tmp_path: Path
) -> None:
    world: World = await world_factory(uplink_delay_s=0.2, downlink_delay_s=0.2)
    config = RoverConfig.model_validate({"yard": "mini", "camera": {"fps": 5}})
    backend = make_backend("sim", BackendContext(MINI, config))
    camera = FlakyCamera(make_camera("sim", CameraContext(MINI, config, backend)))
    localizer = build_localizer(config, MINI, camera, backend)

    def client(on_inbound: Any, topics: list[str], on_acked: Any) -> LinkClient:
        return LinkClient(
            world.ws("/ws/rover"), world.rover_token, on_inbound, Backoff(0.05), None,
            LinkCore(topics), on_acked,
        )  # fmt: skip

    daemon = Daemon(
        config, MINI, backend, camera, localizer, client, StateStore(tmp_path / "s.json")
    )
    running = asyncio.create_task(daemon.run())
    student = await Watcher.open(
        world.run_url(world.student), ["/marsyard/events", "/marsyard/status"]
    )
    try:
        await until_advertised(world, "/marsyard/events")  # the rover is connected
        sent = await send_script(world, "forward 0.3")
        await student.until(
            lambda: ("script_done", -1) in kinds(student.events(), sent["message_id"]),
            90,
            "the script despite the camera",
        )
        await student.until(
            lambda: any(m["health"] == "warning" for _, m in student.on("/marsyard/status")),
            60,
            "a status warning",
        )
        statuses = [m for _, m in student.on("/marsyard/status")]
        warning = next(m for m in statuses if m["health"] == "warning")
        assert (
            "camera front" in warning["health_message"] and "unplugged" in warning["health_message"]
        )
        assert daemon.frames_sent > 0  # the pictures that did come went out
    finally:
        await student.close()
        daemon.request_stop()
        assert await asyncio.wait_for(running, 60) == 0


def test_a_command_redelivered_after_a_restart_is_not_executed_again(tmp_path: Path) -> None:
    config = RoverConfig()
    store = StateStore(tmp_path / "rover.state.json")

    def daemon() -> Daemon:
        backend = make_backend("sim", BackendContext(MINI, config))

        def client(on_inbound: Any, topics: list[str], on_acked: Any) -> LinkClient:
            return LinkClient("ws://127.0.0.1:9/ws/rover", "t", on_inbound, core=LinkCore(topics))

        return Daemon(config, MINI, backend, None, None, client, store)

    first = daemon()
    first._on_inbound(script_inbound("forward 0.5", "s-1", "r1u1"))  # saved before it moves
    assert first.brain.unfinished() == ["s-1"]
    # kill -9 here: nothing else was saved
    second = daemon()
    second.restore()
    published = second.client.outbox.pending_events()
    assert any('"script_failed"' in frame and "s-1" in frame for _, frame in published)
    again = second.brain.on_inbound(script_inbound("forward 0.5", "s-1", "r1u9"), 0.0)
    assert [e.kind for e in again] == ["refused"] and again[0].message == "already executed"
    assert second.brain.pool.active is None
