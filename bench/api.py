"""Benchmark of the REST API: authenticated `GET /api/missions` through a real uvicorn server.

The server runs in a subprocess on loopback, on a seeded temporary database (a class of 50
students and the few dozen missions of their teacher); a load generator in another process
(raw keep-alive HTTP/1.1 over asyncio sockets, so that the client costs little) drives it
with 50 concurrent connections for a fixed time, each connection a different student (so
no two share a cached answer or a lookup). A bare FastAPI endpoint returning a constant is
served and driven the same way in the same run, and the ratio of the two is reported.
Measured too, to show where the time goes: `GET /api/me` (authentication alone), and the
mission list with the read and credential caches turned off (every request queries the
database). Both uvicorn set-ups are measured: `--loop asyncio --http h11` and `--loop
uvloop --http httptools` (what `marsyard serve` picks when they are installed, as here).

The mission list is driven two ways. Flat out, each client sends its next request as soon as
the last is answered: that measures the most the server can answer, but its latencies are
all queueing (the mean is 50 / throughput, so a p99 of 25 ms would need more than 2,000
requests/s; the report prints that floor beside the p99). At the target rate, the 50 clients
together offer 1,000 requests/s, each on a schedule, and each latency counts from when its
request was due, so a stall also counts against every request it held up: the latency a
class sees at that load.

Last, the server's own cost of one request, steadier than anything over loopback on a shared
machine: the app called directly as ASGI (no sockets, no HTTP parsing), in CPU microseconds
per cached mission list, beside the bare endpoint's.

Targets: at least 1,000 requests/s at 50 clients flat out, and a p99 of at most 25 ms with
50 clients offering 1,000 requests/s (on 2 cores shared by the server and the load
generator).

Run: `.venv/bin/python bench/api.py [--seconds 5] [--clients 50] [--missions 40] [--json]`.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import re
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

TARGET_RPS = 1000.0
TARGET_P99_MS = 25.0
SETUPS = {"asyncio+h11": ("asyncio", "h11"), "uvloop+httptools": ("uvloop", "httptools")}
PORT_RE = re.compile(rb"running on http://127\.0\.0\.1:(\d+)")
BARE_PATH = "/api/constant"
MISSIONS_PATH = "/api/missions"
ME_PATH = "/api/me"  # authentication alone, to show where the time goes
# the same server with its caches off: what a request costs that queries the database
UNCACHED = {"MARSYARD_READ_CACHE_S": "0", "MARSYARD_CREDENTIAL_CACHE_S": "0"}


def bare_app() -> Any:
    """The comparison: a FastAPI app with one endpoint returning a constant."""
    from fastapi import FastAPI

    app = FastAPI()

    @app.get(BARE_PATH)
    async def constant() -> dict[str, str]:
        return {"status": "ok"}

    return app


# --- seeding ---------------------------------------------------------------------------


def _settings(data_dir: Path) -> Any:
    from server.core.settings import Settings

    return Settings(data_dir=data_dir, environment="development")


async def _seed(data_dir: Path, missions: int, students: int) -> list[str]:
    """A teacher, a class of `students`, a rover and `missions` missions for the class;
    returns the students' bearer tokens."""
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
        tokens = []
        for i in range(students):
            student = await new_user(f"bench-student-{i}", Role.student)
            await classes.add_member(
                session, teacher, school_class.id, MemberAdd(user_id=student.id)
            )
            tokens.append(await issue_api_token(session, runtime_of(app).settings, student))
        yard = (await yards.list_visible_yards(session, teacher, 0, 1))[0][0]
        rover, _ = await rovers.register_rover(
            session, teacher, RoverCreate(name="bench-rover", yard_id=yard.id)
        )
        for i in range(missions):
            data = MissionCreate.model_validate(
                {
                    "title": f"Mission {i}",
                    "description": "Drive to the landmark and take a picture",
                    "yard_id": yard.id,
                    "rover_id": rover.id,
                    "kind": "script" if i % 2 else "teleop",
                    "uplink_delay_s": float(i),
                    "downlink_delay_s": float(i),
                    "windows": {"up": {"period_s": 600, "open_s": 300}} if i % 3 else None,
                    "class_ids": [school_class.id],
                }
            )
            await missions_service.create_mission(session, teacher, data)
        return tokens


def seed(data_dir: Path, missions: int, students: int) -> list[str]:
    from server.core.migrate import upgrade_to_head

    data_dir.mkdir(parents=True, exist_ok=True)
    upgrade_to_head(_settings(data_dir).resolved_database_url)
    return asyncio.run(_seed(data_dir, missions, students))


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


