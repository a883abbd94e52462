"""LinkState (`/marsyard/link`) for a viewer on a process that does not own the run's lines:
two servers on one PostgreSQL and one Redis. The viewer's first frame already gives the run's
delays (not zeros), and the owner's frame with what is in flight follows at once, without
waiting for the link to change."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from tests.server.link.conftest import Peer
from tests.waiting import eventually

UPLINK_S = 60.0  # the command stays in flight for the whole test
DOWNLINK_S = 3.0
TWIST = {"linear": {"x": 0.2, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": 0.0}}


def _is_link(frame: dict[str, Any]) -> bool:
    return frame.get("op") == "publish" and frame.get("topic") == "/marsyard/link"


async def test_a_viewer_elsewhere_gets_the_runs_delays_first_and_what_is_in_flight(
    two_processes: Callable[..., Any],
) -> None:
    async with two_processes(uplink_delay_s=UPLINK_S, downlink_delay_s=DOWNLINK_S) as (
        world,
        ports,
        hubs,
    ):

        def owner() -> int | None:
            owning = [n for n, hub in enumerate(hubs) if hub.owns(world.run_id)]
            return owning[0] if owning else None

        owning = await eventually(
            lambda: owner() is not None and owner() + 1,  # type: ignore[operator]
            within_s=30,
            what="a process owns the run's lines",
        )
        own, other = owning - 1, 2 - owning

        def url(index: int) -> str:
            return (
                f"ws://127.0.0.1:{ports[index]}/ws/runs/{world.run_id}?token={world.student.token}"
            )

        student = await Peer.connect(url(own))
        viewer = None
        try:
            await student.send({"op": "publish", "id": "c1", "topic": "/cmd_vel", "msg": TWIST})
            await eventually(
                lambda: list(hubs[own].scheduler.in_flight(world.run_id)),
                within_s=30,
                what="the command is on the owner's uplink",
            )
            viewer = await Peer.connect(url(other))
            await viewer.send({"op": "subscribe", "topic": "/marsyard/link"})
            first = (await viewer.recv_until(_is_link))["msg"]
            assert first["uplink"]["delay_s"] == UPLINK_S
            assert first["downlink"]["delay_s"] == DOWNLINK_S
            listed = await viewer.recv_until(lambda f: _is_link(f) and bool(f["msg"]["in_flight"]))
            assert [each["topic"] for each in listed["msg"]["in_flight"]] == ["/cmd_vel"]
        finally:
            await student.close()
            if viewer is not None:
                await viewer.close()
