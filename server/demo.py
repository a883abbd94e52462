"""`marsyard demo`: seed a demo school through the public API, then serve it.

Seeding goes through the same HTTP API a teacher uses (in process, no socket), so the demo
exercises the real rules. It is idempotent: a second start reuses what the first made and
prints the same logins, kept in `<data_dir>/demo-logins.json` (readable by its owner only).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import secrets
import signal
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import uvicorn
from fastapi import FastAPI

from server.accounts import repository as accounts_repository
from server.accounts import service as accounts
from server.accounts.models import Role
from server.accounts.schemas import UserCreate
from server.core.settings import Settings
from server.core.ws_protocol import SlicedWebSocketProtocol
from server.objectives.templates import TEMPLATES
from server.runtime import runtime_of

DEMO_SCHOOL = "Mars Yard Demo School"
DEMO_CLASS = "Rover Team A"
DEMO_OBSERVERS = "Visitors"  # observes every demo mission, read only
DEMO_USERS = [
    ("teacher", Role.teacher, "Ms Rivera"),
    ("student1", Role.student, "Ada"),
    ("student2", Role.student, "Grace"),
    ("student3", Role.student, "Katherine"),
    ("observer", Role.observer, "Visiting parent"),
]
DEMO_ROVERS = [("mini-1", "mini"), ("main-1", "main")]
# one fixed camera per yard: a rover registration that drives nothing (--backend none)
DEMO_YARD_CAMERAS = [("mini-cam", "mini", "north-east"), ("main-cam", "main", "north-east")]


def demo_missions(rover_ids: dict[str, int], yard_ids: dict[str, int]) -> list[dict[str, Any]]:
    """The sample missions: from no delay to a 20-minute Mars-like link with windows."""
    mini, main = yard_ids["mini"], yard_ids["main"]
    return [
        {
            "title": "First drive (no delay)",
            "description": "Drive the classroom rover with the joystick: no delay at all.",
            "yard_id": mini,
            "rover_id": rover_ids["mini-1"],
            "kind": "teleop",
            "uplink_delay_s": 0,
            "downlink_delay_s": 0,
        },
        {
            "title": "Moon relay (5 s)",
            "description": "Five seconds each way: notice how hard joystick driving becomes.",
            "yard_id": mini,
            "rover_id": rover_ids["mini-1"],
            "kind": "teleop",
            "uplink_delay_s": 5,
            "downlink_delay_s": 5,
        },
        {
            "title": "Mars at opposition (20 min, windows)",
            "description": "Twenty minutes each way; the link is open 30 minutes of every hour.",
            "yard_id": main,
            "rover_id": rover_ids["main-1"],
            "kind": "script",
            "uplink_delay_s": 1200,
            "downlink_delay_s": 1200,
            "windows": {
                "up": {"period_s": 3600, "open_s": 1800, "offset_s": 0},
                "down": {"period_s": 3600, "open_s": 1800, "offset_s": 900},
            },
        },
        {
            "title": "Landmark survey (script only)",
            "description": "Plan a path with a script, send it, and study the pictures.",
            "yard_id": main,
            "rover_id": rover_ids["main-1"],
            "kind": "script",
            "uplink_delay_s": 30,
            "downlink_delay_s": 30,
        },
        {
            "title": "Team mapping of a building",
            "description": "A base, two ground rovers and a drone map a building over HF, UHF "
            "and optical links.",
            "yard_id": main,
            "rover_id": None,
            "kind": "teamsim",
            "uplink_delay_s": 2,
            "downlink_delay_s": 2,
            "params": {"case": 3, "seed": 1},
        },
    ]


@dataclass
class DemoLogins:
    passwords: dict[str, str]
    rover_tokens: dict[str, str]

    @classmethod
    def load_or_create(cls, path: Path) -> DemoLogins:
        if path.exists():
            data = json.loads(path.read_text())
            return cls(passwords=data["passwords"], rover_tokens=data.get("rover_tokens", {}))
        names = ["admin"] + [name for name, _, _ in DEMO_USERS]
        return cls(passwords={n: secrets.token_urlsafe(9) for n in names}, rover_tokens={})

    def save(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        tmp.write_text(
            json.dumps({"passwords": self.passwords, "rover_tokens": self.rover_tokens}, indent=2)
        )
        os.chmod(tmp, 0o600)
        tmp.replace(path)


class DemoSeedError(RuntimeError):
    pass


def _ok(reply: httpx.Response, what: str) -> Any:
    if reply.status_code >= 400:
        raise DemoSeedError(f"seeding {what}: {reply.status_code} {reply.text}")
    return reply.json() if reply.content else None


async def _ensure_admin(app: FastAPI, password: str) -> None:
    async with runtime_of(app).db.transaction() as session:
        if await accounts_repository.get_user_by_username(session, "admin") is None:
            await accounts.create_user(
                session,
                runtime_of(app).hasher,
                None,
                UserCreate(
                    username="admin", password=password, role=Role.admin, display_name="Admin"
                ),
            )


async def _items(http: httpx.AsyncClient, path: str, headers: dict[str, str]) -> list[Any]:
    return list(_ok(await http.get(path, params={"limit": 500}, headers=headers), path)["items"])


async def seed_demo(app: FastAPI, logins: DemoLogins) -> None:
    """Everything the demo needs, made once; the running app's lifespan must be active."""
    await _ensure_admin(app, logins.passwords["admin"])
    transport = httpx.ASGITransport(app=app)
    async with httpx.AsyncClient(transport=transport, base_url="http://demo") as http:

        async def token(username: str) -> dict[str, str]:
            reply = await http.post(
                "/api/auth/token",
                data={"username": username, "password": logins.passwords[username]},
            )
            return {"Authorization": f"Bearer {_ok(reply, f'login {username}')['access_token']}"}

        admin = await token("admin")
        schools = {s["name"]: s["id"] for s in await _items(http, "/api/schools", admin)}
        if DEMO_SCHOOL not in schools:
            made = await http.post("/api/schools", json={"name": DEMO_SCHOOL}, headers=admin)
            schools[DEMO_SCHOOL] = _ok(made, "the school")["id"]
        school_id = schools[DEMO_SCHOOL]

        users = {u["username"]: u["id"] for u in await _items(http, "/api/users", admin)}
        for username, role, display in DEMO_USERS:
            if username not in users:
                body = {
                    "username": username,
                    "password": logins.passwords[username],
                    "role": role.value,
                    "display_name": display,
                    "school_id": school_id,
                }
                made = await http.post("/api/users", json=body, headers=admin)
                users[username] = _ok(made, username)["id"]

        teacher = await token("teacher")
        classes = {c["name"]: c["id"] for c in await _items(http, "/api/classes", teacher)}
        rosters = {
            DEMO_CLASS: ("student1", "student2", "student3"),
            DEMO_OBSERVERS: ("observer",),
        }
        for class_name, usernames in rosters.items():
            if class_name not in classes:
                made = await http.post("/api/classes", json={"name": class_name}, headers=teacher)
                classes[class_name] = _ok(made, class_name)["id"]
            path = f"/api/classes/{classes[class_name]}/members"
            member_ids = {m["user_id"] for m in await _items(http, path, teacher)}
            for username in usernames:
                if users[username] not in member_ids:
                    made = await http.post(path, json={"user_id": users[username]}, headers=teacher)
                    _ok(made, f"membership of {username}")

        yard_ids = {y["name"]: y["id"] for y in await _items(http, "/api/yards", teacher)}
        rovers = {r["name"]: r["id"] for r in await _items(http, "/api/rovers", teacher)}
        for name, yard in [*DEMO_ROVERS, *((n, y) for n, y, _ in DEMO_YARD_CAMERAS)]:
            if name not in rovers:
                body = {"name": name, "yard_id": yard_ids[yard]}
                made = _ok(await http.post("/api/rovers", json=body, headers=teacher), name)
                rovers[name] = made["id"]
                logins.rover_tokens[name] = made["token"]

        titles = {m["title"] for m in await _items(http, "/api/missions", teacher)}
        for mission in demo_missions(rovers, yard_ids):
            if mission["title"] not in titles:
                body = {
                    **mission,
                    "class_ids": [classes[DEMO_CLASS]],
                    "observer_class_ids": [classes[DEMO_OBSERVERS]],
                }
                _ok(await http.post("/api/missions", json=body, headers=teacher), mission["title"])
        # the curriculum: the ten shipped missions, in the classroom yard
        for template in TEMPLATES:
            if template.title not in titles:
                body = {
                    "template": template.slug,
                    "yard_id": yard_ids[template.yard],
                    "rover_id": None if template.kind == "teamsim" else rovers["mini-1"],
                    "class_ids": [classes[DEMO_CLASS]],
                    "observer_class_ids": [classes[DEMO_OBSERVERS]],
                }
                _ok(await http.post("/api/missions", json=body, headers=teacher), template.slug)


