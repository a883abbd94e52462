"""A server carries runs without end: the hub drops an ended run once nothing of it is in
flight and no viewer is attached, and reads it again from the table when it is asked for
later (a viewer opens an ended run's page). What the rover sent before the end still
arrives: an event waiting for a viewer keeps its run held until it is delivered."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import httpx
import pytest

from server.link import hub as hub_module
from server.link.hub import Hub
from server.link.topics import LINK_TOPIC
from server.runs.models import RunStatus
from tests.server.link.conftest import Peer, World
from tests.server.link.test_hub_changes import NEVER_S, hub_of, status_of
from tests.waiting import eventually

EVENT = {"kind": "step_done"}
TWIST = {"linear": {"x": 0.1, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": 0.0}}
STARTS = 30


def held(hub: Hub) -> dict[str, set[int]]:
    """The runs of which the hub holds anything (read from the test's thread: copies)."""
    return {
        "runs": set(hub.runs),
        "lines": {run_id for run_id, _direction in list(hub.scheduler.lines)},
        "events": set(hub._down_events),
        "command rates": set(hub.quotas._run_rate),
    }


@pytest.fixture(autouse=True)
def prompt_pruning(monkeypatch: pytest.MonkeyPatch) -> None:
    # looked for more often than a server does, so that the test waits less
    monkeypatch.setattr(hub_module, "PRUNE_EVERY_S", 0.1)
    monkeypatch.setattr(hub_module, "LINGER_S", 1.0)


async def test_ended_runs_are_dropped_once_nothing_is_in_flight_and_read_again_later(
    world_factory: Callable[..., Any],
) -> None:
    world: World = await world_factory(
        {"changes_fallback_s": NEVER_S}, uplink_delay_s=0.0, downlink_delay_s=0.2
    )
    hub = hub_of(world)
    headers = world.student.headers
    rover = await Peer.connect(world.rover_url())
    async with httpx.AsyncClient(base_url=world.http, timeout=15) as http:
        # an event down the first run, arrived on Earth, waiting for a viewer; then the run ends
        await rover.send({"op": "publish", "topic": "/marsyard/events", "msg": EVENT})

        def event_waits() -> bool:
            waiting = [item for queue in list(hub.scheduler.waiting.values()) for item in queue]
            return any(item.run_id == world.run_id for item in waiting)

        await eventually(event_waits, what="the event waits for a viewer")
        ended = await http.post(f"/api/runs/{world.run_id}/end", headers=headers)
        assert ended.status_code == 200, ended.text

        # many runs started and ended, with a script each (expired at the end), one left on
        ended_ids = []
        for n in range(STARTS + 1):
            started = await http.post(f"/api/missions/{world.mission_id}/runs", headers=headers)
            assert started.status_code == 201, started.text
            run_id = started.json()["id"]
            sent = await http.post(
                f"/api/runs/{run_id}/script", json={"text": "face 10"}, headers=headers
            )
            assert sent.status_code == 202, sent.text
            if n < STARTS:
                ended = await http.post(f"/api/runs/{run_id}/end", headers=headers)
                assert ended.status_code == 200, ended.text
                ended_ids.append(run_id)
        active_id = run_id

        # held: the active run, and the ended one whose event is still on its way
        expected = {world.run_id, active_id}

        def only_expected() -> bool:
            now = held(hub)
            return (
                now["runs"] == expected
                and now["lines"] <= expected
                and now["events"] <= expected
                and now["command rates"] <= expected
            )

        await eventually(
            only_expected, what="only the active run and the one with an event in flight are held"
        )
        assert set(hub.active) == {active_id}

        # a viewer opens the ended run: the event arrives; gone from memory once they leave
        viewer = await Peer.connect(world.run_url(world.student))
        await viewer.send({"op": "subscribe", "topic": "/marsyard/events"})
        got = await viewer.recv_until(lambda f: f.get("topic") == "/marsyard/events")
        assert got["msg"] == EVENT
        await viewer.close()
        await eventually(
            lambda: world.run_id not in held(hub)["runs"] | held(hub)["lines"],
            what="the first run is dropped once its event arrived and its viewer left",
        )

        # a run dropped long ago is read again from the table when a viewer opens it
        dropped = ended_ids[0]
        viewer = await Peer.connect(world.run_url(world.student, dropped))
        await viewer.send({"op": "subscribe", "topic": LINK_TOPIC})
        state = await viewer.recv_until(lambda f: f.get("topic") == LINK_TOPIC)
        assert state["msg"]["downlink"]["delay_s"] == pytest.approx(0.2)
        assert status_of(hub, dropped) is RunStatus.ended
        await viewer.send({"op": "set_level", "level": "error"})
        await viewer.send({"op": "publish", "id": "late", "topic": "/cmd_vel", "msg": TWIST})
        refused = await viewer.recv_until(lambda f: f.get("id") == "late")
        assert "the run is ended" in refused["msg"]
        await viewer.close()
        await eventually(
            lambda: held(hub)["runs"] == {active_id},
            what="the ended run is dropped again once its viewer left",
        )
    await rover.close()
