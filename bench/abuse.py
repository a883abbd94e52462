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

Where the round trip waits (s22: each legitimate round trip timed stage by stage, in the
server and in the clients, on one clock; every process's CPU sampled from /proc): in quiet, the
writer's wait for the commit in progress and its own commit (COMMIT's fsync on its thread,
p50 3-5 ms, and the hand-offs to and from that thread) are most of it. In the floods the
student's slow round trips all fall between the attacker's first frame and the moment its
connections are closed for flooding, 0.6 to 1.5 s. In that window the server's event loop
was late by 20 to 160 ms again and again while its own CPU was 14 to 34% of a core: it was
not busy but waiting for a core. The machine's two cores were fully used (by others' tests
and benchmarks, 80% and more of them), and the attack's extra work (its frames read, parsed
and refused, its burst of commands stored) and the attacker's own client (16 to 18% of a
core in that window) had to queue for them, as did every stage of the student's round trip
(the writer's hand-offs to its thread took 35 ms at the median, 190 ms at most, against 1 ms
in quiet; the COMMIT itself was no slower). The student's commands did not wait behind the
attacker's rows in the writer's queue (a group held the student's row alone at the median,
with at most 32 of the attacker's beside it); what they waited for was the core. So what the
server can do is have less to do in that window: since s22 a person's (or rover's)
connections share one frame allowance and one refusal budget
(`LinkConnection.limit_frames`), and the ten sockets are closed after 824 frames handled,
417 of them parsed, 64 ms of CPU (bench/flood_cpu.py, in process), where it was 5952, 2494
and 129 ms; the window from its first frame to its close took 0.5 to 0.7 s in four runs,
where it took 0.6 to 2.2 s (median 1.1) in seven. The rover's event flood is one socket: its
window (0.5 to 1.8 s) is as it was. The earlier findings, with py-spy during the floods:
each /cmd_vel is stored before it goes, so a round trip holds one group commit (its fsync)
and, at 25 ms, often the one before it; the rest is the event loop's turn to read the frame
and to fire the delivery. Parsing and planning a command take 0.2 ms. During the ten-socket
flood the server's event loop was idle 80% of the samples and the writer's thread in its
COMMIT a third of them, as in quiet: what the attacker may store (its burst of 200 commands,
then 50 a second, the per-person limit) keeps the writer busy, so the student's command
waits for the commit in progress and then its own, two fsyncs instead of one; a fsync's tail
on a disk shared with others is most of the p99. A flood's refused frames cost a few
microseconds each (bench/flood_cpu.py). On a 2-core machine the attacker runs on the same
cores as the server and the student: the floods barely raise the server's CPU (`cpu s`),
and what is left of their effect on the p99 is the cores and the disk they share.

s23: each round trip held two commits, the command's and, once delivered, its status
change's, and the next command (or another run's) could find the second's fsync in
progress; status changes now ride in the next write's commit (server/link/writer.py), one
commit a round trip (in process, 400 round trips: 800 commits before, 401 after). py-spy
on the server over a quiet phase and the ten-socket flood (200 Hz, 25 s, on a machine
loaded 8 to 13 on its 2 cores): the event loop idle in 57% of its samples after the
server's start, the writer's thread in a commit in 5%; the floods still barely raise the
server's CPU, and the p99s swing with the machine's load as much as with the attack.

s24: the student's slow round trips in the rover floods all started in the flood's first
half second, and the server's CPU for one flood episode, from the rover's first frame until
it is closed (measured over real sockets), was 80-130 ms on one socket and 140-180 ms
reconnecting, of which our own handling of the frames is 35-50 ms (bench/flood_cpu.py): the
rest is reading them. Every frame the flooder gets onto its socket is read and parsed by
uvicorn's websocket protocol and handed through starlette even when our check drops it
unparsed, and after the close frame too (uvicorn reads until the client's close reply, which
comes behind every frame it had buffered). So a flood is now judged after one burst of
refused frames, not two, and a rover's reconnections share one connection's allowance, not
two: closed after 1663 frames handled (was 2412), reconnecting after 1671 in 2 connections
(was 3249 in 4); the reconnecting episode costs the server 80-90 ms (was 140-180). Under a
load of 11 to 12 on the 2 cores, three runs each of main and of this, interleaved: the
rover event flood's p99 was 0.9 / 0.9 / 1.2 x quiet (main 1.5 / 1.7 / 4.9), the
reconnecting one's 1.1 / 1.6 / 0.8 x (main 2.4 / 2.7 / 4.5).

