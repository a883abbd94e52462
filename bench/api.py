"""Benchmark of the REST API as a class uses it: every read a page loads and a write mix,
each beside `/healthz` in the same server, driven from outside.

One `marsyard` server (uvicorn, one process, as `marsyard serve` runs it: httptools, and
uvloop with `server.core.serving`'s accepting) on a seeded temporary SQLite database: a
teacher, a class of 30 students, 40 missions for the class, a rover, and one student's run
with 20 scripts on its link. The server
holds no response cache (there is none to turn off). The student's bearer token is sent on
every request.

Reads: wrk (Debian's `wrk`), 50 connections on 2 threads, `--seconds` each; each endpoint is
driven right after `/healthz` is, so that the ratio of the two compares like with like on a
machine whose other load comes and goes. The endpoints: `/api/me`, `/api/missions`,
`/api/classes`, a class's members, `/api/users`, `/api/rovers`, `/api/yards`, `/api/runs`,
one run, its messages. Without wrk the reads are driven by this file's own asyncio client in
another process, and the report says so (its figures are lower: the client costs more).

Writes: wrk cannot keep a connection's state (which run it started), so the write mix is
driven by the asyncio client in another process: 50 connections, each a student of the
class with a token of their own (a person's commands are rate-limited, issue 17: one token
writing 500 a second would be refused, as it should be), each on a mission of its own with a
rover of its own, starting a run, uploading three scripts to it and ending it,
over and over (five writes a cycle, each a committed unit of work). Beside it: how many
one-row commits a bare SQLite makes on the same disk at that moment, with the server's
durability (FULL: an fsync each), since no write can beat that.

Each load's latency is reported as its p50, p90, p99, p99.9 and slowest request (wrk's own
histogram, through `bench/wrk_report.lua`), with the requests wrk gave up on after 2 s.

Targets (issue 12): every read at 50 connections at least 30% of `/healthz`'s rate (goal
50%), with a p99 of at most 25 ms; writes at least 500 a second.

In process (the app called directly, after the server has stopped): each read's CPU per
request, and the write mix's CPU, SQL statements and commits per write, one at a time and
with every connection writing at once (how many writes share a commit).

Run: `.venv/bin/python bench/api.py [--seconds 4] [--connections 50] [--json]`.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
# run as a script, this file's folder comes first on the path, where other benchmarks' names
# (bench/localization.py, bench/teamsim.py) would shadow the packages
_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

TARGET_SHARE = 0.30
GOAL_SHARE = 0.50
TARGET_P99_MS = 25.0
TARGET_WRITES_PER_S = 500.0
HEALTHZ = "/healthz"
PORT_RE = re.compile(rb"running on http://127\.0\.0\.1:(\d+)")
SCRIPT = "goto 3 1\nface 10\ncapture"
SCRIPTS_PER_RUN = 3


# --- seeding ---------------------------------------------------------------------------


def _settings(data_dir: Path) -> Any:
    from server.core.settings import Settings

    return Settings(data_dir=data_dir, environment="development")


@dataclass
class World:
    token: str  # the student's
    class_id: int
    read_mission_id: int  # the mission of the run whose page is read
    # one a connection: (a mission with a rover of its own, its writer's token), each writer
    # a student of their own, as a class writes (one person's commands are rate-limited)
    writers: list[tuple[int, str]]


async def _seed(data_dir: Path, missions: int, classmates: int, writers: int) -> World:
    from server.accounts.models import Role
    from server.accounts.schemas import UserCreate
    from server.accounts.service import create_user, issue_api_token
    from server.app import create_app
    from server.classes import service as classes
    from server.classes.schemas import ClassCreate, MemberAdd
    from server.missions import service as missions_service
    from server.missions.schemas import MissionCreate
    from server.rovers import service as rovers
    from server.rovers.schemas import RoverCreate
    from server.runtime import runtime_of
    from server.yards import service as yards

    app = create_app(_settings(data_dir))
    async with app.router.lifespan_context(app), runtime_of(app).db.transaction() as session:

        async def new_user(name: str, role: Role) -> Any:
            data = UserCreate(username=name, password="bench-password", role=role)
            return await create_user(session, runtime_of(app).hasher, None, data)

        teacher = await new_user("bench-teacher", Role.teacher)
        school_class = await classes.create_class(session, teacher, ClassCreate(name="Bench"))
        students = [await new_user(f"bench-student-{i}", Role.student) for i in range(classmates)]
        for student in students:
            await classes.add_member(
                session, teacher, school_class.id, MemberAdd(user_id=student.id)
            )
        listed, _ = await yards.list_visible_yards(session, teacher, 0, 1)
        yard_id = dict(zip(listed.columns, listed[0], strict=True))["id"]

        async def new_rover(name: str) -> int:
            rover, _ = await rovers.register_rover(
                session, teacher, RoverCreate(name=name, yard_id=yard_id)
            )
            return int(rover.id)

        async def new_mission(title: str, rover_id: int, i: int, kind: str = "script") -> int:
            data = MissionCreate.model_validate(
                {
                    "title": title,
                    "description": "Drive to the landmark and take a picture",
                    "yard_id": yard_id,
                    "rover_id": rover_id,
                    "kind": kind,
                    "uplink_delay_s": float(i % 10),
                    "downlink_delay_s": float(i % 10),
                    "windows": {"up": {"period_s": 600, "open_s": 300}} if i % 3 else None,
                    "class_ids": [school_class.id],
                }
            )
            return int((await missions_service.create_mission(session, teacher, data)).id)

        # the listed missions share one rover; the run that is read is on the first
        shared_rover = await new_rover("bench-rover")
        read_mission = await new_mission("Mission 0", shared_rover, 0)
        for i in range(1, missions):
            await new_mission(f"Mission {i}", shared_rover, i, "teleop" if i % 2 else "script")
        settings = runtime_of(app).settings
        writing = []
        for i in range(writers):
            writer = await new_user(f"bench-writer-{i}", Role.student)
            await classes.add_member(
                session, teacher, school_class.id, MemberAdd(user_id=writer.id)
            )
            mission = await new_mission(f"Writing {i}", await new_rover(f"bench-writer-{i}"), i)
            writing.append((mission, await issue_api_token(session, settings, writer)))
        token = await issue_api_token(session, settings, students[0])
        return World(token, school_class.id, read_mission, writing)


def seed(data_dir: Path, missions: int = 40, classmates: int = 30, writers: int = 50) -> World:
    from server.core.migrate import upgrade_to_head

    data_dir.mkdir(parents=True, exist_ok=True)
    upgrade_to_head(_settings(data_dir).resolved_database_url)
    return asyncio.run(_seed(data_dir, missions, classmates, writers))


def start_read_run(port: int, world: World, scripts: int = 20) -> int:
    """The student's run whose page is read, with `scripts` scripts on its uplink."""
    import httpx

    headers = {"Authorization": f"Bearer {world.token}"}
    with httpx.Client(base_url=f"http://127.0.0.1:{port}", headers=headers) as client:
        started = client.post(f"/api/missions/{world.read_mission_id}/runs")
        started.raise_for_status()
        run_id = int(started.json()["id"])
        for _ in range(scripts):
            client.post(f"/api/runs/{run_id}/script", json={"text": SCRIPT}).raise_for_status()
        deadline = time.monotonic() + 30  # the link's group writer stores them in a moment
        while time.monotonic() < deadline:
            listed = client.get(f"/api/runs/{run_id}/messages").json()
            if listed["total"] >= scripts:
                return run_id
            time.sleep(0.05)
    raise SystemExit("bench/api.py: the run's scripts were never listed")


