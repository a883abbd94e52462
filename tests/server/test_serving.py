"""The loop `marsyard serve` runs on lets a crowd of connections in at once, and serves them."""

from __future__ import annotations

import asyncio
import socket
import struct
import sys
import time

import pytest
import uvicorn

from server.core.serving import UVICORN_LOOP, EagerAcceptServer, new_event_loop
from tests.waiting import eventually

CROWD = 50


def _waiting_to_be_accepted(listening: socket.socket) -> int:
    """How many connections the kernel holds for `listening` (Linux: a listening socket's
    `tcpi_unacked`, its accept queue)."""
    info = listening.getsockopt(socket.IPPROTO_TCP, socket.TCP_INFO, 104)
    return int(struct.unpack_from("I", info, 24)[0])


def _until_all_queued(listening: socket.socket, count: int) -> None:
    """Blocks (the loop does not turn meanwhile) until `count` connections wait to be
    accepted: loopback queues them at once, a loaded machine may take a moment."""
    deadline = time.monotonic() + 30
    while _waiting_to_be_accepted(listening) < count:
        assert time.monotonic() < deadline, "the kernel never queued the connections"
        time.sleep(0.01)


class _Counted(asyncio.Protocol):
    """Notes the loop turn its connection was made on."""

    def __init__(self, made: list[int], turn: list[int]) -> None:
        self.made, self.turn = made, turn

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.made.append(self.turn[0])


@pytest.mark.skipif(sys.platform != "linux", reason="reads the accept queue as Linux shows it")
def test_a_crowd_waiting_to_connect_is_let_in_within_a_few_turns() -> None:
    """Fifty connections waiting in the kernel's queue are all accepted when the listening
    socket is next ready, not one a turn of the loop (libuv's way: on a busy server a turn
    serves every ready request, and the fiftieth client waited fifty of them)."""
    loop = new_event_loop()
    turn = [0]
    made: list[int] = []

    def tick() -> None:  # counts the loop's turns
        turn[0] += 1
        loop.call_soon(tick)

    async def crowd() -> int:
        server = await loop.create_server(lambda: _Counted(made, turn), "127.0.0.1", 0)
        assert isinstance(server, EagerAcceptServer)
        port = server.sockets[0].getsockname()[1]
        clients = [socket.create_connection(("127.0.0.1", port)) for _ in range(CROWD)]
        _until_all_queued(server.sockets[0], CROWD)
        first_turn = turn[0]
        try:
            await eventually(lambda: len(made) == CROWD, what=f"{CROWD} connections made")
        finally:
            for client in clients:
                client.close()
            server.close()
            await server.wait_closed()
        return max(made) - first_turn

    loop.call_soon(tick)
    try:
        turns = loop.run_until_complete(crowd())
    finally:
        loop.close()
    assert turns <= 5, f"{CROWD} waiting connections took {turns} turns of the loop"


async def _app(scope: dict, receive: object, send: object) -> None:
    assert scope["type"] == "http"
    headers = [(b"content-length", b"2")]
    await send({"type": "http.response.start", "status": 200, "headers": headers})  # type: ignore[operator]
    await send({"type": "http.response.body", "body": b"ok"})  # type: ignore[operator]


async def _get(port: int) -> bytes:
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    writer.write(b"GET / HTTP/1.1\r\nHost: test\r\nConnection: close\r\n\r\n")
    answer = await reader.read()
    writer.close()
    return answer


def test_uvicorn_serves_on_the_loop_and_stops() -> None:
    """uvicorn, as `marsyard serve` configures it, binds, answers every one of a crowd of
    connections, and shuts down (its server closed, the port released)."""
    config = uvicorn.Config(_app, host="127.0.0.1", port=0, loop=UVICORN_LOOP, lifespan="off")
    server = uvicorn.Server(config)

    async def serve_a_crowd() -> list[bytes]:
        serving = asyncio.create_task(server.serve())
        await eventually(lambda: server.started or serving.done(), what="uvicorn started")
        assert not serving.done(), serving
        port = server.servers[0].sockets[0].getsockname()[1]
        answers = await asyncio.gather(*(_get(port) for _ in range(CROWD)))
        server.should_exit = True
        await serving
        with socket.socket() as again:  # released: another server may bind it
            again.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            again.bind(("127.0.0.1", port))
        return answers

    factory = config.get_loop_factory()
    assert factory is new_event_loop
    with asyncio.Runner(loop_factory=factory) as runner:
        answers = runner.run(serve_a_crowd())
    assert len(answers) == CROWD
    assert all(a.startswith(b"HTTP/1.1 200 ") and a.endswith(b"ok") for a in answers)


def test_serve_logs_each_request_unless_told_not_to() -> None:
    from server.cli import build_parser

    assert build_parser().parse_args(["serve"]).access_log is True
    assert build_parser().parse_args(["serve", "--no-access-log"]).access_log is False
