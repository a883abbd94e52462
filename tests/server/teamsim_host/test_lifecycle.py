"""The worker's life follows the run's: started with it, restarted if it dies, killed at its end."""

from __future__ import annotations

import asyncio
import os
import signal
import time
from dataclasses import replace

import psutil

from server.core.settings import Settings
from server.runtime import runtime_of
from tests.server.live import live_server
from tests.server.teamsim_host.conftest import (
    TEST_HOST,
    Peer,
    TeamWorld,
    is_event,
    is_state,
    team_app,
)


def workers() -> list[psutil.Process]:
    """This test process's own teamsim workers still alive (not those of servers it runs
    as subprocesses)."""
    alive = []
    for child in psutil.Process().children(recursive=False):
        try:
            if "teamsim.worker" in " ".join(child.cmdline()) and child.status() != "zombie":
                alive.append(child)
        except psutil.NoSuchProcess:
            continue
    return alive


def gone(pid: int) -> bool:
    try:
        return psutil.Process(pid).status() == psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return True


async def wait_for(condition: object, within_s: float = 60.0) -> None:
    assert callable(condition)
    deadline = time.monotonic() + within_s
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        await asyncio.sleep(0.05)


async def test_a_crashed_worker_is_restarted_and_ending_the_run_kills_it(team: TeamWorld) -> None:
    viewer = await Peer.connect(team.ws(team.student))
    await viewer.subscribe("/teamsim/state", "/marsyard/events")
    await viewer.until(is_state)
    run = team.host.runs[team.run_id]
    first = run.pids[0]
    assert [p.pid for p in workers()] == [first]

    os.kill(first, signal.SIGKILL)
    _, failed = await viewer.until(is_event("simulation_failed"))
    assert "ended (-9)" in failed["msg"]["message"]
    _, restarted = await viewer.until(is_event("simulation_restarted"))
    assert "seed 3" in restarted["msg"]["message"]
    # the new worker runs the same mission again from the start, and streams
    _, state = await viewer.until(is_state)
    assert state["msg"]["restarts"] == 1 and state["msg"]["seed"] == 3
    assert len(run.pids) == 2 and gone(first)
    await wait_for(lambda: [p.pid for p in workers()] == [run.pids[1]])

    async with team.http(team.student) as http:
        ended = await http.post(f"/api/runs/{team.run_id}/end")
        assert ended.status_code == 200, ended.text
    # a dying worker's cmdline empties before it is reaped, so wait on its pid, not the list
    last = run.pids[1]
    await wait_for(lambda: team.run_id not in team.host.runs and gone(last) and not workers())
    await viewer.close()


async def test_bad_mission_params_say_which_and_start_nothing(team_world_factory: object) -> None:
    assert callable(team_world_factory)
    world: TeamWorld = await team_world_factory(params={"case": 1, "seed": -4})
    async with world.http(world.student) as http:
        started = await http.post(f"/api/missions/{world.mission_id}/runs")
        assert started.status_code == 201, started.text
        world.run_id = started.json()["id"]
    viewer = await Peer.connect(world.ws(world.student))
    await viewer.subscribe("/marsyard/events")
    _, failed = await viewer.until(is_event("simulation_failed"))
    assert "params.seed: expected a whole number >= 0, got -4" in failed["msg"]["message"]
    assert world.host.runs[world.run_id].pids == [] and not workers()
    await viewer.publish("c1", "/teamsim/command", {"kind": "recall"})
    _, refused = await viewer.until(is_event("refused"))
    assert "the mission is over (not started: params.seed" in refused["msg"]["message"]
    await viewer.close()


async def test_a_server_restarted_with_the_run_active_simulates_it_again(
    team: TeamWorld, settings: Settings
) -> None:
    viewer = await Peer.connect(team.ws(team.student))
    await viewer.subscribe("/teamsim/state")
    await viewer.until(is_state)
    await viewer.close()
    await asyncio.to_thread(team.extra["serving"].__exit__, None, None, None)
    assert not workers()  # the server's stop ended its worker

    app = team_app(settings)
    with live_server(app) as url:
        again = TeamWorld(url, app, team.teacher, team.student, team.observer, team.mission_id)
        again.run_id = team.run_id
        viewer = await Peer.connect(again.ws(team.student))
        await viewer.subscribe("/teamsim/state")
        _, state = await viewer.until(is_state)
        assert state["msg"]["run_id"] == team.run_id and len(workers()) == 1
        await viewer.close()


async def test_a_hung_worker_is_killed_and_restarted(team_world_factory: object) -> None:
    assert callable(team_world_factory)
    world: TeamWorld = await team_world_factory()
    runtime_of(world.app).teamsim_host.config = replace(TEST_HOST, silent_s=2.0)
    async with world.http(world.student) as http:
        started = await http.post(f"/api/missions/{world.mission_id}/runs")
        world.run_id = started.json()["id"]
    viewer = await Peer.connect(world.ws(world.student))
    await viewer.subscribe("/teamsim/state", "/marsyard/events")
    await viewer.until(is_state)
    run = world.host.runs[world.run_id]
    first = run.pids[0]
    os.kill(first, signal.SIGSTOP)  # alive, but silent
    _, failed = await viewer.until(is_event("simulation_failed"))
    assert "the simulation process ended" in failed["msg"]["message"]
    await viewer.until(is_event("simulation_restarted"))
    assert gone(first) and len(run.pids) == 2
    _, state = await viewer.until(is_state)
    assert state["msg"]["restarts"] == 1
    await viewer.close()


async def test_a_case_the_simulation_does_not_know_is_named_and_not_retried(
    team_world_factory: object,
) -> None:
    assert callable(team_world_factory)
    world: TeamWorld = await team_world_factory(params={"case": 9, "seed": 1})
    async with world.http(world.student) as http:
        started = await http.post(f"/api/missions/{world.mission_id}/runs")
        world.run_id = started.json()["id"]
    viewer = await Peer.connect(world.ws(world.student))
    await viewer.subscribe("/marsyard/events")
    _, said = await viewer.until(is_event("simulation_failed"))
    assert "cases.9: unknown case (known: 1, 2, 3)" in said["msg"]["message"]
    _, ended = await viewer.until(is_event("simulation_failed"))
    assert "the simulation process ended (2)" in ended["msg"]["message"]
    await asyncio.sleep(1.0)  # several restart back-offs of the test's host
    assert len(world.host.runs[world.run_id].pids) == 1 and not workers()
    await viewer.close()
