"""Cluster benchmark: three `marsyard serve` on one PostgreSQL and one Redis.

Starts its own PostgreSQL (initdb in a temporary folder) and Debian's `redis-server`, each on a
free loopback port, and three `marsyard serve` processes on them (the README's recipe), then:

1. relay throughput, rover to viewer, through the run's delay line (zero delay): both on
   the process that owns the run's lines (one process), beside the rover on the owner and the
   viewer on another (across two processes), and both on processes that do not own the run
   (the rover's frames are forwarded to the owner, and its output crosses again);
   frames a second the viewer receives while the rover publishes `--rate` a second;
2. take-over time after `kill -9` of the owning process: until another process holds the
   run's lease, and until a command sent at the kill reaches the rover (target <= 5 s);
3. idle viewers held by the three processes: `--viewers` per process (target 3 x 1,000),
   opened in a ramp (`--ramp` at once, each batch waited for), each subscribed, then one frame
   reaches every one of them; the RSS of each process, and its growth per viewer held.

File descriptors: this process holds every viewer's socket and each server one per viewer,
so the soft RLIMIT_NOFILE is raised towards the hard limit where it is lower than needed (the
servers inherit it); what it was and what it is now is printed.

The rover's frame-rate limit and the per-user and per-run socket limits are raised for the
benchmark (one test rover and one test user play what many would); nothing else differs from
the path users take.

Run: `.venv/bin/python bench/cluster.py [--seconds 5] [--viewers 1000] [--json]`.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import orjson
import psutil
import websockets

BENCH = Path(__file__).resolve().parent
sys.path.insert(0, str(BENCH.parent))

from server.link.lease import LEASE_NAMESPACE  # noqa: E402
from tests.backends import running_redis  # noqa: E402
from tests.server.live import free_port  # noqa: E402
from tests.server.postgres.conftest import (  # noqa: E402
    _as_postgres_user,
    _postgres_bin,
    running_postgres,
)

TWIST = {"linear": {"x": 0.1, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": 0.0}}
LIMITS = {
    "MARSYARD_LINK_ROVER_FRAMES_PER_S": "1000000",
    "MARSYARD_LINK_ROVER_FRAME_BURST": "1000000",
    "MARSYARD_LINK_USER_SOCKETS": "100000",
    "MARSYARD_LINK_RUN_SOCKETS": "100000",
    "MARSYARD_LINK_COMMANDS_PER_S": "10000",
    "MARSYARD_LINK_COMMAND_BURST": "10000",
}


# --- the backplanes -----------------------------------------------------------------------


@contextlib.contextmanager
def postgres() -> Iterator[str]:
    """The tests' private PostgreSQL cluster, with room for three servers' pools."""
    bindir = _postgres_bin()
    if bindir is None:
        raise SystemExit("bench/cluster.py needs PostgreSQL's server binaries (initdb)")
    with running_postgres(bindir, _as_postgres_user(), ["max_connections=200"]) as url:
        yield url


@contextlib.contextmanager
def redis_server() -> Iterator[str]:
    """The tests' redis-server on a free port."""
    binary = shutil.which("redis-server")
    if binary is None:
        raise SystemExit("bench/cluster.py needs redis-server (apt-get install redis-server)")
    with running_redis(binary) as url:
        yield url


# --- the cluster --------------------------------------------------------------------------


class Serve:
    def __init__(self, env: dict[str, str], log: Path) -> None:
        self.port = free_port()
        with log.open("wb") as out:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "server.cli", "serve", "--port", str(self.port)],
                env=env,
                stdout=out,
                stderr=subprocess.STDOUT,
            )
        self.log = log

    def ws(self, path: str) -> str:
        return f"ws://127.0.0.1:{self.port}{path}"

    def wait(self) -> None:
        deadline = time.monotonic() + 300
        while True:
            if self.proc.poll() is not None:
                raise SystemExit(f"marsyard serve exited:\n{self.log.read_text()[-3000:]}")
            with contextlib.suppress(httpx.TransportError):
                if httpx.get(f"http://127.0.0.1:{self.port}/healthz").status_code == 200:
                    return
            if time.monotonic() > deadline:
                raise SystemExit("marsyard serve did not come up in 300 s")
            time.sleep(0.2)

    def cpu_s(self) -> float:
        """CPU seconds (user and system) the process has used so far."""
        times = psutil.Process(self.proc.pid).cpu_times()
        return float(times.user + times.system)

    def rss_mb(self) -> float:
        return float(psutil.Process(self.proc.pid).memory_info().rss) / 1e6

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


