"""Three `marsyard serve` on one PostgreSQL and one Redis: a roslibpy rover on process 1 and
a roslibpy student on process 3 drive one run through its 2 s delay, both ways: a command up,
odometry down, and a service call up with its answer down."""

from __future__ import annotations

import asyncio

import pytest

from tests.cluster.conftest import Cluster
from tests.server.link.roslibpy_drive import assert_through_the_delay, drive

DELAY_S = 2.0


@pytest.mark.slow
async def test_rover_on_one_process_student_on_another(cluster: Cluster) -> None:
    world = cluster.world
    first, third = cluster.processes[0], cluster.processes[2]
    seen = await asyncio.to_thread(
        drive,
        first.ws("/ws/rover"),
        world.rover_token,
        third.ws(f"/ws/runs/{world.run_id}?token={world.student.token}"),
    )
    assert_through_the_delay(seen, DELAY_S)
