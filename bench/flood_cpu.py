"""In-process CPU of a flood's frames, class by class: what the server spends on each.

bench/abuse.py measures a legitimate student's round trip while floods run; on a shared
machine its latencies swing with everyone's load. This one counts CPU (`time.process_time`)
in one process, on the path a websocket frame takes once read (`LinkConnection.handle`, the
hub, the group writer and its commits on a real SQLite file), with no socket: the frames a
flooder sends are fed to its connection as its socket would, and each kind is timed apart:

- a viewer's /cmd_vel refused by the person's command limit (parsed, checked, refused);
- a viewer's frame refused by the socket's frame limit (before parsing);
- a frame arriving after its connection was closed for flooding;
- a rover's event refused by the rover's event limit;
- an accepted command, stored (its share of the group commit included);
- a whole ten-socket flood, as bench/abuse.py sends it (the person's eight sockets the server
  lets open, round robin, each filed under its flood keys as the socket's pump files it):
  the frames handled until every one is closed, how many of them were parsed, and the CPU
  of it all (its burst of stored commands and their commits included).

Run: `.venv/bin/python bench/flood_cpu.py [--frames 4000] [--json]`.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import sys
import tempfile
import time
from collections.abc import Awaitable, Callable, Iterator
from pathlib import Path
from typing import Any

import orjson

BENCH = Path(__file__).resolve().parent
sys.path.insert(0, str(BENCH.parent))
sys.path.append(str(BENCH))  # after the project: bench/localization.py is no package

from worlds import bench_settings, seeding  # noqa: E402  (bench/worlds.py)

TWIST = {"linear": {"x": 0.1, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": 0.0}}
COMMAND = orjson.dumps({"op": "publish", "topic": "/cmd_vel", "msg": TWIST}).decode()
EVENT = orjson.dumps(
    {"op": "publish", "topic": "/marsyard/events", "msg": {"kind": "log", "text": "x"}}
).decode()


async def _nothing(_frame: str | bytes) -> None:
    return None


class _Parsed:
    frames = 0


@contextlib.contextmanager
def parses_counted(connection_class: Any) -> Iterator[_Parsed]:
    """Inside it, each frame a `connection_class` parses (its `_handle`) is counted."""
    real_handle = connection_class._handle
    parsed = _Parsed()

    async def counted(self: Any, text: str | bytes) -> None:
        parsed.frames += 1
        await real_handle(self, text)

    connection_class._handle = counted
    try:
        yield parsed
    finally:
        connection_class._handle = real_handle


async def _cpu_per_frame(handle: Callable[[str], Awaitable[None]], frame: str, n: int) -> float:
    """Microseconds of this process's CPU per frame handled."""
    start = time.process_time()
    for _ in range(n):
        await handle(frame)
    return (time.process_time() - start) / n * 1e6


