"""The event loop `marsyard serve` runs on: uvloop, whose servers take every waiting
connection at once.

The libuv that uvloop bundles (1.53 here; since 1.45, libuv/libuv#3696) accepts one
connection a turn of the event loop. On a busy server a turn serves every request that is
ready, so fifty clients that connect at once are let in one a turn: at 50 connections the
last waited 0.7 to 4.6 s in the kernel's accept queue (measured under load), and those first
requests were bench/api.py's p99 of 0.8-1.5 s on every read and wrk's 2 s timeouts; once in,
no connection waited more than two turns. The stdlib's loop accepts every waiting connection
when the socket is ready, but served /healthz 20-35% slower. So: uvloop's transports, and the
stdlib's way of accepting (a few microseconds more a new connection, none a request).
"""

from __future__ import annotations

import asyncio
import errno
import logging
import socket
from collections.abc import Callable, Sequence
from typing import Any

log = logging.getLogger(__name__)

# what asyncio's servers do when accept() fails for want of descriptors or memory: stop
# accepting for a moment (the connection waits in the kernel's queue), then try again
_ACCEPT_RETRY_S = 1.0
_OUT_OF_RESOURCES = (errno.EMFILE, errno.ENFILE, errno.ENOBUFS, errno.ENOMEM)


class EagerAcceptServer(asyncio.AbstractServer):
    """Listening sockets whose every waiting connection is accepted as soon as one is ready,
    each connection then served by the loop's own transport (`connect_accepted_socket`)."""

    def __init__(
        self,
        loop: asyncio.AbstractEventLoop,
        sockets: list[socket.socket],
        protocol_factory: Callable[[], asyncio.BaseProtocol],
        backlog: int,
    ) -> None:
        self._loop = loop
        self._sockets = sockets
        self._protocol_factory = protocol_factory
        self._backlog = backlog
        self._serving = False
        self._closed = loop.create_future()
        self._connecting: set[asyncio.Task[Any]] = set()

    @property
    def sockets(self) -> tuple[socket.socket, ...]:
        return tuple(self._sockets)

    def get_loop(self) -> asyncio.AbstractEventLoop:
        return self._loop

    def is_serving(self) -> bool:
        return self._serving

    async def start_serving(self) -> None:
        if self._serving or self._closed.done():
            return
        self._serving = True
        for sock in self._sockets:
            sock.listen(self._backlog)
            sock.setblocking(False)
            self._loop.add_reader(sock.fileno(), self._accept, sock)

    async def serve_forever(self) -> None:
        await self.start_serving()
        await asyncio.shield(self._closed)

    def close(self) -> None:
        """Stop accepting and close the listening sockets (open connections stay open:
        their server, uvicorn, closes them)."""
        if self._closed.done():
            return
        for sock in self._sockets:
            if self._serving:
                self._loop.remove_reader(sock.fileno())
            sock.close()
        self._serving = False
        self._closed.set_result(None)

    async def wait_closed(self) -> None:
        await asyncio.shield(self._closed)

    def _accept(self, sock: socket.socket) -> None:
        # up to a backlog's worth a wake-up, as asyncio's own servers do: a flood of
        # connections cannot hold the loop for more than that
        for _ in range(self._backlog):
            try:
                conn, _address = sock.accept()
            except (BlockingIOError, InterruptedError):
                return
            except ConnectionAbortedError:  # reset by the client while it waited
                continue
            except OSError as exc:
                if exc.errno not in _OUT_OF_RESOURCES:
                    raise
                log.error("accepting a connection failed (%s); trying again in a moment", exc)
                self._loop.remove_reader(sock.fileno())
                self._loop.call_later(_ACCEPT_RETRY_S, self._resume, sock)
                return
            conn.setblocking(False)
            task = self._loop.create_task(self._connect(conn))
            self._connecting.add(task)
            task.add_done_callback(self._connecting.discard)

    def _resume(self, sock: socket.socket) -> None:
        if self._serving:
            self._loop.add_reader(sock.fileno(), self._accept, sock)

    async def _connect(self, conn: socket.socket) -> None:
        try:
            await self._loop.connect_accepted_socket(self._protocol_factory, conn)
        except OSError as exc:  # the client has gone already: nothing to serve
            log.debug("an accepted connection failed to open: %s", exc)
            conn.close()
        except Exception:  # (its server goes on accepting the others)
            log.exception("an accepted connection could not be served")
            conn.close()


