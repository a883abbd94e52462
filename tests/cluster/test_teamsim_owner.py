"""A team-simulation run on two servers sharing one PostgreSQL and one Redis: its simulation
(the run's virtual rover, which writes straight onto the run's lines) runs on the process that
owns those lines, and only there; a viewer on the other process sees it through the bus; when
the owner stops, the other takes the lines over and the simulation with them."""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import Any

import httpx
import pytest
from fastapi import FastAPI

from server.runtime import runtime_of
from tests.server.live import live_server
from tests.server.teamsim_host.conftest import (
    Peer,
    is_state,
    make_mission,
    make_people,
    team_app,
)
from tests.waiting import eventually


def _runs_it(app: FastAPI, run_id: int) -> bool:
    runtime = runtime_of(app)
    return runtime.hub.owns(run_id) and run_id in runtime.teamsim_host.runs


@pytest.mark.slow
async def test_a_team_simulation_runs_where_its_lines_are_and_moves_with_them(
    process_settings: Callable[[str], Any],
) -> None:
    settings = process_settings

    people = await make_people(settings("people"))
    apps = [team_app(settings("first")), team_app(settings("second"))]
    servings = [live_server(app) for app in apps]
    urls: list[str] = []
    stopped: set[int] = set()
    try:
        for serving in servings:
            urls.append(await asyncio.to_thread(serving.__enter__))
        mission_id = await make_mission(urls[0], people)
        async with httpx.AsyncClient(
            base_url=urls[0], headers=people["student"].headers, timeout=60
        ) as http:
            started = await http.post(f"/api/missions/{mission_id}/runs")
        assert started.status_code == 201, started.text
        run_id = int(started.json()["id"])

        await eventually(
            lambda: any(_runs_it(app, run_id) for app in apps),
            within_s=60,
            what="one process runs the simulation of the run whose lines it owns",
        )
        owner = next(n for n, app in enumerate(apps) if _runs_it(app, run_id))
        other = 1 - owner
        assert run_id not in runtime_of(apps[other]).teamsim_host.runs, (
            "the process that does not own the run's lines runs a simulation of it too"
        )

        ws = urls[other].replace("http://", "ws://")
        viewer = await Peer.connect(f"{ws}/ws/runs/{run_id}?token={people['student'].token}")
        try:
            await viewer.subscribe("/teamsim/state")
            await viewer.until(is_state, within_s=60)  # through the bus from the owner
        finally:
            await viewer.close()

        # the owner goes away: the other takes the lines over, and the simulation with them
        await asyncio.to_thread(servings[owner].__exit__, None, None, None)
        stopped.add(owner)
        await eventually(
            lambda: _runs_it(apps[other], run_id),
            within_s=60,
            what="the surviving process took the run's lines and its simulation over",
        )
        viewer = await Peer.connect(f"{ws}/ws/runs/{run_id}?token={people['student'].token}")
        try:
            await viewer.subscribe("/teamsim/state")
            await viewer.until(is_state, within_s=60)
        finally:
            await viewer.close()
    finally:
        for index, serving in enumerate(servings[: len(urls)]):
            if index not in stopped:
                await asyncio.to_thread(serving.__exit__, None, None, None)