def read_paths(world: World, run_id: int) -> dict[str, str]:
    return {
        "me": "/api/me",
        "missions": "/api/missions",
        "classes": "/api/classes",
        "class members": f"/api/classes/{world.class_id}/members",
        "users": "/api/users",
        "rovers": "/api/rovers",
        "yards": "/api/yards",
        "runs": "/api/runs",
        "a run": f"/api/runs/{run_id}",
        "its messages": f"/api/runs/{run_id}/messages",
    }


# --- the server ------------------------------------------------------------------------


@dataclass
class Server:
    process: subprocess.Popen[bytes]
    port: int

    def stop(self) -> None:
        self.process.terminate()
        try:
            self.process.wait(10)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()


def start_server(data_dir: Path) -> Server:
    """uvicorn in a subprocess on a free loopback port (it binds port 0 and logs the port)."""
    from server.core.serving import UVICORN_LOOP

    command = [
        sys.executable,
        "-m",
        "uvicorn",
        "--factory",
        "server.app:create_app",
        "--app-dir",
        str(ROOT),
        "--host",
        "127.0.0.1",
        "--port",
        "0",
        # the loop `marsyard serve` runs on (uvloop, accepting every waiting connection)
        "--loop",
        UVICORN_LOOP,
        "--no-access-log",
        "--log-level",
        "info",
    ]
    env = os.environ | {"MARSYARD_DATA_DIR": str(data_dir), "PYTHONPATH": str(ROOT)}
    env |= {"MARSYARD_ENVIRONMENT": "development"}
    process = subprocess.Popen(
        command, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    assert process.stderr is not None
    seen = b""
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        line = process.stderr.readline()
        if not line:
            break
        seen += line
        match = PORT_RE.search(line)
        if match:
            # keep draining stderr so the server never blocks on a full pipe
            subprocess.Popen(["cat"], stdin=process.stderr, stdout=subprocess.DEVNULL)
            return Server(process, int(match.group(1)))
    process.kill()
    raise SystemExit(f"bench/api.py: the server did not start:\n{seen.decode(errors='replace')}")


# --- reads with wrk --------------------------------------------------------------------

_WRK_RATE = re.compile(r"Requests/sec:\s+([\d.]+)")
_WRK_PERCENTILE = re.compile(r"^PERCENTILE (\S+) (\d+)$", re.MULTILINE)
_WRK_TIMEOUTS = re.compile(r"^TIMEOUTS (\d+)$", re.MULTILINE)
_WRK_NON_2XX = re.compile(r"Non-2xx or 3xx responses:\s+(\d+)")
_WRK_ERRORS = re.compile(r"Socket errors:.*?(\d+), write (\d+), timeout (\d+)")
_WRK_TOTAL = re.compile(r"(\d+) requests in")
WRK_REPORT = Path(__file__).resolve().parent / "wrk_report.lua"
# the latency figures of a load: percentiles, and the slowest request
LATENCY_KEYS = {"50": "p50_ms", "90": "p90_ms", "99": "p99_ms", "99.9": "p999_ms", "max": "max_ms"}


def wrk(port: int, path: str, token: str, connections: int, seconds: float) -> dict[str, Any]:
    command = [
        "wrk",
        "-t2",
        f"-c{connections}",
        f"-d{max(1, round(seconds))}s",
        "-s",
        str(WRK_REPORT),
        "-H",
        f"Authorization: Bearer {token}",
        f"http://127.0.0.1:{port}{path}",
    ]
    out = subprocess.run(command, capture_output=True, text=True, check=True, timeout=120).stdout
    rate = _WRK_RATE.search(out)
    latency_us = dict(_WRK_PERCENTILE.findall(out))
    if rate is None or set(latency_us) != set(LATENCY_KEYS):
        raise SystemExit(f"bench/api.py: could not read wrk's report:\n{out}")
    non_2xx = _WRK_NON_2XX.search(out)
    socket_errors = _WRK_ERRORS.search(out)
    total = _WRK_TOTAL.search(out)
    timeouts = _WRK_TIMEOUTS.search(out)
    figure: dict[str, Any] = {"requests_per_s": round(float(rate.group(1)), 1)}
    figure |= {key: round(int(latency_us[p]) / 1000, 2) for p, key in LATENCY_KEYS.items()}
    return figure | {
        "requests": int(total.group(1)) if total else 0,
        # (wrk counts a request unanswered after 2 s as a timeout, and keeps waiting for it)
        "timeouts": int(timeouts.group(1)) if timeouts else 0,
        "errors": (int(non_2xx.group(1)) if non_2xx else 0)
        + (sum(int(n) for n in socket_errors.groups()) if socket_errors else 0),
    }


# --- the asyncio load generator (runs in its own process) ------------------------------


def _request(method: str, path: str, port: int, token: str, body: bytes = b"") -> bytes:
    head = (
        f"{method} {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n"
        f"Authorization: Bearer {token}\r\nAccept: application/json\r\n"
    )
    if method != "GET":
        head += f"Content-Type: application/json\r\nContent-Length: {len(body)}\r\n"
    return (head + "\r\n").encode() + body


async def _exchange(
    reader: asyncio.StreamReader, writer: asyncio.StreamWriter, request: bytes
) -> tuple[int, bytes]:
    writer.write(request)
    head = await reader.readuntil(b"\r\n\r\n")
    length = 0
    for line in head.split(b"\r\n")[1:]:
        name, _, value = line.partition(b":")
        if name.strip().lower() == b"content-length":
            length = int(value)
    return int(head[9:12]), await reader.readexactly(length)


class _Tally:
    def __init__(self, warm_until: float) -> None:
        self.warm_until = warm_until
        self.latencies: list[float] = []
        self.ok = self.errors = 0
        self.all = 0  # the warm-up's too: the server's CPU is measured over the whole drive

    def note(self, start: float, status: int) -> None:
        self.all += 1
        if start < self.warm_until:
            return
        self.latencies.append(time.perf_counter() - start)
        if 200 <= status < 300:
            self.ok += 1
        else:
            self.errors += 1


async def _reader_client(port: int, request: bytes, tally: _Tally, deadline: float) -> None:
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    try:
        while (start := time.perf_counter()) < deadline:
            status, _ = await _exchange(reader, writer, request)
            tally.note(start, status)
    finally:
        writer.close()


async def _writer_client(
    port: int, token: str, mission_id: int, tally: _Tally, deadline: float
) -> None:
    """Start a run on the connection's own mission, upload scripts to it, end it; again."""
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    script = json.dumps({"text": SCRIPT}).encode()
    try:
        while time.perf_counter() < deadline:
            start = time.perf_counter()
            start_run = _request("POST", f"/api/missions/{mission_id}/runs", port, token, b"{}")
            status, body = await _exchange(reader, writer, start_run)
            tally.note(start, status)
            if status != 201:
                raise SystemExit(f"bench/api.py: starting a run answered {status}: {body!r}")
            run_id = json.loads(body)["id"]
            for _ in range(SCRIPTS_PER_RUN):
                start = time.perf_counter()
                upload = _request("POST", f"/api/runs/{run_id}/script", port, token, script)
                status, _ = await _exchange(reader, writer, upload)
                tally.note(start, status)
            start = time.perf_counter()
            end = _request("POST", f"/api/runs/{run_id}/end", port, token, b"")
            status, _ = await _exchange(reader, writer, end)
            tally.note(start, status)
    finally:
        writer.close()


async def _load(args: argparse.Namespace) -> dict[str, Any]:
    begin = time.perf_counter()
    tally = _Tally(begin + args.warmup)
    deadline = tally.warm_until + args.seconds
    if args.writers:
        writers = [pair.split(":", 1) for pair in args.writers.split(",")]
        clients = [
            _writer_client(args.port, token, int(mission), tally, deadline)
            for mission, token in writers
        ]
    else:
        request = _request("GET", args.path, args.port, args.token)
        clients = [
            _reader_client(args.port, request, tally, deadline) for _ in range(args.connections)
        ]
    await asyncio.gather(*clients)
    return {
        "ok": tally.ok,
        "errors": tally.errors,
        "all": tally.all,
        "seconds": time.perf_counter() - tally.warm_until,
        "latencies_ms": [round(x * 1000, 4) for x in tally.latencies],
    }


def loadgen_main(args: argparse.Namespace) -> None:
    try:
        import uvloop

        uvloop.install()
    except ImportError:  # the plain loop only makes the client a little dearer
        pass
    # to a file: a run's latencies come to a few hundred kilobytes
    Path(args.out).write_text(json.dumps(asyncio.run(_load(args))))


def drive(
    port: int,
    token: str,
    seconds: float,
    *,
    path: str | None = None,
    connections: int = 50,
    writers: list[tuple[int, str]] | None = None,
    server_pid: int | None = None,
) -> dict[str, Any]:
    """The asyncio load generator in a subprocess: reads of `path` on `connections`
    connections with `token`, or the write mix, a connection for each of `writers`. With
    `server_pid`, also the server's CPU (all its threads: the commits' too) per request."""
    import numpy as np

    command = [
        sys.executable,
        str(Path(__file__).resolve()),
        "--loadgen",
        f"--port={port}",
        f"--token={token}",  # with "=": a token may begin with "-"
        f"--seconds={seconds}",
        f"--connections={connections}",
        "--warmup=1",
    ]
    command += [f"--path={path}"] if path else []
    # (tokens are URL-safe base64: no ":" or ",")
    command += ["--writers=" + ",".join(f"{m}:{t}" for m, t in writers)] if writers else []
    with tempfile.TemporaryDirectory(prefix="marsyard-loadgen-") as tmp:
        out = Path(tmp) / "figures.json"
        cpu_before = _cpu_s(server_pid)
        subprocess.run([*command, f"--out={out}"], check=True, timeout=seconds + 120)
        cpu = _cpu_s(server_pid) - cpu_before
        raw = json.loads(out.read_text())
    latencies = np.asarray(raw["latencies_ms"])
    count = raw["ok"] + raw["errors"]
    figure: dict[str, Any] = {"requests_per_s": round(count / raw["seconds"], 1)}
    for p, key in LATENCY_KEYS.items():
        q = 100.0 if p == "max" else float(p)
        figure[key] = round(float(np.percentile(latencies, q)), 2) if count else float("nan")
    figure |= {"requests": count, "timeouts": 0, "errors": raw["errors"]}
    if server_pid is not None and raw["all"]:
        figure["server_cpu_us_per_request"] = round(cpu / raw["all"] * 1e6, 1)
    return figure


def _cpu_s(pid: int | None) -> float:
    """The CPU seconds (user and system, all threads) process `pid` has used (0: no pid)."""
    if pid is None:
        return 0.0
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


# --- the cost of one request, in process ------------------------------------------------


def _asgi_scope(path: str, token: str) -> dict[str, Any]:
    return {
        "type": "http",
        "asgi": {"version": "3.0"},
        "http_version": "1.1",
        "method": "GET",
        "scheme": "http",
        "path": path,
        "raw_path": path.encode(),
        "query_string": b"",
        "root_path": "",
        "headers": [(b"host", b"bench"), (b"authorization", f"Bearer {token}".encode())],
        "client": ("127.0.0.1", 1),
        "server": ("127.0.0.1", 80),
        "state": {},
    }


async def _asgi_costs(data_dir: Path, token: str, paths: dict[str, str], requests: int) -> dict:
    from sqlalchemy import event

    from server.app import create_app
    from server.runtime import runtime_of

    async def receive() -> dict[str, Any]:
        return {"type": "http.request", "body": b"", "more_body": False}

    statuses: list[int] = []

    async def send(message: dict[str, Any]) -> None:
        if message["type"] == "http.response.start":
            statuses.append(message["status"])

    app = create_app(_settings(data_dir))
    costs: dict[str, float] = {}
    statements: dict[str, int] = {}
    seen: list[str] = []

    def note(*args: Any) -> None:
        seen.append(args[2])  # (conn, cursor, statement, parameters, context, executemany)

    async with app.router.lifespan_context(app):
        sync_engine = runtime_of(app).db.engine.sync_engine
        for name, path in {"healthz": HEALTHZ, **paths}.items():
            statuses.clear()
            rounds = []
            for _ in range(4):  # the first round warms up (and fills the read cache)
                start = time.process_time()
                for _ in range(requests):
                    await app(_asgi_scope(path, token), receive, send)
                rounds.append((time.process_time() - start) / requests * 1e6)
            # statements counted on one request as those timed ran, apart: a listener attached
            # while timing would switch on SQLAlchemy's event dispatch for every statement
            seen.clear()
            event.listen(sync_engine, "before_cursor_execute", note)
            await app(_asgi_scope(path, token), receive, send)
            event.remove(sync_engine, "before_cursor_execute", note)
            statements[name] = len(seen)
            if set(statuses) != {200}:
                raise SystemExit(f"bench/api.py: {path} answered {sorted(set(statuses))}")
            costs[name] = round(sorted(rounds[1:])[1], 1)
    return {"cpu_us": costs, "statements": statements}


async def _asgi_write_costs(data_dir: Path, writers: list[tuple[int, str]], cycles: int) -> dict:
    """The write mix called directly, one request at a time: CPU, statements and commits."""
    from sqlalchemy import event

    from server.app import create_app
    from server.core.sqlite_driver import writer_of
    from server.runtime import runtime_of

    app = create_app(_settings(data_dir))
    answers: list[tuple[int, bytes]] = []

    async def call(token: str, method: str, path: str, body: bytes) -> tuple[int, bytes]:
        scope = _asgi_scope(path, token) | {"method": method}
        scope["headers"] = [*scope["headers"], (b"content-type", b"application/json")]
        sent = [False]

        async def receive() -> dict[str, Any]:
            if sent[0]:
                await asyncio.Event().wait()  # (the client never hangs up)
            sent[0] = True
            return {"type": "http.request", "body": body, "more_body": False}

        reply: list[Any] = [0, b""]

        async def send(message: dict[str, Any]) -> None:
            if message["type"] == "http.response.start":
                reply[0] = message["status"]
            elif message["type"] == "http.response.body":
                reply[1] += message.get("body", b"")

        await app(scope, receive, send)
        return reply[0], reply[1]

    statements = [0]
    script = json.dumps({"text": SCRIPT}).encode()
    async with app.router.lifespan_context(app):
        engine = runtime_of(app).db.engine
        writer = writer_of(engine)

        def _count(*_args: Any) -> None:
            statements[0] += 1

        by_kind: dict[str, float] = {"start": 0.0, "script": 0.0, "end": 0.0}

        async def timed(
            kind: str, token: str, method: str, path: str, body: bytes
        ) -> tuple[int, bytes]:
            start = time.process_time()
            answer = await call(token, method, path, body)
            by_kind[kind] += time.process_time() - start
            answers.append(answer)
            return answer

        async def cycle(mission_id: int, token: str) -> None:
            start_path = f"/api/missions/{mission_id}/runs"
            _, body = await timed("start", token, "POST", start_path, b"{}")
            run_id = json.loads(body)["id"]
            for _ in range(SCRIPTS_PER_RUN):
                await timed("script", token, "POST", f"/api/runs/{run_id}/script", script)
            await timed("end", token, "POST", f"/api/runs/{run_id}/end", b"")

        for mission_id, token in writers[:5]:  # warm-up
            await cycle(mission_id, token)
        answers.clear()
        by_kind.update(start=0.0, script=0.0, end=0.0)
        statements[0] = 0
        commits0 = writer.commits if writer is not None else 0
        start = time.process_time()
        for i in range(cycles):
            await cycle(*writers[i % len(writers)])
        cpu = time.process_time() - start
        commits = (writer.commits if writer is not None else 0) - commits0
        ops_alone, cpu_by_kind = len(answers), dict(by_kind)
        # statements counted on cycles of their own, after the timed ones (a listener attached
        # while timing would switch on SQLAlchemy's event dispatch and be timed with them)
        counted = min(cycles, 10)
        event.listen(engine.sync_engine, "before_cursor_execute", _count)
        for i in range(counted):
            await cycle(*writers[(cycles + i) % len(writers)])
        event.remove(engine.sync_engine, "before_cursor_execute", _count)
        statements_per_write = statements[0] / (len(answers) - ops_alone)
        # then all connections at once, as the load does: how many writes share a commit
        ops_alone = len(answers)
        commits0 = writer.commits if writer is not None else 0

        async def connection(mission_id: int, token: str) -> None:
            for _ in range(2):
                await cycle(mission_id, token)

        start = time.process_time()
        await asyncio.gather(*(connection(m, t) for m, t in writers))
        cpu_at_once = time.process_time() - start
        commits_at_once = (writer.commits if writer is not None else 0) - commits0
        ops_at_once = len(answers) - ops_alone
    bad = sorted({status for status, _ in answers} - {200, 201, 202})
    if bad:
        raise SystemExit(f"bench/api.py: the write mix answered {bad}")
    ops = cycles * (SCRIPTS_PER_RUN + 2)
    return {
        "cpu_us_per_write": round(cpu / ops * 1e6, 1),
        "statements_per_write": round(statements_per_write, 2),
        "commits_per_write": round(commits / ops, 2),
        "writes_at_once": len(writers),
        "commits_per_write_at_once": round(commits_at_once / ops_at_once, 3),
        "cpu_us_per_write_at_once": round(cpu_at_once / ops_at_once * 1e6, 1),
        "cpu_us_by_kind": {
            "run start": round(cpu_by_kind["start"] / cycles * 1e6, 1),
            "script upload": round(cpu_by_kind["script"] / cycles / SCRIPTS_PER_RUN * 1e6, 1),
            "run end": round(cpu_by_kind["end"] / cycles * 1e6, 1),
        },
    }


def asgi_write_costs(data_dir: Path, writers: list[tuple[int, str]], cycles: int = 60) -> dict:
    """CPU microseconds, SQL statements and commits per write of the write mix, the app
    called directly, one request at a time (so no two share a commit): where a write's time
    goes, apart from the disk and the event loop's queue. Run after the server has stopped."""
    try:
        import uvloop

        runner = uvloop.run
    except ImportError:
        runner = asyncio.run
    return runner(_asgi_write_costs(data_dir, writers, cycles))


def asgi_costs(data_dir: Path, token: str, paths: dict[str, str], requests: int = 200) -> dict:
    """CPU microseconds per request of each read, the app called directly (no sockets, no
    HTTP parsing), median of three rounds: steadier than anything over loopback on a shared
    machine, and it shows where the time goes; and the SQL statements each answers with.
    Run after the server has stopped."""
    try:
        import uvloop

        runner = uvloop.run
    except ImportError:
        runner = asyncio.run
    return runner(_asgi_costs(data_dir, token, paths, requests))


# --- the run ---------------------------------------------------------------------------


def disk_commits_per_s(data_dir: Path, commits: int = 200) -> dict[str, Any]:
    """How many one-row commits a second SQLite makes in `data_dir` now, with the server's
    durability (`sqlite_synchronous`, FULL by default: an fsync a commit). Every write is at
    least one commit, so this bounds the write mix on this disk at this moment."""
    import sqlite3

    synchronous = _settings(data_dir).sqlite_synchronous
    path = data_dir / "disk-check.db"
    with contextlib.closing(sqlite3.connect(path, isolation_level=None)) as conn:
        conn.execute("PRAGMA journal_mode=WAL")
        conn.execute(f"PRAGMA synchronous={synchronous}")
        conn.execute("CREATE TABLE t (x INTEGER)")
        start = time.perf_counter()
        for i in range(commits):
            conn.execute("BEGIN")
            conn.execute("INSERT INTO t VALUES (?)", (i,))
            conn.execute("COMMIT")
        elapsed = time.perf_counter() - start
    for leftover in data_dir.glob("disk-check.db*"):
        leftover.unlink()
    return {"synchronous": synchronous, "commits_per_s": round(commits / elapsed, 1)}


def _share(figure: dict[str, Any], healthz: dict[str, Any]) -> float:
    """`figure`'s rate as a share of `/healthz`'s (0 if /healthz answered nothing at all)."""
    if healthz["requests_per_s"] <= 0:
        return 0.0
    return round(figure["requests_per_s"] / healthz["requests_per_s"], 3)


def measure(args: argparse.Namespace) -> dict[str, Any]:
    generator = "wrk" if shutil.which("wrk") else "asyncio"
    figures: dict[str, Any] = {
        "connections": args.connections,
        "seconds": args.seconds,
        "read_generator": generator,
        "write_generator": "asyncio",
        "targets": {
            "share_of_healthz": TARGET_SHARE,
            "goal_share_of_healthz": GOAL_SHARE,
            "p99_ms": TARGET_P99_MS,
            "writes_per_s": TARGET_WRITES_PER_S,
        },
        "reads": {},
    }
    with tempfile.TemporaryDirectory(prefix="marsyard-bench-") as tmp:
        data_dir = Path(tmp) / "data"
        world = seed(data_dir, writers=args.connections)
        server = start_server(data_dir)
        try:
            run_id = start_read_run(server.port, world)

            def load(path: str) -> dict[str, Any]:
                if generator == "wrk":
                    return wrk(server.port, path, world.token, args.connections, args.seconds)
                return drive(
                    server.port, world.token, args.seconds, path=path, connections=args.connections
                )

            load(HEALTHZ)  # warm-up: the server's first requests build what later ones reuse
            reads = {} if args.writes_only else read_paths(world, run_id)
            for name, path in reads.items():
                healthz, read = load(HEALTHZ), load(path)
                read["path"] = path
                read["healthz_per_s"] = healthz["requests_per_s"]
                read["share"] = _share(read, healthz)
                read["meets_target"] = (
                    read["share"] >= TARGET_SHARE
                    and read["p99_ms"] <= TARGET_P99_MS
                    and read["errors"] == 0
                )
                figures["reads"][name] = read
            healthz = load(HEALTHZ)
            writes = drive(
                server.port,
                world.token,
                args.seconds,
                writers=world.writers,
                server_pid=server.process.pid,
            )
            writes["healthz_per_s"] = healthz["requests_per_s"]
            writes["share"] = _share(writes, healthz)
            writes["meets_target"] = (
                writes["requests_per_s"] >= TARGET_WRITES_PER_S and writes["errors"] == 0
            )
            figures["writes"] = writes
            figures["disk"] = disk_commits_per_s(data_dir)
        finally:
            server.stop()
        in_process = asgi_costs(data_dir, world.token, reads)
        figures["in_process_cpu_us"] = in_process["cpu_us"]
        figures["statements_per_request"] = in_process["statements"]
        figures["in_process_writes"] = asgi_write_costs(data_dir, world.writers)
    figures["meets_targets"] = figures["writes"]["meets_target"] and all(
        read["meets_target"] for read in figures["reads"].values()
    )
    return figures


def _latencies(figure: dict[str, Any]) -> str:
    """A load's latency distribution, in ms, and how many requests wrk gave up on (2 s)."""
    line = (
        f"p50 {figure['p50_ms']:6.2f}  p90 {figure['p90_ms']:6.2f}  p99 {figure['p99_ms']:6.2f}"
        f"  p99.9 {figure['p999_ms']:6.1f}  max {figure['max_ms']:6.1f} ms"
    )
    return line + (f"  timeouts {figure['timeouts']}" if figure.get("timeouts") else "")


def report(figures: dict[str, Any]) -> None:
    print(
        f"one server process, SQLite, no response cache; {figures['connections']} connections,"
        f" reads by one student's token, writes by a student a connection,"
        f" {figures['seconds']} s each"
    )
    if figures["read_generator"] != "wrk":
        print(
            "  wrk is not installed (Debian: apt-get install wrk): the reads are driven by this"
            " file's asyncio client instead, which costs more than wrk"
        )
    print(
        f"  reads by {figures['read_generator']}; each after /healthz, with its share of"
        f" /healthz's rate (target >= {TARGET_SHARE:.0%}, goal {GOAL_SHARE:.0%}) and its p99"
        f" (target <= {TARGET_P99_MS:.0f} ms)"
    )
    for name, read in figures["reads"].items():
        mark = "ok " if read["meets_target"] else "SHORT"
        print(
            f"  {mark} {name:13s} {read['requests_per_s']:8.0f} req/s"
            f"  share {read['share']:5.2f} (/healthz {read['healthz_per_s']:6.0f})"
            f"  {_latencies(read)}  errors {read['errors']}"
        )
    writes = figures["writes"]
    mark = "ok " if writes["meets_target"] else "SHORT"
    print(
        f"  {mark} writes (run start, {SCRIPTS_PER_RUN} script uploads, run end; asyncio client)"
        f" {writes['requests_per_s']:6.0f}/s (target >= {TARGET_WRITES_PER_S:.0f})"
        f"  share {writes['share']:5.2f} (/healthz {writes['healthz_per_s']:6.0f})"
        f"  {_latencies(writes)}  errors {writes['errors']}"
    )
    if "server_cpu_us_per_request" in writes:
        print(
            f"        the server's CPU meanwhile: {writes['server_cpu_us_per_request']:.0f} us"
            " a write (all its threads, over the drive and its warm-up)"
        )
    costs, statements = figures["in_process_cpu_us"], figures["statements_per_request"]
    print("  in process, CPU per request (no sockets), beside /healthz's, and SQL statements:")
    for name, cost in costs.items():
        if name != "healthz":
            print(
                f"    {name:13s} {cost:7.0f} us  (/healthz {costs['healthz']:.0f} us:"
                f" a share of {costs['healthz'] / cost:.2f})  {statements[name]} statements"
            )
    w = figures["in_process_writes"]
    kinds = ", ".join(f"{kind} {us:.0f} us" for kind, us in w["cpu_us_by_kind"].items())
    print(
        f"  in process, the write mix one at a time: CPU {w['cpu_us_per_write']:.0f} us a write"
        f" ({kinds}), {w['statements_per_write']:.1f} SQL statements and"
        f" {w['commits_per_write']:.2f} commits a write; {w['writes_at_once']} connections at"
        f" once: {w['commits_per_write_at_once']:.3f} commits a write (group commit),"
        f" CPU {w['cpu_us_per_write_at_once']:.0f} us a write"
    )
    disk = figures["disk"]
    print(
        f"  the disk, meanwhile: {disk['commits_per_s']:.0f} one-row commits/s by one bare"
        f" SQLite writer (synchronous {disk['synchronous']}), the ceiling of any write"
    )
    print(f"  meets the targets: {'yes' if figures['meets_targets'] else 'no'}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--connections", type=int, default=50)
    parser.add_argument("--seconds", type=float, default=4.0, help="measured per endpoint")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--writes-only", action="store_true", help="skip the reads")
    # the load generator's own arguments (it is this file, run as a subprocess)
    parser.add_argument("--loadgen", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--port", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--path", help=argparse.SUPPRESS)
    parser.add_argument("--token", help=argparse.SUPPRESS)
    parser.add_argument("--writers", help=argparse.SUPPRESS)
    parser.add_argument("--warmup", type=float, default=1.0, help=argparse.SUPPRESS)
    parser.add_argument("--out", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.loadgen:
        loadgen_main(args)
        return
    figures = measure(args)
    if args.json:
        print(json.dumps(figures))
    else:
        report(figures)


if __name__ == "__main__":
    main()
