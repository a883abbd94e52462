"""Watched tasks and saved state: no silent deaths, a localizer that survives a restart."""

from __future__ import annotations

import asyncio
import logging
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from localization.yard import load_yard
from rover_agent.backends import BackendContext, make_backend
from rover_agent.cameras import CameraContext, make_camera
from rover_agent.cli import build_localizer
from rover_agent.config import RoverConfig
from rover_agent.daemon import Daemon
from rover_agent.link import LinkClient, LinkCore
from rover_agent.state import StateStore
from rover_agent.supervise import Supervisor

MINI = load_yard("mini")


async def test_a_failing_task_is_logged_and_restarted(caplog: pytest.LogCaptureFixture) -> None:
    runs = 0

    async def flaky() -> None:
        nonlocal runs
        runs += 1
        if runs < 3:
            raise RuntimeError(f"boom {runs}")

    fatal: list[str] = []
    supervisor = Supervisor(fatal.append, restart_after_s=0.01)
    with caplog.at_level(logging.ERROR):
        supervisor.watch("camera", flaky, restart=True)
        await asyncio.wait_for(asyncio.gather(*supervisor.tasks), 5)
    assert runs == 3 and fatal == []
    failures = [r for r in caplog.records if "task camera failed: restarting" in r.message]
    assert len(failures) == 2 and all(r.exc_info for r in failures)  # with the traceback


async def test_a_vital_task_that_fails_stops_its_owner(caplog: pytest.LogCaptureFixture) -> None:
    async def broken() -> None:
        raise ValueError("control loop bug")

    fatal: list[str] = []
    supervisor = Supervisor(fatal.append)
    supervisor.watch("control", broken, restart=False)
    await asyncio.wait_for(asyncio.gather(*supervisor.tasks), 5)
    assert fatal == ["task control failed"]
    assert any(r.exc_info and "stopping the daemon" in r.message for r in caplog.records)


def make_daemon(store: StateStore) -> Daemon:
    config = RoverConfig.model_validate({"start": [1.0, 1.0, 90.0]})
    backend = make_backend("sim", BackendContext(MINI, config))
    camera = make_camera("sim", CameraContext(MINI, config, backend))
    localizer = build_localizer(config, MINI, camera, backend)

    def client(on_inbound: Any, topics: list[str], on_acked: Any) -> LinkClient:
        return LinkClient("ws://127.0.0.1:9/ws/rover", "t", on_inbound, core=LinkCore(topics))

    return Daemon(config, MINI, backend, camera, localizer, client, store)


def test_the_localizer_and_the_body_are_restored_after_a_restart(tmp_path: Path) -> None:
    store = StateStore(tmp_path / "rover.state.json")
    first = make_daemon(store)
    assert first.localizer is not None and first.camera is not None
    for _ in range(5):  # landmarks seen: the memory and the filter have a state of their own
        first.camera.trigger()
        frame = first._frame_work([], None, keep_state=True)
        first._localizer_state = frame.localizer_state
    assert first.localizer.memory.to_dict() != make_daemon(store).localizer.memory.to_dict()  # type: ignore[union-attr]
    first.save()

    second = make_daemon(store)
    assert second.localizer is not None
    second.restore()
    assert second.localizer.memory.to_dict() == first.localizer.memory.to_dict()
    np.testing.assert_allclose(second.localizer.filter.x, first.localizer.filter.x)
    np.testing.assert_allclose(second.localizer.filter.p, first.localizer.filter.p)
    np.testing.assert_allclose(second.backend.true_pose(), first.backend.true_pose())


def test_an_unreadable_state_file_is_kept_aside_not_lost(tmp_path: Path) -> None:
    path = tmp_path / "rover.state.json"
    path.write_text("{half a file")
    assert StateStore(path).load() is None
    assert (tmp_path / "rover.state.unreadable.json").read_text() == "{half a file"
