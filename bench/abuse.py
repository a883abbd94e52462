"""Abuse benchmark: a legitimate student's round trip while one attack at a time runs.

`marsyard serve` in a subprocess with its default limits. A legitimate student drives run A:
every `--interval` (25 ms, within the per-person limit of 50 commands a second) a /cmd_vel
goes up to rover A, which answers each with an /odom carrying the command's send time, seen by
the student (round trip p50 and p99; about 400 round trips in 10 s, so that the p99 is not
the largest one or two of a hundred). Meanwhile, one after
another for `--seconds` each (10 s), an attacker with run B and rover B of their own runs:

1. a stalled camera viewer: rover B sends 4 MB/s of pictures to a viewer that reads none;
2. a body flood: three parallel 300 MB bodies to `POST /api/auth/login`, again and again;
3. a ten-socket command flood: ten sockets of one student sending /cmd_vel flat out;
4. a rover event flood: rover B publishing /marsyard/events flat out;
5. a reconnecting rover flood: rover B's one socket sending 1000 events flat out (past its
   burst of frames, short of the refusals that make a flood), closing and connecting again,
   over and over: until s23 each new connection got a new burst of frames parsed and counted
   its refusals from nothing, so it was never closed for flooding (its sender's allowance
   now outlives the connection: `server/link/senders.py`).

With `--control`, one more window last: the attacker's process started as for an attack,
attacking nothing. Its p99 over the quiet one is what the machine's load alone did meanwhile
(the quiet window is a minute earlier): a miss of the target there is the machine's.

For each: the legitimate p50 / p99 beside the quiet ones, the server's memory growth (peak
RSS over the start) and the database's growth (its pages as SQLite counts them, with what the
WAL holds; beside it the files' growth, which the WAL's size at the two moments sways by a
few MB either way), and the rows and payload bytes the attacker's run stored. Targets: p99
within 2x of quiet, memory under 50 MB, database under 10 MB per attack. The server's CPU
seconds in each phase are printed too (`cpu s`): what the attack cost the server, which a
loaded machine sways far less than a latency; and the attack's (`attacker cpu s`), which
runs on the same cores here.

The harness: the attacker runs in a process of its own (the student and their rover share
the benchmark's process and event loop, never the attacker's), at full speed over real
sockets, on the same cores as the server, at the same priority unless `--nice` (0-19) says
otherwise. Its process is started, and has imported what it needs, before the attack's window
opens, and attacks when the window opens: until s22 it was spawned inside the window, and
its start (imports of the project's modules: 0.25 CPU s, 0.7 to 2 s of wall time on the
shared 2-core machine) slowed the student's first half second of every attack, which no
attacker on another machine does. Its start is left out of `attacker cpu s` too.

`sent`: the frames (body flood: requests) the attacker got onto
its sockets; most of a flood's never reach the server's handler before its sockets are closed.
What each kind of refused or accepted frame costs the server's CPU, which a shared machine
sways less still, is bench/flood_cpu.py's figure.

What the attacks cost, where the legitimate round trip waits under each, and what was changed
because of it, round by round: docs/abuse.md.

With `--rounds N` the quiet window and the attacks run N times in turn, and each figure is
the median of its N; an attack's p99 is judged over the quiet p99 of its own round (the
machine's load drifts from one minute to the next), by the median of those N ratios, which
are printed too. One 10 s window's p99 is about its four slowest round trips: on a shared
machine a single round swings from 0.2 to 7x (docs/abuse.md, s27).

Run: `.venv/bin/python bench/abuse.py [--seconds 10] [--rounds 1] [--control] [--json]`.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import multiprocessing
import os
import socket
import sqlite3
import statistics
import sys
import tempfile
import time
from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import Any

import orjson
import psutil
import websockets

BENCH = Path(__file__).resolve().parent
sys.path.insert(0, str(BENCH.parent))
sys.path.insert(0, str(BENCH))

from link import Proc, connect, pct  # noqa: E402  (the link benchmark's helpers)
from worlds import seeding  # noqa: E402  (bench/worlds.py)

TWIST = {"linear": {"x": 0.1, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": 0.0}}
CAMERA = "/camera/front/image/compressed"
PICTURE = "x" * 100_000  # 100 KB, 40 a second: 4 MB/s


async def build_world(data_dir: Path) -> dict[str, Any]:
    """A legitimate student and an attacking one, each with a zero-delay run of their own."""
    world: dict[str, Any] = {}
    async with seeding(data_dir, "abuse") as seed:
        for side in ("legit", "attacker"):
            student, token = await seed.student(f"abuse-{side}")
            world[side] = {**await seed.run(side, student), "token": token}
    return world


class Legit:
    """The legitimate student and their rover: a round trip every `interval_s`."""

    def __init__(self, base: str, side: dict[str, Any], interval_s: float) -> None:
        self.base, self.side = base, side
        self.interval_s = interval_s
        self.rtts: list[float] = []
        self.lost = 0
        self._tasks: list[asyncio.Task[None]] = []

    async def start(self) -> None:
        self.rover = await connect(f"{self.base}/ws/rover?token={self.side['rover_token']}")
        await self.rover.send(orjson.dumps({"op": "subscribe", "topic": "/cmd_vel"}).decode())
        url = f"{self.base}/ws/runs/{self.side['run']}?token={self.side['token']}"
        self.student = await connect(url)
        await self.student.send(orjson.dumps({"op": "subscribe", "topic": "/odom"}).decode())
        await asyncio.sleep(0.5)
        self._tasks = [asyncio.create_task(self._echo()), asyncio.create_task(self._drive())]

    async def _echo(self) -> None:
        async for frame in self.rover:
            msg = orjson.loads(frame)
            if msg.get("topic") == "/cmd_vel":
                odom = {"op": "publish", "topic": "/odom", "msg": {"t": msg["msg"]["t"]}}
                await self.rover.send(orjson.dumps(odom).decode())

    async def _drive(self) -> None:
        while True:
            sent = time.perf_counter()
            twist = {**TWIST, "t": sent}
            frame = {"op": "publish", "topic": "/cmd_vel", "msg": twist}
            await self.student.send(orjson.dumps(frame).decode())
            try:
                while True:
                    got = orjson.loads(await asyncio.wait_for(self.student.recv(), 2.0))
                    if got.get("topic") == "/odom" and got["msg"].get("t") == sent:
                        self.rtts.append(time.perf_counter() - sent)
                        break
            except TimeoutError:
                self.lost += 1
            await asyncio.sleep(max(0.0, self.interval_s - (time.perf_counter() - sent)))

    def take(self) -> list[float]:
        taken, self.rtts = self.rtts, []
        return taken

    async def stop(self) -> None:
        for task in self._tasks:
            task.cancel()
        for peer in (self.student, self.rover):
            await peer.close()


# --- the attacks: each runs until cancelled ------------------------------------------------


async def stalled_viewer(base: str, side: dict[str, Any], sent: Any) -> None:
    url = f"{base}/ws/runs/{side['run']}?token={side['token']}"
    viewer = await connect(url, max_queue=1)  # and never read: the server's queue fills
    await viewer.send(orjson.dumps({"op": "subscribe", "topic": CAMERA}).decode())
    rover = await connect(f"{base}/ws/rover?token={side['rover_token']}")
    try:
        n = 0
        while True:
            frame = {"op": "publish", "topic": CAMERA, "msg": {"n": n, "data": PICTURE}}
            await rover.send(orjson.dumps(frame).decode())
            n += 1
            sent.value += 1
            await asyncio.sleep(1 / 40)
    finally:
        await rover.close()
        viewer.transport.abort()


async def body_flood(port: int, sent: Any) -> None:
    chunk = b"a" * 65536

    def one() -> None:
        sent.value += 1  # requests (each a connection of its own)
        with socket.create_connection(("127.0.0.1", port), timeout=5) as sock:
            sock.sendall(
                b"POST /api/auth/login HTTP/1.1\r\nHost: x\r\nContent-Type: application/json"
                b"\r\nContent-Length: 300000000\r\n\r\n"
            )
            with contextlib.suppress(OSError):
                for _ in range(300_000_000 // len(chunk)):
                    sock.sendall(chunk)

    while True:
        await asyncio.gather(*(asyncio.to_thread(one) for _ in range(3)))


async def command_flood(base: str, side: dict[str, Any], sent: Any) -> None:
    url = f"{base}/ws/runs/{side['run']}?token={side['token']}"
    frame = orjson.dumps({"op": "publish", "topic": "/cmd_vel", "msg": TWIST}).decode()

    async def one() -> None:
        with contextlib.suppress(websockets.ConnectionClosed, OSError):
            socket_ = await connect(url)
            while True:
                await socket_.send(frame)
                sent.value += 1
                await asyncio.sleep(0)

    await asyncio.gather(*(one() for _ in range(10)))


async def event_flood(base: str, side: dict[str, Any], sent: Any) -> None:
    event = {"op": "publish", "topic": "/marsyard/events", "msg": {"kind": "log", "text": "x"}}
    frame = orjson.dumps(event).decode()
    while True:  # closed for flooding, or refused while banned: it reconnects at once
        with contextlib.suppress(websockets.WebSocketException, OSError):
            rover = await connect(f"{base}/ws/rover?token={side['rover_token']}")
            while True:
                await rover.send(frame)
                sent.value += 1
                await asyncio.sleep(0)


async def reconnecting_event_flood(base: str, side: dict[str, Any], sent: Any) -> None:
    event = {"op": "publish", "topic": "/marsyard/events", "msg": {"kind": "log", "text": "x"}}
    frame = orjson.dumps(event).decode()
    while True:  # a new connection every RECONNECT_AFTER frames, whatever happens
        with contextlib.suppress(websockets.WebSocketException, OSError):
            rover = await connect(f"{base}/ws/rover?token={side['rover_token']}")
            try:
                for _ in range(RECONNECT_AFTER):
                    await rover.send(frame)
                    sent.value += 1
                    await asyncio.sleep(0)
            finally:
                await rover.close()


async def idle_attacker() -> None:
    """The control (`--control`): the attacker's process started as for an attack, attacking
    nothing. What the student's p99 does in its window is the machine's load alone."""
    await asyncio.Event().wait()


# frames a reconnecting rover sends on each connection: past the rover's burst of frames
# (`link_rover_frame_burst`, 800), short of the refusals that are a flood on one connection
# (two bursts until s24; now one, and its connections share one connection's allowance, so
# its second connection is closed for flooding)
RECONNECT_AFTER = 1000


def run_attack(
    name: str, base: str, port: int, side: dict[str, Any], sent: Any, ready: Any, go: Any, nice: int
) -> None:
    """In a process of its own: the attacker's loops must not slow the legitimate client.
    `sent` counts the frames (body flood: requests) it sent. The process has started and
    imported what it needs (`ready`) before the attack's window opens, and attacks once `go`
    is set, at the scheduling priority `nice` (0 unless `--nice`)."""
    if nice:
        os.nice(nice)
    ready.set()
    go.wait()
    attacks: dict[str, Callable[[], Awaitable[None]]] = {
        "stalled camera viewer": lambda: stalled_viewer(base, side, sent),
        "body flood": lambda: body_flood(port, sent),
        "ten-socket command flood": lambda: command_flood(base, side, sent),
        "rover event flood": lambda: event_flood(base, side, sent),
        "reconnecting rover flood": lambda: reconnecting_event_flood(base, side, sent),
        CONTROL: idle_attacker,
    }
    with contextlib.suppress(KeyboardInterrupt):
        asyncio.run(attacks[name]())


def db_bytes(data_dir: Path) -> int:
    """The database's size as SQLite counts it (its pages, with what the WAL holds committed):
    what rows took. The files on disk (`file_bytes`) add the WAL, which checkpoints copy back
    and cut to 4 MB: its size at one moment or the next says little about what was stored."""
    with contextlib.closing(
        sqlite3.connect(f"file:{data_dir / 'marsyard.db'}?mode=ro", uri=True)
    ) as db:
        (pages,) = db.execute("PRAGMA page_count").fetchone()
        (page_size,) = db.execute("PRAGMA page_size").fetchone()
    return int(pages * page_size)


def file_bytes(data_dir: Path) -> int:
    return sum(
        p.stat().st_size for p in data_dir.glob("marsyard.db*") if not p.name.endswith(".lock")
    )


def stored_by(data_dir: Path, run_id: int) -> tuple[int, int]:
    """Rows of the run's messages and the bytes of their payloads."""
    with contextlib.closing(
        sqlite3.connect(f"file:{data_dir / 'marsyard.db'}?mode=ro", uri=True)
    ) as db:
        rows, size = db.execute(
            "SELECT count(*), coalesce(sum(length(payload)), 0) FROM link_messages "
            "WHERE run_id = ?",
            (run_id,),
        ).fetchone()
    return int(rows), int(size)


