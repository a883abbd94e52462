"""A team mission through the API on a real server (uvicorn in a thread, port 0): a teacher,
a student who drives, an observer, a `teamsim` mission with short delays and a fast, small
simulation (case 1), and raw rosbridge peers over the websockets library.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import AsyncIterator, Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import httpx
import orjson
import pytest
import websockets
from fastapi import FastAPI

from server.accounts.models import Role
from server.accounts.schemas import UserCreate
from server.accounts.service import create_user, issue_api_token
from server.admin import hasher_for
from server.app import create_app
from server.core.database import Database
from server.core.settings import Settings
from server.runtime import runtime_of
from server.teamsim_host.config import HostConfig
from server.teamsim_host.host import TeamsimHost
from tests.server.live import live_server
from tests.waiting import HANDSHAKE_S

DELAY_S = 1.0
# case 1 (a base and one ground rover) at 40x real time, a snapshot every 10 simulated s
FAST = {"case": 1, "seed": 3, "speed": 40, "interval_s": 10}
TEST_HOST = HostConfig(stop_grace_s=2.0, restart_backoff_s=0.2)


@dataclass
class Person:
    id: int
    token: str

    @property
    def headers(self) -> dict[str, str]:
        return {"Authorization": f"Bearer {self.token}"}


@dataclass
class TeamWorld:
    url: str
    app: FastAPI
    teacher: Person
    student: Person
    observer: Person
    mission_id: int
    run_id: int = 0
    extra: dict[str, Any] = field(default_factory=dict)

    def ws(self, person: Person) -> str:
        host = self.url.removeprefix("http://")
        return f"ws://{host}/ws/runs/{self.run_id}?token={person.token}"

    @property
    def host(self) -> TeamsimHost:
        host: TeamsimHost = runtime_of(self.app).teamsim_host
        return host

    def http(self, person: Person) -> httpx.AsyncClient:
        return httpx.AsyncClient(base_url=self.url, headers=person.headers, timeout=60)


def team_app(settings: Settings) -> FastAPI:
    """The app as `marsyard serve` builds it (link and host included), quick to poll."""
    app = create_app(settings)
    runtime_of(app).teamsim_config = TEST_HOST
    return app


async def make_people(settings: Settings) -> dict[str, Person]:
    db = Database(settings.resolved_database_url, sqlite_synchronous="NORMAL")
    people: dict[str, Person] = {}
    try:
        async with db.transaction() as session:
            for name, role in (
                ("teacher", Role.teacher),
                ("student", Role.student),
                ("observer", Role.observer),
            ):
                user = await create_user(
                    session,
                    hasher_for(settings),
                    None,
                    UserCreate(username=f"team-{name}", password=f"pw-{name}-secret!", role=role),
                )
                people[name] = Person(user.id, await issue_api_token(session, settings, user))
    finally:
        await db.dispose()
    return people


async def make_mission(url: str, people: dict[str, Person], **fields: Any) -> int:
    async with httpx.AsyncClient(
        base_url=url, headers=people["teacher"].headers, timeout=60
    ) as http:
        ids = {}
        for name, who in (("drivers", "student"), ("watchers", "observer")):
            made = await http.post("/api/classes", json={"name": f"team-{name}"})
            assert made.status_code == 201, made.text
            ids[name] = made.json()["id"]
            added = await http.post(
                f"/api/classes/{ids[name]}/members", json={"user_id": people[who].id}
            )
            assert added.status_code == 201, added.text
        yards = (await http.get("/api/yards")).json()["items"]
        body: dict[str, Any] = {
            "title": "Map the building",
            "kind": "teamsim",
            "yard_id": yards[0]["id"],
            "rover_id": None,
            "uplink_delay_s": DELAY_S,
            "downlink_delay_s": DELAY_S,
            "class_ids": [ids["drivers"]],
            "observer_class_ids": [ids["watchers"]],
            "params": FAST,
        }
        body.update(fields)
        mission = await http.post("/api/missions", json=body)
        assert mission.status_code == 201, mission.text
        return int(mission.json()["id"])


@pytest.fixture
def team_world_factory(settings: Settings) -> Iterator[Callable[..., Any]]:
    """`await team_world_factory(**mission_fields)` -> TeamWorld with its server running."""
    servers: list[Any] = []

    async def make(**fields: Any) -> TeamWorld:
        people = await make_people(settings)
        app = team_app(settings)
        serving = live_server(app)
        url = await asyncio.to_thread(serving.__enter__)
        servers.append(serving)
        mission_id = await make_mission(url, people, **fields)
        world = TeamWorld(
            url, app, people["teacher"], people["student"], people["observer"], mission_id
        )
        world.extra["serving"] = serving
        return world

    yield make
    for serving in servers:
        with contextlib.suppress(Exception):  # a test may have stopped it already
            serving.__exit__(None, None, None)


@pytest.fixture
async def team(team_world_factory: Callable[..., Any]) -> AsyncIterator[TeamWorld]:
    """A served world whose student has started a run of the team mission."""
    world: TeamWorld = await team_world_factory()
    async with world.http(world.student) as http:
        started = await http.post(f"/api/missions/{world.mission_id}/runs")
        assert started.status_code == 201, started.text
        world.run_id = started.json()["id"]
        world.extra["started_at"] = time.time()
    yield world


class Peer:
    """A raw rosbridge client: exact frames in and out."""

    def __init__(self, socket: websockets.ClientConnection) -> None:
        self.socket = socket
        self.frames: list[tuple[float, dict[str, Any]]] = []  # (arrival, frame) seen so far

    @classmethod
    async def connect(cls, url: str) -> Peer:
        return cls(
            await websockets.connect(url, compression=None, max_size=None, open_timeout=HANDSHAKE_S)
        )

    async def send(self, frame: dict[str, Any]) -> None:
        await self.socket.send(orjson.dumps(frame).decode())

    async def subscribe(self, *topics: str) -> None:
        await self.send({"op": "set_level", "level": "info"})
        for topic in topics:
            await self.send({"op": "subscribe", "id": f"sub:{topic}", "topic": topic})

    async def publish(self, frame_id: str, topic: str, msg: dict[str, Any]) -> None:
        await self.send({"op": "publish", "id": frame_id, "topic": topic, "msg": msg})

    async def until(
        self, predicate: Callable[[dict[str, Any]], bool], within_s: float = 60.0
    ) -> tuple[float, dict[str, Any]]:
        """The first frame (from now on) for which `predicate` holds, with its arrival time."""
        deadline = time.monotonic() + within_s
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise TimeoutError("no matching frame")
            frame: dict[str, Any] = orjson.loads(
                await asyncio.wait_for(self.socket.recv(), remaining)
            )
            arrived = time.time()
            self.frames.append((arrived, frame))
            if predicate(frame):
                return arrived, frame

    async def close(self) -> None:
        await self.socket.close()


def is_state(frame: dict[str, Any]) -> bool:
    return frame.get("op") == "publish" and frame.get("topic") == "/teamsim/state"


def is_event(kind: str) -> Callable[[dict[str, Any]], bool]:
    def check(frame: dict[str, Any]) -> bool:
        return (
            frame.get("op") == "publish"
            and frame.get("topic") == "/marsyard/events"
            and frame["msg"].get("kind") == kind
        )

    return check


def stamp_s(msg: dict[str, Any]) -> float:
    return float(msg["stamp"]["secs"] + msg["stamp"]["nsecs"] * 1e-9)