The body flood: each refused body costs the server about 460 us of CPU (450-470 in four
runs, at niceness 0 and 19 alike), what any request on a fresh connection costs (GET /healthz
on a new connection, one request each: 575-675 us); the app's own share of a 413 is 13 us
(in process: the middleware stack refuses on Content-Length before any body is read, and
uvicorn closes the connection as the 413 completes). What is left is the connections
themselves, at the rate the attacker opens them: its process spends 850-1000 us of CPU on
each (2.7 to 5.2 s of the 10 s window here), on the same 2 cores. At `--nice 19` the
attacker's requests rose from 2670-4107 to 6897-8157 (the server answered sooner) and the
server's CPU with them (2.4-2.9 s to 4.3-5.0 s); its p99 was 1.8-2.0 x quiet at niceness 0,
1.3-2.5 x at 19, and in the three full runs 1.7 / 3.1 / 2.1 x (main 1.5 / 3.2 / 3.8): it
swings with the machine's load, and what the server could still save on a refused body is
the 13 us of the app's.

The ten-socket flood, stage by stage (probes in the server on one clock with the
clients': each frame handled, each group commit, each delivery, the event loop's lateness
every 2 ms, the process's and the loop thread's CPU every 50 ms), on a machine loaded 16 to
24 on its 2 cores (quiet p99 33-177 ms, not 6.5): the slow round trips all fall in the
attack's first second. First the handshakes: ten sockets, 5-6 ms of server CPU each, the
run read again for every one (43-193 ms each, in turn), the loop late by up to 190 ms while
the server used 10-20% of a core. Then the burst: the attacker's 200 accepted commands in
four or five commits of 4 to 102 rows (45-180 ms each, against 20-37 ms for the student's
row alone a second later), the student's row riding in one of them or waiting for it, the
loop late by 10-65 ms again and again while the server used 14-46% of a core. The server's
CPU over the whole phase was 0-0.4 s above quiet, the attacker's client 0.12-0.26 s: on
these cores the round trip waited for a core, and for the commit in progress, not behind
the attacker's frames in the loop or its rows in the writer's queue (each group took the
student's one row with at most 32 of the attacker's). What the server cut: a connection
closed for flooding went on reading its frames until its send task had noticed the closed
outbox, a few turns of a loaded loop later: 301-714 of the 915-1780 frames handled came
after the judgment (six runs), and the last socket closed 5-150 ms after it. The pump now
hears the kick at once and reads nothing more: 7-8 frames after it (616-931 handled, six
runs), the last socket closed 1-3 ms after it. And a socket past the person's limit (the
ninth and tenth) is refused before the run is read. The round trip's p99 over quiet, twelve
runs of each interleaved on that machine: main 1.70 x at the median (0.49 to 6.16, within
2x in 8 of 12), this 1.63 x (0.87 to 3.63, 9 of 12): no difference the load lets one see.