async def main(frames: int) -> dict[str, float]:
    from server.app import create_app
    from server.link.quotas import Quotas
    from server.link.rover import RoverConnection
    from server.link.viewer import ViewerConnection
    from server.runs.service import RunAccess
    from server.runtime import runtime_of

    results: dict[str, float] = {"frames": frames}
    with tempfile.TemporaryDirectory(prefix="marsyard-flood-cpu-") as tmp:
        data_dir = Path(tmp) / "data"
        async with seeding(data_dir, "flood") as seed:
            student, _token = await seed.student("flood-student")
            side = await seed.run("flood", student)
        app = create_app(bench_settings(data_dir))
        async with app.router.lifespan_context(app):
            hub = runtime_of(app).hub
            link = await hub.ensure_run(side["run"])

            def viewer() -> ViewerConnection:
                return ViewerConnection(
                    hub, _nothing, link=link, user_id=student.id, access=RunAccess.driver
                )

            # a whole flood of one person's sockets, until the server has closed them all
            sockets = [viewer() for _ in range(int(hub.settings.link_user_sockets))]
            for conn in sockets:
                conn.file_under_flood_keys()
            handled = 0
            start = time.process_time()
            with parses_counted(ViewerConnection) as parsed:
                while any(conn.kicked is None for conn in sockets) and handled < 10**6:
                    for conn in sockets:
                        await conn.handle(COMMAND)
                        handled += 1
                await hub.writer.stop()
                hub.writer.start()
            results["ten_socket_flood_frames_until_closed"] = handled
            results["ten_socket_flood_frames_parsed"] = parsed.frames
            results["ten_socket_flood_cpu_ms"] = (time.process_time() - start) * 1e3
            for conn in sockets:
                conn.close()
            hub.banned.clear()
            hub.quotas = Quotas(hub.settings, hub.quotas.clock)  # a fresh person's limits

            # accepted: a fresh person's burst, each stored and committed
            accepting = viewer()
            burst = int(hub.settings.link_user_command_burst)
            start = time.process_time()
            for _ in range(burst):
                await accepting.handle(COMMAND)
            await hub.writer.stop()  # commits what is queued: their commits are their cost
            hub.writer.start()
            results["accepted_stored_us"] = (time.process_time() - start) / burst * 1e6
            accepting.close()

            # past the person's limit: parsed, checked, refused (a fresh socket each burst)
            per_socket = int(hub.settings.link_viewer_frame_burst) // 2
            total, spent = 0, 0.0
            while total < frames:
                conn = viewer()
                spent += await _cpu_per_frame(conn.handle, COMMAND, per_socket) * per_socket
                total += per_socket
                conn.close()
            results["refused_by_person_limit_us"] = spent / total

            # past the socket's frame limit: refused before parsing (not yet a flood)
            conn = viewer()
            conn.limit_frames(1e-9, 1.0)
            if conn._refusals is not None:
                conn._refusals.burst = float("inf")  # counted, never closed: only refusals
            results["refused_by_frame_limit_us"] = await _cpu_per_frame(
                conn.handle, COMMAND, frames
            )
            conn.close()

            # after the connection was closed for flooding: what its buffered frames cost
            conn = viewer()
            conn.limit_frames(1e-9, 1.0)
            for _ in range(10):
                await conn.handle(COMMAND)
            assert conn.kicked is not None, "the flood was not noticed"
            results["after_flood_close_us"] = await _cpu_per_frame(conn.handle, COMMAND, frames)
            conn.close()
            hub.banned.clear()

            # a rover's event flood until it is closed, on one socket and reconnecting every
            # RECONNECT_AFTER frames (as bench/abuse.py sends them)
            for name, per_connection in (
                ("rover_flood", 10**6),
                ("reconnecting_rover_flood", RECONNECT_AFTER),
            ):
                figures = await _rover_flood(hub, link.rover_id or 0, per_connection)
                results.update({f"{name}_{key}": value for key, value in figures.items()})
                hub.banned.clear()
                hub.senders = type(hub.senders)()
                hub.quotas = Quotas(hub.settings, hub.quotas.clock)

            # a rover's events past its event limit: parsed, refused
            rover = RoverConnection(hub, _nothing, rover_id=link.rover_id or 0)
            rover.open()
            with contextlib.suppress(Exception):
                for _ in range(int(hub.settings.link_rover_event_burst) + 1):
                    await rover.handle(EVENT)
            results["event_refused_by_rover_limit_us"] = await _cpu_per_frame(
                rover.handle, EVENT, min(frames, int(hub.settings.link_rover_frame_burst) // 2)
            )
            rover.close()
    return results


# frames a reconnecting rover sends on each connection (bench/abuse.py's RECONNECT_AFTER)
RECONNECT_AFTER = 1000


async def _rover_flood(hub: Any, rover_id: int, per_connection: int) -> dict[str, float]:
    """A rover flooding events until it is closed for flooding: a new connection (filed
    under its flood keys, as the socket's pump files it) every `per_connection` frames.
    Frames handled, parsed, events stored, connections, and the CPU of it all (the stored
    events' commits included)."""
    from server.link.rover import RoverConnection

    rows_before = hub.writer.rows
    handled = connections = 0
    start = time.process_time()
    with parses_counted(RoverConnection) as parsed:
        while handled < 10**6:
            conn = RoverConnection(hub, _nothing, rover_id=rover_id)
            conn.flood_keys.append("credential:flood-cpu")
            conn.open()
            conn.file_under_flood_keys()
            connections += 1
            for _ in range(per_connection):
                await conn.handle(EVENT)
                handled += 1
                if conn.kicked is not None and conn.kicked[0] == 1008:
                    break
            conn.close()
            if conn.kicked is not None and conn.kicked[0] == 1008:
                break
        await hub.writer.stop()
        hub.writer.start()
    return {
        "frames_until_closed": handled,
        "frames_parsed": parsed.frames,
        "rows_stored": hub.writer.rows - rows_before,
        "connections": connections,
        "cpu_ms": (time.process_time() - start) * 1e3,
    }


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=4000, help="frames timed of each kind")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    figures = asyncio.run(main(args.frames))
    if args.json:
        print(json.dumps(figures))
    else:
        print(f"in-process CPU per frame ({args.frames} of each kind), microseconds:")
        for name, value in figures.items():
            if name != "frames" and name.endswith("_us"):
                print(f"    {name:<34} {value:8.1f}")
        print(
            "a ten-socket flood until all its sockets are closed:"
            f" {figures['ten_socket_flood_frames_until_closed']:.0f} frames handled,"
            f" {figures['ten_socket_flood_frames_parsed']:.0f} of them parsed,"
            f" {figures['ten_socket_flood_cpu_ms']:.0f} ms of CPU"
        )
        for name in ("rover_flood", "reconnecting_rover_flood"):
            print(
                f"a {name.replace('_', ' ')} until it is closed:"
                f" {figures[f'{name}_frames_until_closed']:.0f} frames handled,"
                f" {figures[f'{name}_frames_parsed']:.0f} of them parsed,"
                f" {figures[f'{name}_rows_stored']:.0f} rows stored,"
                f" {figures[f'{name}_connections']:.0f} connections,"
                f" {figures[f'{name}_cpu_ms']:.0f} ms of CPU"
            )
