"""Link fixtures: a world (school, users, rover, mission, run) and a real server on port 0.

The world is written to the test's own database before the server starts; the server is
uvicorn in a thread (per-message deflate off, websocket reads parsed a slice a turn as `marsyard
serve` parses them), stopped in teardown.
"""

from __future__ import annotations

import asyncio
import shutil
import threading
import time
from collections.abc import AsyncIterator, Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
import orjson
import pytest
import uvicorn
import websockets
from fastapi import FastAPI

from server.accounts.models import Role
from server.accounts.schemas import UserCreate
from server.accounts.service import create_user, issue_api_token
from server.admin import hasher_for
from server.app import create_app
from server.classes.models import ClassMember, SchoolClass
from server.core.database import Database
from server.core.security import new_token, token_digest
from server.core.settings import Settings
from server.core.ws_protocol import SlicedWebSocketProtocol
from server.link.hub import Hub
from server.missions.models import Mission, MissionClass, MissionKind
from server.rovers.models import Rover
from server.runs.models import Run
from server.yards.models import Yard
from tests.server.conftest import make_settings, own_database
from tests.waiting import HANDSHAKE_S, eventually


@dataclass
class Person:
    id: int
    username: str
    password: str
    token: str

    @property
    def headers(self) -> dict[str, str]:
        return {"Authorization": f"Bearer {self.token}"}