def owner_pid(database_url: str, run_id: int) -> int | None:
    import psycopg
    from sqlalchemy.engine import make_url

    dsn = make_url(database_url).set(drivername="postgresql").render_as_string(False)
    with psycopg.connect(dsn, autocommit=True) as conn:
        row = conn.execute(
            "SELECT a.application_name FROM pg_locks l JOIN pg_stat_activity a USING (pid)"
            " WHERE l.locktype = 'advisory' AND l.granted AND l.classid = %s AND l.objid = %s",
            (LEASE_NAMESPACE, run_id),
        ).fetchone()
    if row is None or not str(row[0]).startswith("marsyard-lease pid="):
        return None
    return int(str(row[0]).split("=", 1)[1])


async def wait_owner(database_url: str, run_id: int, not_pid: int | None = None) -> int:
    while True:
        pid = await asyncio.to_thread(owner_pid, database_url, run_id)
        if pid is not None and pid != not_pid:
            return pid
        await asyncio.sleep(0.05)


async def connect(url: str, **kwargs: Any) -> websockets.ClientConnection:
    return await websockets.connect(
        url, compression=None, open_timeout=120, max_size=None, **kwargs
    )


async def connect_idle(url: str) -> websockets.ClientConnection:
    """An idle viewer: the server pings it (and closes it if it does not answer); it does not
    ping the server itself, so that thousands of them on one loaded client do not time
    out their own pings."""
    return await connect(url, ping_interval=None)


# --- measurements -------------------------------------------------------------------------


async def relay(
    rover_url: str, viewer_url: str, token: str, seconds: float, rate: float
) -> tuple[float, int]:
    """Frames a second the viewer receives while the rover publishes /odom at `rate`/s
    (flat out, the server spends itself reading the rover and thins the viewer's stream),
    and how many it received."""
    rover = await connect(rover_url, additional_headers={"Authorization": f"Bearer {token}"})
    viewer = await connect(viewer_url)
    await viewer.send('{"op": "subscribe", "topic": "/odom"}')
    received = 0
    first: list[float] = []

    async def count() -> None:
        nonlocal received
        async for _frame in viewer:
            if not first:
                first.append(time.perf_counter())
            received += 1

    counting = asyncio.create_task(count())
    odom = orjson.dumps({"op": "publish", "topic": "/odom", "msg": {"x": 1.0}}).decode()
    try:
        # a warm-up until the viewer hears the stream (its subscription crossed the bus)
        while not first:
            await rover.send(odom)
            await asyncio.sleep(0.01)
        received = 0
        started = time.perf_counter()
        for n in range(int(rate * seconds)):
            ahead = started + n / rate - time.perf_counter()
            if ahead > 0:
                await asyncio.sleep(ahead)
            await rover.send(odom)
        await asyncio.sleep(1.0)  # what is still on the line and the bus arrives
        return received / (time.perf_counter() - started - 1.0), received
    finally:
        counting.cancel()
        await rover.close()
        await viewer.close()