def start_server(
    target: str, data_dir: Path, loop: str, http: str, extra_env: dict[str, str] | None = None
) -> Server:
    """uvicorn in a subprocess on a free loopback port (it binds port 0 and logs the port)."""
    command = [
        sys.executable,
        "-m",
        "uvicorn",
        "--factory",
        target,
        "--app-dir",
        str(ROOT),
        "--host",
        "127.0.0.1",
        "--port",
        "0",
        "--loop",
        loop,
        "--http",
        http,
        "--no-access-log",
        "--log-level",
        "info",
    ]
    env = os.environ | {"MARSYARD_DATA_DIR": str(data_dir), "PYTHONPATH": str(ROOT)}
    env |= extra_env or {}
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


# --- the load generator (runs in its own process) --------------------------------------


async def _client(
    port: int,
    request: bytes,
    warm_until: float,
    deadline: float,
    latencies: list[float],
    counts: dict[str, int],
    interval: float | None,
    first_due: float,
) -> tuple[int, int]:
    """One keep-alive connection; returns (ok, errors). With no `interval` it sends each
    request as soon as the last is answered; with one, a request every `interval` seconds
    from `first_due`, and each latency counts from when its request was due, so a slow answer
    also counts against the requests it held up (no coordinated omission)."""
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    ok = errors = 0
    due = first_due
    try:
        while True:
            if interval is None:
                start = time.perf_counter()
            else:
                start, due = due, due + interval
                if start < deadline and start > time.perf_counter():
                    await asyncio.sleep(start - time.perf_counter())
            if start >= deadline:
                break
            counts["all"] += 1
            writer.write(request)
            head = await reader.readuntil(b"\r\n\r\n")
            length = 0
            for line in head.split(b"\r\n")[1:]:
                name, _, value = line.partition(b":")
                if name.strip().lower() == b"content-length":
                    length = int(value)
            await reader.readexactly(length)
            if start >= warm_until:
                latencies.append(time.perf_counter() - start)
                if head.startswith(b"HTTP/1.1 200"):
                    ok += 1
                else:
                    errors += 1
    finally:
        writer.close()
    return ok, errors


async def _load(
    port: int,
    path: str,
    tokens: list[str],
    clients: int,
    warmup: float,
    seconds: float,
    rate: float | None,
) -> dict:
    requests = [
        (
            f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n"
            f"Authorization: Bearer {token}\r\nAccept: application/json\r\n\r\n"
        ).encode()
        for token in tokens
    ]
    latencies: list[float] = []
    counts = {"all": 0}
    begin = time.perf_counter()
    warm_until = begin + warmup
    deadline = warm_until + seconds
    # at a rate, each client sends rate / clients requests a second, the clients evenly
    # staggered
    interval = clients / rate if rate else None
    results = await asyncio.gather(
        *(
            _client(
                port,
                requests[i % len(requests)],
                warm_until,
                deadline,
                latencies,
                counts,
                interval,
                begin + (interval or 0.0) * i / clients,
            )
            for i in range(clients)
        )
    )
    measured = time.perf_counter() - warm_until
    return {
        "ok": sum(r[0] for r in results),
        "errors": sum(r[1] for r in results),
        "seconds": measured,
        "all_requests": counts["all"],
        "latencies_ms": [round(x * 1000, 4) for x in latencies],
    }


def loadgen_main(args: argparse.Namespace) -> None:
    try:
        import uvloop

        uvloop.install()
    except ImportError:  # the plain loop only makes the client a little dearer
        pass
    result = asyncio.run(
        _load(
            args.port,
            args.path,
            args.tokens.split(","),
            args.clients,
            args.warmup,
            args.seconds,
            args.rate,
        )
    )
    # to a file: a run's latencies come to a few hundred kilobytes, and through a pipe they
    # once arrived cut off at 64 KiB
    Path(args.out).write_text(json.dumps(result))