def _cpu_of(pid: int | None) -> float:
    with contextlib.suppress(psutil.Error):
        times = psutil.Process(pid).cpu_times()
        return float(times.user + times.system)
    return 0.0


async def measure(
    hub: Proc,
    legit: Legit,
    data_dir: Path,
    attack: tuple[Any, ...] | None,
    seconds: float,
    attacker_run: int,
    nice: int = 0,
) -> dict[str, Any]:
    attacker = None
    context = multiprocessing.get_context("spawn")
    sent = context.Value("q", 0, lock=False)
    go = context.Event()
    attacker_cpu0 = 0.0
    if attack is not None:
        # started before the window opens: a Python process's start and imports (a second
        # and more of a loaded machine's cores) are no part of an attack from elsewhere
        ready = context.Event()
        attacker = context.Process(target=run_attack, args=(*attack, sent, ready, go, nice))
        attacker.start()
        if not await asyncio.to_thread(ready.wait, 60):
            raise RuntimeError(f"{attack[0]}: the attacker's process did not start")
        attacker_cpu0 = _cpu_of(attacker.pid)
    legit.take()
    rss0, db0, files0 = hub.rss(), db_bytes(data_dir), file_bytes(data_dir)
    cpu0 = hub.cpu()
    rows0, payload0 = stored_by(data_dir, attacker_run)
    peak = rss0
    go.set()
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        await asyncio.sleep(0.25)
        peak = max(peak, hub.rss())
    cpu = hub.cpu() - cpu0  # the server's CPU seconds while the attack ran
    attacker_cpu = 0.0  # and the attack's (its process's start left out), on the same cores
    if attacker is not None:
        attacker_cpu = _cpu_of(attacker.pid) - attacker_cpu0
        attacker.terminate()
        attacker.join(10)
    await asyncio.sleep(1.0)  # the group writer's last commits
    rtts = legit.take()
    rows1, payload1 = stored_by(data_dir, attacker_run)
    return {
        "rtt_p50_ms": pct(rtts, 0.5) * 1e3,
        "rtt_p99_ms": pct(rtts, 0.99) * 1e3,
        "round_trips": len(rtts),
        "server_cpu_s": cpu,
        "attacker_cpu_s": attacker_cpu,
        "memory_growth_mb": (peak - rss0) / 1e6,
        "db_growth_mb": (db_bytes(data_dir) - db0) / 1e6,
        "db_files_growth_mb": (file_bytes(data_dir) - files0) / 1e6,
        "attacker_rows": rows1 - rows0,
        "attacker_payload_mb": (payload1 - payload0) / 1e6,
        "attacker_frames": int(sent.value),
    }