async def _bound_sockets(
    loop: asyncio.AbstractEventLoop,
    host: str | Sequence[str] | None,
    port: int | None,
    family: int,
    flags: int,
    reuse_port: bool | None,
) -> list[socket.socket]:
    """A bound socket for each address of `host` (all interfaces when None or ""), as
    `asyncio`'s `create_server` binds them."""
    hosts: list[str | None]
    if host is None or host == "":
        hosts = [None]
    elif isinstance(host, str):
        hosts = [host]
    else:
        hosts = list(host)
    infos = set()
    for name in hosts:
        infos.update(
            await loop.getaddrinfo(name, port, family=family, type=socket.SOCK_STREAM, flags=flags)
        )
    sockets: list[socket.socket] = []
    try:
        for af, kind, proto, _canonical, address in sorted(infos, key=repr):
            sock = socket.socket(af, kind, proto)
            sockets.append(sock)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            if reuse_port:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
            if af == socket.AF_INET6:  # (one socket a family, as asyncio binds them)
                sock.setsockopt(socket.IPPROTO_IPV6, socket.IPV6_V6ONLY, 1)
            try:
                sock.bind(address)
            except OSError as exc:
                raise OSError(
                    exc.errno, f"error while attempting to bind on address {address!r}: {exc}"
                ) from None
    except BaseException:
        for sock in sockets:
            sock.close()
        raise
    return sockets


try:
    import uvloop
except ImportError:  # pragma: no cover - uvicorn[standard] brings it (but not on Windows)
    uvloop = None  # type: ignore[assignment]

# create_server's arguments an `EagerAcceptServer` handles (any other: uvloop's own server)
_PLAIN = frozenset({"family", "flags", "sock", "backlog", "reuse_address", "reuse_port"})


if uvloop is not None:

    class EagerAcceptLoop(uvloop.Loop):
        """uvloop, whose plain TCP servers are `EagerAcceptServer`s (TLS and Unix sockets
        keep uvloop's own)."""

        async def create_server(  # type: ignore[override]
            self,
            protocol_factory: Callable[[], asyncio.BaseProtocol],
            host: str | Sequence[str] | None = None,
            port: int | None = None,
            *,
            start_serving: bool = True,
            **kwargs: Any,
        ) -> asyncio.AbstractServer:
            sock: socket.socket | None = kwargs.get("sock")
            unix = sock is not None and sock.family == socket.AF_UNIX
            if unix or not _PLAIN.issuperset(k for k, v in kwargs.items() if v is not None):
                return await super().create_server(
                    protocol_factory,
                    host,
                    port,  # type: ignore[arg-type]  # (None is uvloop's default too)
                    start_serving=start_serving,
                    **kwargs,
                )
            if sock is not None:
                sockets = [sock]
            else:
                sockets = await _bound_sockets(
                    self,
                    host,
                    port,
                    kwargs.get("family") or socket.AF_UNSPEC,
                    kwargs.get("flags", socket.AI_PASSIVE),
                    kwargs.get("reuse_port"),
                )
            backlog = kwargs.get("backlog") or 100
            server = EagerAcceptServer(self, sockets, protocol_factory, backlog)
            if start_serving:
                await server.start_serving()
            return server


def new_event_loop() -> asyncio.AbstractEventLoop:
    """The loop uvicorn runs `marsyard serve` on (its `loop` setting names this function)."""
    if uvloop is None:  # pragma: no cover
        return asyncio.new_event_loop()
    return EagerAcceptLoop()


UVICORN_LOOP = f"{__name__}:new_event_loop"
