"""The real rover daemon (`python -m rover_agent.cli --backend sim`) drives a template's mission
through 1 s delay lines; the objectives are met from what it published (its odometry, the one
pose today's daemon sends; the true pose takes over once the daemon publishes it)."""

from __future__ import annotations

import asyncio
import signal
import subprocess
import sys
import time
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from sqlalchemy import update

from server.app import create_app
from server.core.database import Database
from server.objectives.templates import BY_SLUG
from server.yards.models import Yard
from tests.server.link.conftest import ThreadServer, World, build_world, fresh_settings
from tests.server.objectives.scripted import yard_document

REPO = Path(__file__).resolve().parents[3]


@pytest.fixture
async def world(tmp_path: Path, migrated_template: Path) -> AsyncIterator[World]:
    settings = fresh_settings(tmp_path, migrated_template)
    world = await build_world(settings, uplink_delay_s=1.0, downlink_delay_s=1.0)
    db = Database(settings.resolved_database_url)
    try:
        async with db.transaction() as session:
            await session.execute(update(Yard).values(document=yard_document("mini")))
    finally:
        await db.dispose()
    server = ThreadServer(create_app(settings))
    world.port = await asyncio.to_thread(server.start)
    yield world
    server.stop()


def start_daemon(world: World, tmp_path: Path) -> subprocess.Popen[bytes]:
    token = tmp_path / "rover.token"
    token.write_text(world.rover_token + "\n")
    argv = [sys.executable, "-m", "rover_agent.cli", "--server", world.http, "--rover"]
    argv += ["link-rover", "--token-file", str(token), "--backend", "sim"]
    argv += ["--state-file", str(tmp_path / "rover.state.json")]
    log = (tmp_path / "daemon.log").open("wb")
    return subprocess.Popen(argv, cwd=REPO, stdout=log, stderr=subprocess.STDOUT)


async def wait_for(http: httpx.AsyncClient, world: World, wanted: list[str]) -> dict[str, Any]:
    deadline = time.monotonic() + 60
    while True:
        reply = await http.get(f"/api/runs/{world.run_id}/objectives")
        body: dict[str, Any] = reply.json()
        if [o["status"] for o in body["objectives"]] == wanted or time.monotonic() > deadline:
            return body
        await asyncio.sleep(0.5)


@pytest.mark.slow
async def test_the_daemon_drives_to_the_landmark_and_the_objectives_are_met(
    world: World, tmp_path: Path
) -> None:
    objectives = BY_SLUG["drive-to-landmark"].objectives
    daemon = start_daemon(world, tmp_path)
    try:
        async with httpx.AsyncClient(
            base_url=world.http, headers=world.student.headers, timeout=30
        ) as http:
            patched = await http.patch(
                f"/api/missions/{world.mission_id}",
                json={"objectives": objectives},
                headers=world.teacher.headers,
            )
            assert patched.status_code == 200, patched.text
            sent = await http.post(
                f"/api/runs/{world.run_id}/script", json={"text": "goto 5.0 1.4\nwait 3"}
            )
            assert sent.status_code == 202, sent.text
            body = await wait_for(http, world, ["met", "pending"])
            assert [o["status"] for o in body["objectives"]] == ["met", "pending"], body
            assert body["pose_source"] in ("odom", "truth")
            ended = await http.post(f"/api/runs/{world.run_id}/end")
            assert ended.status_code == 200
            final = await wait_for(http, world, ["met", "met"])
            assert [o["status"] for o in final["objectives"]] == ["met", "met"], final
    finally:
        daemon.send_signal(signal.SIGTERM)
        try:
            daemon.wait(timeout=15)
        except subprocess.TimeoutExpired:
            daemon.kill()
            daemon.wait()