ATTACKS = [
    "stalled camera viewer",
    "body flood",
    "ten-socket command flood",
    "rover event flood",
    "reconnecting rover flood",
]
CONTROL = "idle attacker (control)"


def summary(rounds: list[dict[str, dict[str, Any]]]) -> dict[str, dict[str, Any]]:
    """Each window's figures over `rounds` (each a quiet window and the attacks after it):
    the median of each, and each attack's p99 over its own round's quiet p99 (the quiet
    window closest in time: the machine's load drifts), as the median (`p99_over_quiet`,
    what the target is judged on) and round by round."""
    merged: dict[str, dict[str, Any]] = {}
    for name in rounds[0]:
        windows = [taken[name] for taken in rounds]
        merged[name] = {key: statistics.median(w[key] for w in windows) for key in windows[0]}
        ratios = [
            taken[name]["rtt_p99_ms"] / max(taken["quiet"]["rtt_p99_ms"], 1e-9) for taken in rounds
        ]
        merged[name]["p99_over_quiet"] = statistics.median(ratios)
        merged[name]["p99_over_quiet_rounds"] = ratios
    return merged


async def main(
    seconds: float, names: list[str], interval_s: float, nice: int = 0, rounds: int = 1
) -> dict[str, Any]:
    results: dict[str, Any] = {
        "seconds": seconds,
        "interval_ms": interval_s * 1e3,
        "attacker_nice": nice,
        "rounds": rounds,
    }
    with tempfile.TemporaryDirectory(prefix="marsyard-abuse-") as tmp:
        data_dir = Path(tmp) / "data"
        world = await build_world(data_dir)
        env = {**os.environ, "MARSYARD_ENVIRONMENT": "test", "MARSYARD_DATA_DIR": str(data_dir)}
        hub = Proc([sys.executable, "-m", "server.cli", "serve", "--port", "0"], env=env)
        try:
            port = await asyncio.to_thread(hub.wait_port)
            base = f"ws://127.0.0.1:{port}"
            legit = Legit(base, world["legit"], interval_s)
            await legit.start()
            attacker = world["attacker"]
            run_b = attacker["run"]
            taken: list[dict[str, dict[str, Any]]] = []
            for _ in range(rounds):
                one = {"quiet": await measure(hub, legit, data_dir, None, seconds, run_b)}
                for name in names:
                    attack = (name, base, port, attacker)
                    one[name] = await measure(hub, legit, data_dir, attack, seconds, run_b, nice)
                taken.append(one)
            results |= summary(taken)
            results["legit_lost"] = legit.lost
            await legit.stop()
        finally:
            hub.stop()
    return results