s26, the server's reads timed (each websocket `data_received`, and the event loop's
lateness every 2 ms, in the server; machine loaded 8 to 21 on its 2 cores): uvicorn's
websocket protocol parsed each read whole in one callback, and uvloop reads up to 250 KB at
once (3000 of the event flood's 81-byte frames: 11-17 ms of websockets' parser on a quiet
core, in process); after the server's close it read on, for the client's close reply, all
that the client had sent before it saw the close. In the rover event flood on main (five
runs) the longest single read took 105 / 116 / 12 / 349 / 60 ms of the loop, and 289 / 565
/ 0 / 0 / 37 ms went on the 1.3 MB / 3.5 MB / - / - / 145 KB read after the flood had been
closed: how far the attacker got ahead of the server decides it, hence the runs that miss.
Reads are now parsed 16 KB a turn, at the pace the app takes the frames (the socket not read
meanwhile: a client sending faster fills its own TCP window), and at most 64 KB after the
close (`server/core/ws_protocol.py`): in four runs the flood's longest callback took 21 / 9 /
27 / 45 ms (a 16 KB slice, the process preempted on a loaded core), 9 / 0 / 0 / 50 ms went
on reads after the close. The server's CPU over quiet in the two rover floods, four runs
each interleaved: main 0.24 / 0.21 s, this 0.12 / 0.12 s (medians). And a person's
connections now take turns (one of their frames handled a turn of the loop over all of
them, `SenderFrames.turn`): the ten-socket flood's accepted burst was handled ten commands
a turn. The round trip's p99 over quiet at those loads says little: the quiet p99 itself
was 29 to 357 ms, and the control (`--control`: the attacker's process started, attacking
nothing), three runs each of main and of this, was 5.5 / 3.5 / 4.2 x and 8.5 / 0.6 / 0.9 x
quiet, with the server's loop late by 21-291 ms at worst: the round trip waits outside the
server (a core for the clients, the COMMIT's fsync on a shared disk). The body flood is the
machine's too: its attacker spends 3.4-4.3 CPU s of the 10 s window, about twice what the
server spends on it (1.9-2.3 s over quiet), on the same 2 cores.

s27, the stalls of 100-300 ms with the server's loop not late, probed on one clock
(perf_counter) in three places: in the server, each COMMIT on the writer's thread with the
thread's CPU and run-queue wait over it (/proc/self/task/*/schedstat) and the WAL file's size
before and after, each checkpoint, each link group commit, `gc.callbacks`, the loop's
lateness every 2 ms, each student frame read and sent; in this process, `gc.callbacks`, its
loop's lateness, the rover's receipt and reply; and the attacker's frames sent, sampled.
Thirty-three runs, machine loaded 2 to 23 on its 2 cores. What it is not: the garbage collector
(no gen-2 collection inside any window in the server, whose start-up heap is frozen, nor in
this process; a few gen-0/1 of 5-57 ms in the server, preempted), nor the checkpoints
(every 50 commits, 1.3 s at 40 a second, 2-70 ms on their thread: a COMMIT overlapping one
was 0.6 ms slower at its median, and the slow round trips did not follow them), nor this
process (its loop was late by 10-20 ms at times; the rover's and the student's stages were
the longest of a slow round trip in a few of them). The slow round trips' longest stage was
the server's store of the /cmd_vel nearly always: in loaded seconds, the writer's thread
waiting for a core (run queue up to 175 ms) and the hand-offs to and from it; the stalls with
the loop not late were COMMITs blocked in their fdatasync, neither running nor runnable, for
60-300 ms. Of the 50 over 60 ms in the thirteen runs of main that recorded the WAL's size,
44 had appended past the WAL file's end: such a COMMIT changes the file's size and allocates
blocks, and its sync waits for a commit of the file system's journal, shared with every
process on the disk. Appending COMMITs waited in their sync 50 ms at their p99, those that
overwrote in the same seconds 6 ms. They come a checkpoint cycle at a time (50 commits,
1.3-1.5 s: hence, likely, s26's "about every 1.45 s", though no run here showed them one
cycle after another): when a checkpoint has not copied the whole WAL as the next write
begins (a commit came in meanwhile), the WAL is not started again from its beginning but
grows by a cycle, 2 to 10 cycles a run, more on a more loaded machine. The
WAL file is now written out to its size limit (4 MB of zeros) when the writer opens
(`sqlite_driver.preallocate_wal`), so those COMMITs overwrite; and a checkpoint that a write
began during, or that could not copy everything, runs again at the next commit (up to three
times), so the WAL starts again from its beginning a cycle sooner and seldom outgrows those
4 MB. Ten probed runs of each interleaved, main's behaviour and this (five of them with the
first change alone): COMMITs appending 114-503 a run (median 170) and 0-97 (median 12);
COMMITs blocked in their sync for over 20 ms 3-38 a run (median 10) and 2-12 (median 4), over
60 ms 46 in all (40 appending) and 14 (2). The round trip's p99 over quiet (stalled viewer,
body flood, ten-socket, event flood, reconnecting; medians of the ten) was 1.0 / 2.2 / 1.3 /
1.7 / 1.6 x and 1.4 / 2.2 / 2.2 / 1.3 / 1.0 x, within 2x in 31 of 50 windows each, a run's
from 0.2 to 7.2 x, with the quiet p99 itself 12 to 290 ms: cores and a disk taken by others'
work (loads of 5 to 23 meanwhile), which no change here removes. Two more pairs at a load
of 1 to 2 (quiet p99 9-10 ms): COMMITs appending 82-85 a run and none; the p99 over quiet
1.0 / 2.6 / 1.8 / 0.9 / 1.1 x and 1.1 / 2.0 / 1.6 / 2.0 / 2.2 x. The probes are not kept
here (they patch the server's internals); what they timed is listed above.

Run: `.venv/bin/python bench/abuse.py [--seconds 10] [--control] [--json]`.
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


async def main(
    seconds: float, names: list[str], interval_s: float, nice: int = 0
) -> dict[str, Any]:
    results: dict[str, Any] = {
        "seconds": seconds,
        "interval_ms": interval_s * 1e3,
        "attacker_nice": nice,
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
            results["quiet"] = await measure(hub, legit, data_dir, None, seconds, run_b)
            for name in names:
                attack = (name, base, port, attacker)
                results[name] = await measure(hub, legit, data_dir, attack, seconds, run_b, nice)
            results["legit_lost"] = legit.lost
            await legit.stop()
        finally:
            hub.stop()
    return results


def report(results: dict[str, Any]) -> None:
    quiet = results["quiet"]
    print(
        f"legitimate student: a round trip every {results['interval_ms']:.0f} ms, each attack"
        f" {results['seconds']:.0f} s"
    )
    print(
        f"quiet: round trip p50 {quiet['rtt_p50_ms']:.1f} ms, p99 {quiet['rtt_p99_ms']:.1f} ms "
        f"({quiet['round_trips']} round trips), server CPU {quiet['server_cpu_s']:.1f} s"
    )
    print(
        f"    {'attack':<26} {'trips':>5} {'p50 ms':>8} {'p99 ms':>8}  {'p99 target':<12} "
        f"{'cpu s':>5} {'attacker cpu s':>14} {'memory MB':>10} {'target':<7} "
        f"{'db MB':>7} {'target':<7} {'files MB':>8} "
        f"{'rows':>6} {'payload MB':>10} {'sent':>7}"
    )
    for name, r in results.items():
        if name in ("quiet", "legit_lost", "seconds", "interval_ms", "attacker_nice"):
            continue
        mark = "ok " if r["rtt_p99_ms"] <= 2 * quiet["rtt_p99_ms"] else "SHORT"
        mark = mark if r["memory_growth_mb"] < 50 and r["db_growth_mb"] < 10 else "SHORT"
        print(
            f"{mark} {name:<26} {r['round_trips']:5d} {r['rtt_p50_ms']:8.1f}"
            f" {r['rtt_p99_ms']:8.1f}  "
            f"<= {2 * quiet['rtt_p99_ms']:<9.1f} {r['server_cpu_s']:5.1f} "
            f"{r['attacker_cpu_s']:14.1f} "
            f"{r['memory_growth_mb']:10.1f} {'< 50':<7} "
            f"{r['db_growth_mb']:7.2f} {'< 10':<7} {r['db_files_growth_mb']:8.2f} "
            f"{r['attacker_rows']:6d} {r['attacker_payload_mb']:10.2f} {r['attacker_frames']:7d}"
        )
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
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument(
        "--attack",
        action="append",
        choices=ATTACKS,
        help="run only this attack (repeatable; default: all five)",
    )
    args = parser.parse_args()
    names = (args.attack or ATTACKS) + ([CONTROL] if args.control else [])
    figures = asyncio.run(main(args.seconds, names, args.interval, args.nice))
    if args.json:
        print(json.dumps(figures))
    else:
        report(figures)