@dataclass
class World:
    settings: Settings
    teacher: Person
    student: Person
    other: Person  # a student of the same class, not driving
    observer: Person
    rover_id: int
    rover_token: str
    mission_id: int
    run_id: int
    other_run_id: int  # the other student's run on a second rover
    port: int = 0
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def http(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def ws(self, path: str) -> str:
        return f"ws://127.0.0.1:{self.port}{path}"

    def run_url(self, person: Person, run_id: int | None = None, **query: str) -> str:
        params = "&".join([f"token={person.token}", *(f"{k}={v}" for k, v in query.items())])
        return self.ws(f"/ws/runs/{run_id or self.run_id}?{params}")

    def rover_url(self) -> str:
        return self.ws(f"/ws/rover?token={self.rover_token}")


async def build_world(settings: Settings, **mission: Any) -> World:
    db = Database(settings.resolved_database_url, sqlite_synchronous="NORMAL")
    hasher = hasher_for(settings)
    people: dict[str, Person] = {}
    try:
        async with db.transaction() as session:
            for name, role in [
                ("teacher", Role.teacher),
                ("student", Role.student),
                ("other", Role.student),
                ("observer", Role.observer),
            ]:
                password = f"pw-{name}-long-secret"
                user = await create_user(
                    session,
                    hasher,
                    None,
                    UserCreate(username=f"link-{name}", password=password, role=role),
                )
                token = await issue_api_token(session, settings, user)
                people[name] = Person(user.id, user.username, password, token)
            yard = Yard(name="link-yard", kind="virtual", title="Link yard", document={})
            session.add(yard)
            await session.flush()
            rover_token = new_token()
            rover = Rover(
                name="link-rover",
                yard_id=yard.id,
                school_id=1,
                token_hash=token_digest(rover_token),
            )
            second = Rover(
                name="link-rover-2",
                yard_id=yard.id,
                school_id=1,
                token_hash=token_digest(new_token()),
            )
            session.add_all([rover, second])
            school_class = SchoolClass(school_id=1, name="link-class")
            watchers = SchoolClass(school_id=1, name="link-watchers")
            session.add_all([school_class, watchers])
            await session.flush()
            session.add_all(
                [
                    ClassMember(class_id=school_class.id, user_id=people["student"].id),
                    ClassMember(class_id=school_class.id, user_id=people["other"].id),
                    ClassMember(class_id=watchers.id, user_id=people["observer"].id),
                ]
            )
            values: dict[str, Any] = {
                "uplink_delay_s": 2.0,
                "downlink_delay_s": 2.0,
                "windows": None,
                "message_ttl_s": None,
            }
            values.update(mission)
            made = Mission(
                school_id=1,
                title="Link mission",
                kind=MissionKind.teleop,
                yard_id=yard.id,
                rover_id=rover.id,
                params={},
                **values,
            )
            session.add(made)
            await session.flush()
            session.add_all(
                [
                    MissionClass(mission_id=made.id, class_id=school_class.id, observer=False),
                    MissionClass(mission_id=made.id, class_id=watchers.id, observer=True),
                ]
            )
            run = Run(mission_id=made.id, rover_id=rover.id, user_id=people["student"].id)
            other_run = Run(mission_id=made.id, rover_id=second.id, user_id=people["other"].id)
            session.add_all([run, other_run])
            await session.flush()
            ids = (rover.id, made.id, run.id, other_run.id)
    finally:
        await db.dispose()
    return World(
        settings,
        people["teacher"],
        people["student"],
        people["other"],
        people["observer"],
        ids[0],
        rover_token,
        ids[1],
        ids[2],
        ids[3],
    )


def link_app(settings: Settings) -> FastAPI:
    """The app with its link (create_app installs it: one hub, one scheduler)."""
    return create_app(settings)


class ThreadServer:
    """uvicorn on 127.0.0.1, port 0, in a thread; `stop()` waits for it."""

    def __init__(self, app: FastAPI) -> None:
        self.app = app
        config = uvicorn.Config(
            app,
            host="127.0.0.1",
            port=0,
            ws=SlicedWebSocketProtocol,  # as `marsyard serve` runs
            ws_per_message_deflate=False,
            log_level="warning",
        )
        self.server = uvicorn.Server(config)
        self.thread = threading.Thread(target=self.server.run, daemon=True)

    def start(self) -> int:
        self.thread.start()
        deadline = time.monotonic() + 20
        while not self.server.started:
            if time.monotonic() > deadline or not self.thread.is_alive():
                raise RuntimeError("the test server did not start")
            time.sleep(0.02)
        return int(self.server.servers[0].sockets[0].getsockname()[1])

    def stop(self) -> None:
        self.server.should_exit = True
        self.thread.join(timeout=15)


@pytest.fixture
async def make_hub(tmp_path: Path) -> AsyncIterator[Callable[..., Hub]]:
    """`make_hub(**settings)`: a link hub on a database of its own, with no app, world or
    socket (for what connections do inside the hub); its database closed after the test."""
    databases: list[Database] = []

    def make(**overrides: Any) -> Hub:
        settings = Settings(environment="test", data_dir=tmp_path, **overrides)
        databases.append(Database(settings.resolved_database_url))
        return Hub(databases[-1], settings)

    yield make
    for db in databases:
        await db.dispose()


def fresh_settings(tmp_path: Path, template: Path, **overrides: Any) -> Settings:
    data_dir = tmp_path / "data"
    data_dir.mkdir(exist_ok=True)
    shutil.copy(template, data_dir / "marsyard.db")
    values: dict[str, Any] = {"link_recheck_s": 0.5}
    values.update(overrides)
    return make_settings(data_dir, **values)


@pytest.fixture
def world_factory(tmp_path: Path, request: pytest.FixtureRequest) -> Iterator[Callable[..., Any]]:
    """`await world_factory(settings_overrides={...}, **mission_fields)` -> World, served, on
    the run's --backend (tests/backends.py)."""
    servers: list[ThreadServer] = []

    async def make(settings_overrides: dict[str, Any] | None = None, **mission: Any) -> World:
        data_dir = tmp_path / "data"
        data_dir.mkdir(exist_ok=True)
        values: dict[str, Any] = {"link_recheck_s": 0.5, **own_database(request, data_dir)}
        settings = make_settings(data_dir, **(values | (settings_overrides or {})))
        world = await build_world(settings, **mission)
        server = ThreadServer(link_app(settings))
        servers.append(server)
        world.port = await asyncio.to_thread(server.start)
        world.extra["server"] = server
        return world

    yield make
    for server in servers:
        server.stop()


@pytest.fixture
async def world(world_factory: Callable[..., Any]) -> AsyncIterator[World]:
    yield await world_factory()


# how long a test waits for a frame it expects: generous, since the machine may be loaded (a
# test that expects silence passes its own, shorter, `within`)
RECV_S = 20.0


class Peer:
    """A raw rosbridge client over the websockets library, for exact frames."""

    def __init__(self, socket: websockets.ClientConnection) -> None:
        self.socket = socket

    @classmethod
    async def connect(cls, url: str, **kwargs: Any) -> Peer:
        kwargs.setdefault("open_timeout", HANDSHAKE_S)
        socket = await websockets.connect(url, compression=None, **kwargs)
        return cls(socket)

    async def send(self, message: dict[str, Any] | str) -> None:
        await self.socket.send(
            message if isinstance(message, str) else orjson.dumps(message).decode()
        )

    async def recv(self, within: float = RECV_S) -> dict[str, Any]:
        frame = await asyncio.wait_for(self.socket.recv(), within)
        result: dict[str, Any] = orjson.loads(frame)
        return result

    async def recv_until(
        self, predicate: Callable[[dict[str, Any]], bool], within: float = RECV_S
    ) -> dict[str, Any]:
        deadline = time.monotonic() + within
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise TimeoutError("no matching frame")
            frame = await self.recv(remaining)
            if predicate(frame):
                return frame

    async def close(self) -> None:
        await self.socket.close()


async def until_advertised(world: World, *topics: str) -> None:
    """Wait until the run's topic list (what a viewer's /rosapi/topics says) has `topics`:
    the rover's advertisements have reached the server."""
    viewer = await Peer.connect(world.run_url(world.teacher))
    asked = 0

    async def listed() -> bool:
        nonlocal asked
        asked += 1
        name = f"until-advertised-{asked}"
        await viewer.send({"op": "call_service", "id": name, "service": "/rosapi/topics"})
        reply = await viewer.recv_until(lambda f: f.get("id") == name)
        return set(topics) <= set(reply["values"]["topics"])

    try:
        await eventually(listed, what=f"the rover advertised {', '.join(topics)}")
    finally:
        await viewer.close()


async def stored_messages(world: World) -> list[dict[str, Any]]:
    """The run's stored messages (the first 500), as its teacher lists them."""
    async with httpx.AsyncClient(base_url=world.http, timeout=60) as http:
        reply = await http.get(
            f"/api/runs/{world.run_id}/messages?limit=500", headers=world.teacher.headers
        )
    items: list[dict[str, Any]] = reply.json()["items"]
    return items