def report(results: dict[str, Any]) -> None:
    quiet = results["quiet"]
    rounds = results["rounds"]
    print(
        f"legitimate student: a round trip every {results['interval_ms']:.0f} ms, each attack"
        f" {results['seconds']:.0f} s"
        + (f"; {rounds} rounds, each figure their median" if rounds > 1 else "")
    )
    print(
        f"quiet: round trip p50 {quiet['rtt_p50_ms']:.1f} ms, p99 {quiet['rtt_p99_ms']:.1f} ms "
        f"({quiet['round_trips']:.0f} round trips), server CPU {quiet['server_cpu_s']:.1f} s"
    )
    print(
        f"    {'attack':<26} {'trips':>5} {'p50 ms':>8} {'p99 ms':>8} {'p99/quiet':>9} "
        f"{'target':<6} {'cpu s':>5} {'attacker cpu s':>14} {'memory MB':>10} {'target':<7} "
        f"{'db MB':>7} {'target':<7} {'files MB':>8} "
        f"{'rows':>6} {'payload MB':>10} {'sent':>7}"
    )
    for name, r in results.items():
        if name == "quiet" or not isinstance(r, dict):
            continue
        mark = "ok " if r["p99_over_quiet"] <= 2 else "SHORT"
        mark = mark if r["memory_growth_mb"] < 50 and r["db_growth_mb"] < 10 else "SHORT"
        print(
            f"{mark} {name:<26} {r['round_trips']:5.0f} {r['rtt_p50_ms']:8.1f}"
            f" {r['rtt_p99_ms']:8.1f} {r['p99_over_quiet']:9.2f} {'<= 2':<6} "
            f"{r['server_cpu_s']:5.1f} {r['attacker_cpu_s']:14.1f} "
            f"{r['memory_growth_mb']:10.1f} {'< 50':<7} "
            f"{r['db_growth_mb']:7.2f} {'< 10':<7} {r['db_files_growth_mb']:8.2f} "
            f"{r['attacker_rows']:6.0f} {r['attacker_payload_mb']:10.2f} "
            f"{r['attacker_frames']:7.0f}"
        )
        if rounds > 1:
            each = " ".join(f"{ratio:.2f}" for ratio in r["p99_over_quiet_rounds"])
            print(f"    {'':<26} p99/quiet round by round: {each}")
    print(f"legitimate round trips lost (2 s without an answer): {results['legit_lost']}")
    print(
        "harness: the attacker's process is started before each window and attacks at full"
        f" speed from it, on the same cores as the server, niceness {results['attacker_nice']}"
    )


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="how long each attack runs")
    parser.add_argument(
        "--interval", type=float, default=0.025, help="seconds between legitimate round trips"
    )
    parser.add_argument(
        "--nice",
        type=int,
        default=0,
        choices=range(20),
        metavar="0-19",
        help="the attacker's process's niceness (default 0: it competes for the cores as the"
        " server does)",
    )
    parser.add_argument(
        "--control",
        action="store_true",
        help=f"one more window last, '{CONTROL}': the attacker's process waiting, attacking"
        " nothing (what the machine's load alone does to the p99 meanwhile)",
    )
    parser.add_argument(
        "--rounds",
        type=int,
        default=1,
        help="run the quiet window and the attacks this many times in turn and report each"
        " figure's median (a single 10 s window's p99 on a shared machine is one sample)",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument(
        "--attack",
        action="append",
        choices=ATTACKS,
        help="run only this attack (repeatable; default: all five)",
    )
    args = parser.parse_args()
    names = (args.attack or ATTACKS) + ([CONTROL] if args.control else [])
    figures = asyncio.run(main(args.seconds, names, args.interval, args.nice, args.rounds))
    if args.json:
        print(json.dumps(figures))
    else:
        report(figures)