def raise_fd_limit(needed: int) -> tuple[int, int]:
    """The soft RLIMIT_NOFILE raised to `needed` (at most the hard limit): (before, after)."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    target = needed if hard == resource.RLIM_INFINITY else min(needed, hard)
    if soft != resource.RLIM_INFINITY and soft < target:
        resource.setrlimit(resource.RLIMIT_NOFILE, (target, hard))
    return soft, resource.getrlimit(resource.RLIMIT_NOFILE)[0]


async def idle_viewers(
    processes: list[Serve],
    viewer_path: str,
    rover_url: str,
    token: str,
    per_process: int,
    ramp: int,
) -> tuple[int, int, list[float]]:
    """(viewers held, viewers that got one frame, RSS growth per viewer [KiB] per process)."""
    sockets: list[websockets.ClientConnection] = []
    got = 0

    async def viewer(url: str) -> websockets.ClientConnection | None:
        for attempt in range(5):  # a refused handshake (a busy database) is tried again
            try:
                return await connect_idle(url)
            except (OSError, websockets.InvalidStatus, TimeoutError) as exc:
                print(f"viewer connect failed ({exc}); attempt {attempt + 1}", file=sys.stderr)
                await asyncio.sleep(1.0)
        return None

    before = [p.rss_mb() for p in processes]
    try:
        for process in processes:
            for start in range(0, per_process, ramp):
                batch = [
                    viewer(process.ws(viewer_path)) for _ in range(min(ramp, per_process - start))
                ]
                sockets.extend(s for s in await asyncio.gather(*batch) if s is not None)
            print(f"  {len(sockets)} viewers open", file=sys.stderr)
        grown = [
            (p.rss_mb() - was) * 1e6 / 1024 / max(1, per_process)
            for p, was in zip(processes, before, strict=True)
        ]
        for socket in sockets:  # one closed meanwhile is counted below as not held
            with contextlib.suppress(websockets.ConnectionClosed):
                await socket.send('{"op": "subscribe", "topic": "/odom"}')
        rover = await connect(rover_url, additional_headers={"Authorization": f"Bearer {token}"})
        odom = orjson.dumps({"op": "publish", "topic": "/odom", "msg": {"x": 2.0}}).decode()

        async def one(socket: websockets.ClientConnection) -> bool:
            with contextlib.suppress(TimeoutError, websockets.ConnectionClosed):
                await asyncio.wait_for(socket.recv(), 60)
                return True
            return False

        waiting = [asyncio.create_task(one(s)) for s in sockets]
        while not all(w.done() for w in waiting):
            await rover.send(odom)  # a stream: who subscribed late gets a later frame
            await asyncio.sleep(0.5)
            if sum(w.done() for w in waiting) == len(waiting):
                break
        got = sum(w.result() for w in waiting)
        await rover.close()
        held = sum(1 for s in sockets if s.state is websockets.protocol.State.OPEN)
        return held, got, grown
    finally:
        await asyncio.gather(*(s.close() for s in sockets), return_exceptions=True)


async def takeover(
    database_url: str, processes: list[Serve], run_id: int, rover_token: str, student_url: str
) -> tuple[float, float]:
    """(s until another process holds the lease, s until a command sent at the kill arrives)."""
    owner = await wait_owner(database_url, run_id)
    by_pid = {p.proc.pid: p for p in processes}
    survivors = [p for p in processes if p.proc.pid != owner]
    rover = await connect(
        survivors[0].ws("/ws/rover"),
        additional_headers={"Authorization": f"Bearer {rover_token}"},
    )
    await rover.send('{"op": "subscribe", "topic": "/cmd_vel"}')
    student = await connect(student_url.replace("PORT", str(survivors[1].port)))
    killed = time.perf_counter()
    os.kill(owner, signal.SIGKILL)
    by_pid[owner].proc.wait()
    frame = {"op": "publish", "topic": "/cmd_vel", "msg": TWIST, "id": "at-the-kill"}
    await student.send(orjson.dumps(frame).decode())
    await wait_owner(database_url, run_id, not_pid=owner)
    leased = time.perf_counter() - killed
    while True:
        message = orjson.loads(await asyncio.wait_for(rover.recv(), 60))
        if message.get("topic") == "/cmd_vel":
            break
    arrived = time.perf_counter() - killed
    await rover.close()
    await student.close()
    return leased, arrived


async def main(args: argparse.Namespace) -> dict[str, Any]:
    from server.core.migrate import upgrade_to_head
    from tests.server.conftest import make_settings
    from tests.server.link.conftest import build_world

    figures: dict[str, Any] = {"relay_offered_per_s": round(args.rate)}
    # each viewer: a socket here and one in a server; and room for the rest
    was, now = raise_fd_limit(3 * args.viewers + 1024)
    figures["fd_limit"] = {"before": was, "after": now}
    with postgres() as database_url, redis_server() as bus_url:
        root = Path(tempfile.mkdtemp(prefix="marsyard-bench-cluster-"))
        await asyncio.to_thread(upgrade_to_head, database_url)
        world = await build_world(
            make_settings(root, database_url=database_url),
            uplink_delay_s=0.0,
            downlink_delay_s=0.0,
        )
        env = {k: v for k, v in os.environ.items() if not k.startswith("MARSYARD_")}
        env.update(
            MARSYARD_DATA_DIR=str(root),
            MARSYARD_DATABASE_URL=database_url,
            MARSYARD_BUS_URL=bus_url,
            **LIMITS,
        )
        processes = [Serve(env, root / f"serve-{n}.log") for n in range(3)]
        try:
            for process in processes:
                await asyncio.to_thread(process.wait)
            owner = await wait_owner(database_url, world.run_id)
            own = next(p for p in processes if p.proc.pid == owner)
            others = [p for p in processes if p is not own]
            viewer_path = f"/ws/runs/{world.run_id}?token={world.student.token}"
            token = world.rover_token
            pairs = {
                "one_process": (own, own),
                "two_processes": (own, others[0]),
                "neither_owns": (others[0], others[1]),
            }
            for name, (rover_at, viewer_at) in pairs.items():
                # the servers' CPU per frame received: what the path costs, whatever share
                # of the machine the servers got (a loaded machine lowers the rate, not this)
                cpu_before = sum(p.cpu_s() for p in processes)
                rate, received = await relay(
                    rover_at.ws("/ws/rover"),
                    viewer_at.ws(viewer_path),
                    token,
                    args.seconds,
                    args.rate,
                )
                cpu = sum(p.cpu_s() for p in processes) - cpu_before
                figures[f"relay_{name}_per_s"] = round(rate)
                figures[f"relay_{name}_cpu_us_per_frame"] = round(cpu / max(received, 1) * 1e6)
            held, got, grown = await idle_viewers(
                processes, viewer_path, own.ws("/ws/rover"), token, args.viewers, args.ramp
            )
            figures["idle_viewers_held"] = held
            figures["idle_viewers_reached"] = got
            figures["rss_kib_per_viewer"] = [round(g, 1) for g in grown]
            figures["rss_mb"] = [round(p.rss_mb()) for p in processes]
            student_url = f"ws://127.0.0.1:PORT/ws/runs/{world.run_id}?token={world.student.token}"
            leased, arrived = await takeover(
                database_url, processes, world.run_id, token, student_url
            )
            figures["takeover_lease_s"] = round(leased, 2)
            figures["takeover_command_s"] = round(arrived, 2)
        except BaseException:
            print(f"the servers' logs are kept in {root}", file=sys.stderr)
            raise
        else:
            shutil.rmtree(root, ignore_errors=True)
        finally:
            for process in processes:
                process.stop()
    return figures


def report(figures: dict[str, Any], viewers: int) -> None:
    one = figures["relay_one_process_per_s"]
    print(f"relay rover -> viewer, the rover at {figures['relay_offered_per_s']}/s (frames/s):")
    cpu = figures["relay_one_process_cpu_us_per_frame"]
    print(f"  both on the owning process       {one:>8}  servers' CPU {cpu} us/frame")
    for name, label in (("two_processes", "across two processes"), ("neither_owns", "neither")):
        rate = figures[f"relay_{name}_per_s"]
        share = rate / one if one else float("nan")
        cpu = figures[f"relay_{name}_cpu_us_per_frame"]
        print(f"  {label:<32} {rate:>8}  ({share:.2f} of one process)  servers' CPU {cpu} us/frame")
    limit = figures["fd_limit"]
    print(f"open files limit (RLIMIT_NOFILE, soft): {limit['before']} -> {limit['after']}")
    print(
        f"idle viewers held: {figures['idle_viewers_held']} of 3 x {viewers} "
        f"(target 3 x 1,000), {figures['idle_viewers_reached']} reached by one frame; "
        f"RSS MB {figures['rss_mb']}, KiB per viewer {figures['rss_kib_per_viewer']}"
    )
    print(
        f"take-over after kill -9: lease {figures['takeover_lease_s']} s, "
        f"a command sent at the kill delivered {figures['takeover_command_s']} s (target <= 5 s)"
    )


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--viewers", type=int, default=1000, help="idle viewers per process")
    parser.add_argument("--rate", type=float, default=500.0, help="rover frames a second")
    parser.add_argument("--ramp", type=int, default=10, help="viewers opened at once")
    parser.add_argument("--json", action="store_true")
    arguments = parser.parse_args()
    # a `timeout` or a Ctrl-C stops the servers, PostgreSQL and Redis on the way out
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    result = asyncio.run(main(arguments))
    if arguments.json:
        print(json.dumps(result))
    else:
        report(result, arguments.viewers)