def drive(
    server: Server,
    path: str,
    tokens: list[str],
    clients: int,
    warmup: float,
    seconds: float,
    rate: float | None = None,
) -> dict:
    """Runs the load generator in a subprocess against `server`, its clients as fast as
    they are answered or, with `rate`, sending that many requests a second in all; returns
    the figures.

    `server_cpu_ms` is the server process's CPU time per request (warm-up included): less
    sensitive than throughput to other load on the machine."""
    import numpy as np
    import psutil

    port = server.port
    process = psutil.Process(server.process.pid)
    before = process.cpu_times()

    command = [
        sys.executable,
        str(Path(__file__).resolve()),
        "--loadgen",
        "--port",
        str(port),
        "--path",
        path,
        # one argument with "=": a token may begin with "-", which argparse would take for
        # an option
        "--tokens=" + ",".join(tokens),
        "--clients",
        str(clients),
        "--warmup",
        str(warmup),
        "--seconds",
        str(seconds),
    ]
    if rate:
        command += ["--rate", str(rate)]
    with tempfile.TemporaryDirectory(prefix="marsyard-loadgen-") as tmp:
        out = Path(tmp) / "figures.json"
        subprocess.run([*command, "--out", str(out)], check=True, timeout=warmup + seconds + 120)
        after = process.cpu_times()
        raw = json.loads(out.read_text())
    cpu_s = (after.user + after.system) - (before.user + before.system)
    latencies = np.asarray(raw["latencies_ms"])
    count = raw["ok"] + raw["errors"]
    p50, p99 = (float(np.percentile(latencies, q)) if count else float("nan") for q in (50, 99))
    requests_per_s = count / raw["seconds"]
    return {
        "requests_per_s": round(requests_per_s, 1),
        "p50_ms": round(p50, 2),
        "p99_ms": round(p99, 2),
        # closed loop: the mean latency can be no less than clients / throughput
        "latency_floor_ms": (
            round(1000 * clients / requests_per_s, 2) if count and not rate else None
        ),
        "requests": count,
        "errors": raw["errors"],
        "server_cpu_ms": round(1000 * cpu_s / max(raw["all_requests"], 1), 3),
    }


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


async def _asgi_cost(app: Any, path: str, token: str, requests: int) -> float:
    """Median CPU microseconds per request of `app`, called directly (no sockets, no HTTP
    parsing), over five rounds of `requests`."""

    async def receive() -> dict[str, Any]:
        return {"type": "http.request", "body": b"", "more_body": False}

    statuses: list[int] = []

    async def send(message: dict[str, Any]) -> None:
        if message["type"] == "http.response.start":
            statuses.append(message["status"])

    scope = _asgi_scope(path, token)
    rounds = []
    for _ in range(6):  # the first round warms the caches up
        start = time.process_time()
        for _ in range(requests):
            await app(dict(scope), receive, send)
        rounds.append((time.process_time() - start) / requests * 1e6)
    if set(statuses) != {200}:
        raise SystemExit(f"bench/api.py: {path} answered {sorted(set(statuses))}")
    return float(sorted(rounds[1:])[2])


async def _asgi_costs(data_dir: Path, token: str, requests: int) -> dict[str, float]:
    from server.app import create_app

    app = create_app(_settings(data_dir))
    async with app.router.lifespan_context(app):
        missions = await _asgi_cost(app, MISSIONS_PATH, token, requests)
        bare = await _asgi_cost(bare_app(), BARE_PATH, token, requests)
    return {"missions_us": round(missions, 1), "bare_us": round(bare, 1)}


def asgi_costs(data_dir: Path, token: str, requests: int = 2000) -> dict[str, float]:
    """What one cached mission list costs the server beside the bare endpoint, in process:
    steadier than the figures over loopback on a shared machine."""
    try:
        import uvloop

        runner = uvloop.run
    except ImportError:
        runner = asyncio.run
    costs = runner(_asgi_costs(data_dir, token, requests))
    costs["ratio"] = round(costs["missions_us"] / costs["bare_us"], 2)
    return costs


# --- the run ---------------------------------------------------------------------------


def check_answer(port: int, token: str, missions: int) -> None:
    """The measured endpoint really answers the seeded list (a 401 or 500 is not a figure)."""
    import httpx

    reply = httpx.get(
        f"http://127.0.0.1:{port}{MISSIONS_PATH}", headers={"Authorization": f"Bearer {token}"}
    )
    if reply.status_code != 200 or reply.json()["total"] != missions:
        raise SystemExit(f"bench/api.py: GET {MISSIONS_PATH} answered {reply.status_code}")


