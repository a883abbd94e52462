"""A socket's frames are handled one at a time with the event loop's other work between them:
a burst already buffered on one socket (a flood, ten sockets of it) does not hold back the
frames of everyone else until it has all been handled."""

from __future__ import annotations

import asyncio
from collections.abc import Callable

from server.link import protocol as p
from server.link.connection import LinkConnection
from server.link.hub import Hub

FRAME = '{"op": "publish", "topic": "/cmd_vel", "msg": {}}'


class Recording(LinkConnection):
    """A connection that only notes, by name, which connection each frame it took was on."""

    def __init__(self, hub: Hub, handled: list[str], name: str) -> None:
        super().__init__(hub, self._discard, 64 * 1024)
        self.handled = handled
        self.name = name

    @staticmethod
    async def _discard(_frame: str | bytes) -> None:
        return None

    async def dispatch(self, op: p.Op) -> None:
        self.handled.append(self.name)


async def test_a_burst_on_one_socket_lets_another_sockets_frame_in_between(
    make_hub: Callable[..., Hub],
) -> None:
    hub = make_hub()
    handled: list[str] = []
    flood, student = Recording(hub, handled, "flood"), Recording(hub, handled, "student")

    async def burst() -> None:  # frames that were all buffered at once
        for _ in range(50):
            await flood.handle(FRAME)

    try:
        await asyncio.gather(burst(), student.handle(FRAME))
    finally:
        flood.close()
        student.close()
    assert handled.count("flood") == 50
    assert handled.index("student") <= 2, "the student's frame waited for the whole burst"


async def test_ten_sockets_of_one_person_get_the_turns_of_one(
    make_hub: Callable[..., Hub],
) -> None:
    hub = make_hub()
    handled: list[str] = []

    def person_s(name: str, person: int) -> Recording:
        connection = Recording(hub, handled, name)
        connection.limit_frames(10_000, 10_000)  # no frame refused: only the turns count
        connection.flood_keys.append(f"user:{person}")
        connection.file_under_flood_keys()
        return connection

    flooders = [person_s("flood", person=1) for _ in range(10)]
    student = person_s("student", person=2)

    async def burst(conn: LinkConnection, frames: int) -> None:  # all buffered at once
        for _ in range(frames):
            await conn.handle(FRAME)

    try:
        await asyncio.gather(*(burst(conn, 20) for conn in flooders), burst(student, 20))
    finally:
        for conn in [*flooders, student]:
            conn.close()
    assert handled.count("flood") == 200
    before_the_students_last = handled[: len(handled) - handled[::-1].index("student")]
    # one of the person's frames a turn or two, as the student's one: not ten a turn
    assert before_the_students_last.count("flood") <= 2 * 20 + 2
