"""roslibpy, unchanged, as the rover and as the student, through a run with 2 s each way."""

from __future__ import annotations

import asyncio

import pytest

from tests.server.link.conftest import World
from tests.server.link.roslibpy_drive import assert_through_the_delay, drive

# runs on PostgreSQL and the Redis bus too: `pytest --backend=postgres-redis`
pytestmark = pytest.mark.backends

DELAY_S = 2.0


async def test_roslibpy_rover_and_student_through_the_delay(world: World) -> None:
    seen = await asyncio.to_thread(
        drive, world.ws("/ws/rover"), world.rover_token, world.run_url(world.student)
    )
    assert_through_the_delay(seen, DELAY_S)
