"""The team-sim host follows runs by change events: a run started or ended through the API
gets its worker started or stopped at once (the fallback poll is set far beyond the test's
deadline), and the fallback still catches a run ended behind the server's back."""

from __future__ import annotations

import asyncio
import contextlib
import sqlite3
import time
from collections.abc import AsyncIterator, Callable
from typing import Any

import httpx
import pytest

from server.core.settings import Settings
from server.runtime import runtime_of
from server.teamsim_host.host import TeamsimHost
from tests.server.live import live_server
from tests.server.teamsim_host.conftest import make_mission, make_people, team_app

NEVER_S = 3600.0  # a fallback period no test waits for
DEADLINE_S = 15.0


async def until(condition: Callable[[], bool], what: str) -> None:
    deadline = time.monotonic() + DEADLINE_S
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"not within {DEADLINE_S} s: {what}")
        await asyncio.sleep(0.02)


@pytest.fixture
async def served(settings: Settings) -> AsyncIterator[Callable[..., Any]]:
    """`await served(fallback_s)` -> (url, host, people, mission id) of a running server."""
    stack = contextlib.ExitStack()

    async def serve(fallback_s: float) -> tuple[str, TeamsimHost, Any, int]:
        tuned = settings.model_copy(update={"changes_fallback_s": fallback_s})
        people = await make_people(tuned)
        app = team_app(tuned)
        url = await asyncio.to_thread(stack.enter_context, live_server(app))
        mission_id = await make_mission(url, people)
        return url, runtime_of(app).teamsim_host, people, mission_id

    yield serve
    await asyncio.to_thread(stack.close)


async def test_a_run_started_and_ended_through_the_api_reaches_the_host_at_once(
    served: Callable[..., Any],
) -> None:
    url, host, people, mission_id = await served(NEVER_S)
    student = people["student"]
    async with httpx.AsyncClient(base_url=url, headers=student.headers, timeout=15) as http:
        started = await http.post(f"/api/missions/{mission_id}/runs")
        assert started.status_code == 201, started.text
        run_id = started.json()["id"]
        await until(lambda: run_id in host.runs, "the run has its worker")
        ended = await http.post(f"/api/runs/{run_id}/end")
        assert ended.status_code == 200, ended.text
        await until(lambda: run_id not in host.runs, "the run's worker is gone")


async def test_the_fallback_catches_a_run_ended_behind_the_servers_back(
    served: Callable[..., Any], settings: Settings
) -> None:
    url, host, people, mission_id = await served(0.5)
    async with httpx.AsyncClient(
        base_url=url, headers=people["student"].headers, timeout=15
    ) as http:
        started = await http.post(f"/api/missions/{mission_id}/runs")
        assert started.status_code == 201, started.text
        run_id = started.json()["id"]
    await until(lambda: run_id in host.runs, "the run has its worker")
    # as the command line or another process would: no event reaches this server
    with sqlite3.connect(settings.data_dir / "marsyard.db") as elsewhere:
        elsewhere.execute("UPDATE runs SET status = 'ended' WHERE id = ?", (run_id,))
    await until(lambda: run_id not in host.runs, "the run's worker is gone")