def measure(args: argparse.Namespace) -> dict[str, Any]:
    figures: dict[str, Any] = {
        "clients": args.clients,
        "missions": args.missions,
        "seconds": args.seconds,
        "target_requests_per_s": TARGET_RPS,
        "target_p99_ms": TARGET_P99_MS,
        "setups": {},
    }
    with tempfile.TemporaryDirectory(prefix="marsyard-bench-") as tmp:
        data_dir = Path(tmp) / "data"
        tokens = seed(data_dir, args.missions, args.clients)
        for name, (loop, http) in SETUPS.items():
            setup: dict[str, Any] = {}
            for label, target, path, extra_env, rate in (
                ("bare", "bench.api:bare_app", BARE_PATH, None, None),
                ("me", "server.app:create_app", ME_PATH, None, None),
                ("missions", "server.app:create_app", MISSIONS_PATH, None, None),
                ("missions_at_rate", "server.app:create_app", MISSIONS_PATH, None, TARGET_RPS),
                ("missions_uncached", "server.app:create_app", MISSIONS_PATH, UNCACHED, None),
            ):
                server = start_server(target, data_dir, loop, http, extra_env)
                try:
                    if label.startswith("missions"):
                        check_answer(server.port, tokens[0], args.missions)
                    setup[label] = drive(
                        server, path, tokens, args.clients, args.warmup, args.seconds, rate
                    )
                finally:
                    server.stop()
            setup["ratio"] = round(
                setup["missions"]["requests_per_s"] / setup["bare"]["requests_per_s"], 3
            )
            figures["setups"][name] = setup
        figures["in_process"] = asgi_costs(data_dir, tokens[0])
    figures["meets_targets"] = any(meets_targets(setup) for setup in figures["setups"].values())
    return figures


def meets_targets(setup: dict[str, Any]) -> bool:
    """At least 1,000 requests/s with clients as fast as they are answered, and a p99 of at
    most 25 ms with 1,000 requests/s offered (all answered, in time, without errors)."""
    flat_out, at_rate = setup["missions"], setup["missions_at_rate"]
    return (
        flat_out["requests_per_s"] >= TARGET_RPS
        and at_rate["requests_per_s"] >= 0.98 * TARGET_RPS
        and at_rate["p99_ms"] <= TARGET_P99_MS
        and flat_out["errors"] == at_rate["errors"] == 0
    )


def report(figures: dict[str, Any]) -> None:
    print(
        f"GET {MISSIONS_PATH}, {figures['missions']} missions, {figures['clients']} keep-alive"
        f" clients, each a student with a bearer token of their own, {figures['seconds']} s each"
    )
    for name, setup in figures["setups"].items():
        missions, at_rate = setup["missions"], setup["missions_at_rate"]
        print(f"  uvicorn {name}:")
        print(
            f"    missions, clients flat out: {missions['requests_per_s']:8.0f} req/s"
            f" (target >= {TARGET_RPS:.0f})   p50 {missions['p50_ms']:6.2f} ms"
            f"   p99 {missions['p99_ms']:6.2f} ms (mean floor {missions['latency_floor_ms']:.1f})"
            f"   errors {missions['errors']}"
            f"   server CPU {missions['server_cpu_ms']:.2f} ms/request"
        )
        print(
            f"    missions, {TARGET_RPS:.0f} req/s offered: {at_rate['requests_per_s']:8.0f} req/s"
            f"   p50 {at_rate['p50_ms']:6.2f} ms   p99 {at_rate['p99_ms']:6.2f} ms"
            f" (target <= {TARGET_P99_MS:.0f})   errors {at_rate['errors']}"
            f"   server CPU {at_rate['server_cpu_ms']:.2f} ms/request"
        )
        for label, title in (
            ("missions_uncached", "missions, caches off"),
            ("me", f"GET {ME_PATH} (authentication alone)"),
            ("bare", "bare constant"),
        ):
            figure = setup[label]
            print(
                f"    {title}: {figure['requests_per_s']:8.0f} req/s"
                f"   p50 {figure['p50_ms']:6.2f} ms   p99 {figure['p99_ms']:6.2f} ms"
                f"   server CPU {figure['server_cpu_ms']:.2f} ms/request"
            )
        print(f"    ratio missions / bare: {setup['ratio']:.2f}")
    costs = figures["in_process"]
    print(
        f"  in process, CPU per request: cached mission list {costs['missions_us']:.0f} us,"
        f" bare constant {costs['bare_us']:.0f} us (x{costs['ratio']:.2f})"
    )
    print(f"  meets the targets: {'yes' if figures['meets_targets'] else 'no'}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clients", type=int, default=50)
    parser.add_argument("--seconds", type=float, default=5.0, help="measured per server")
    parser.add_argument("--warmup", type=float, default=1.0)
    parser.add_argument("--missions", type=int, default=40)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    # the load generator's own arguments (it is this file, run as a subprocess)
    parser.add_argument("--loadgen", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--port", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--path", help=argparse.SUPPRESS)
    parser.add_argument("--tokens", help=argparse.SUPPRESS)
    parser.add_argument("--rate", type=float, help=argparse.SUPPRESS)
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