def start_simulated_rovers(
    logins: DemoLogins, data_dir: Path, url: str
) -> list[subprocess.Popen[bytes]]:
    """One `marsyard-rover` per demo rover (sim body, camera, localizer) and per yard camera
    (`--backend none --camera sim`), connecting over loopback exactly as real ones do; their
    files and logs are in `<data_dir>/rovers/`."""
    folder = data_dir / "rovers"
    folder.mkdir(parents=True, exist_ok=True)
    daemons = []
    plans: list[tuple[str, dict[str, Any], str]] = [
        (name, {"yard": yard, "camera": {"source": "sim"}}, "sim") for name, yard in DEMO_ROVERS
    ]
    plans += [
        (
            name,
            {"yard": yard, "fixed_camera": camera, "camera": {"source": "sim", "fps": 2}},
            "none",
        )
        for name, yard, camera in DEMO_YARD_CAMERAS
    ]
    for name, config, backend in plans:
        token = logins.rover_tokens.get(name)
        if not token:
            print(
                f"marsyard demo: no token kept for rover {name}; not starting it", file=sys.stderr
            )
            continue
        token_file = folder / f"{name}.token"
        token_file.write_text(token + "\n")
        os.chmod(token_file, 0o600)
        config_file = folder / f"{name}.json"
        config_file.write_text(json.dumps(config, indent=2) + "\n")
        log = (folder / f"{name}.log").open("ab")
        command = [
            sys.executable, "-m", "rover_agent.cli", "--server", url, "--rover", name,
            "--token-file", str(token_file), "--backend", backend, "--config", str(config_file),
        ]  # fmt: skip
        daemons.append(
            subprocess.Popen(
                command, stdout=log, stderr=subprocess.STDOUT, preexec_fn=_die_with_parent
            )
        )
        log.close()
    return daemons


def _die_with_parent() -> None:
    """In the child: on Linux, get SIGTERM when the demo dies, even by SIGKILL."""
    if sys.platform.startswith("linux"):
        import ctypes

        pr_set_pdeathsig = 1
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(pr_set_pdeathsig, signal.SIGTERM)


class _DemoServer(uvicorn.Server):
    """uvicorn re-raises SIGINT/SIGTERM after serving, which would end the process before
    the demo stops its rovers; here a signal just asks the server to exit."""

    @contextlib.contextmanager
    def capture_signals(self) -> Iterator[None]:
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, self.handle_exit, sig, None)
        try:
            yield
        finally:
            for sig in (signal.SIGINT, signal.SIGTERM):
                loop.remove_signal_handler(sig)


def stop_daemons(daemons: list[subprocess.Popen[bytes]]) -> None:
    for daemon in daemons:
        daemon.terminate()
    for daemon in daemons:
        try:
            daemon.wait(timeout=10)
        except subprocess.TimeoutExpired:
            daemon.kill()
            daemon.wait()


def print_logins(logins: DemoLogins, url: str) -> None:
    print("\nMars Yard demo")
    print(f"  open {url}/ in a browser and log in as one of:")
    roles = {"admin": "admin"} | {name: role.value for name, role, _ in DEMO_USERS}
    for username, password in logins.passwords.items():
        print(f"    {roles.get(username, '?'):9} {username:10} password {password}")
    print(f"  the API is described at {url}/api/docs\n", flush=True)


async def run_demo(settings: Settings, *, host: str, port: int) -> int:
    """Serve the app, seed it once it is up, print the logins; returns the exit code."""
    from server.app import create_app

    app = create_app(settings)
    # each websocket's reads parsed a slice a turn of the loop, as `marsyard serve` does
    config = uvicorn.Config(
        app,
        host=host,
        port=port,
        ws=SlicedWebSocketProtocol,
        ws_per_message_deflate=False,
        log_level="warning",
    )
    server = _DemoServer(config)
    serving = asyncio.create_task(server.serve())
    while not server.started:
        if serving.done():
            return 1
        await asyncio.sleep(0.05)
    logins_path = settings.data_dir / "demo-logins.json"
    logins = DemoLogins.load_or_create(logins_path)
    try:
        await seed_demo(app, logins)
    except DemoSeedError as exc:
        print(f"marsyard demo: {exc}", file=sys.stderr)
        server.should_exit = True
        await serving
        return 1
    logins.save(logins_path)
    bound = server.servers[0].sockets[0].getsockname()
    url = f"http://{bound[0]}:{bound[1]}"
    daemons = start_simulated_rovers(logins, settings.data_dir, url)
    print_logins(logins, url)
    try:
        await serving
    finally:
        stop_daemons(daemons)
    return 0
