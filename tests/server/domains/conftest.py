"""A small world of two schools for the domain tests and the authorization matrix.

School 1 (First School): admin, teacher, student (class A), student2 (class B), owner (a
student allowed to own rovers), a school-only yard `hall-1`, rovers R (driven by the
student's run X on mission M), R2 (student2's run Y on M2), R_idle (mission M_idle, no run),
RO (the owner's, mission MO). School 2 (Other School): teacher2, observer (class O, which
observes M), student3 (class C2, run Z on mission M_2 with rover R_2).

The world is built once per test process (through the services, on a database built by the
migrations) and each test gets a copy of its database file, so every test starts from the
same world and none sees another's changes.
"""

from __future__ import annotations

import asyncio
import contextlib
import shutil
import sqlite3
from collections.abc import AsyncIterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from fastapi import FastAPI

from localization.yard import load_yard
from server.accounts.models import Role, School, User
from server.accounts.schemas import UserCreate
from server.accounts.service import create_user, issue_api_token
from server.app import create_app
from server.classes import service as classes
from server.classes.schemas import ClassCreate, MemberAdd
from server.core.settings import Settings
from server.missions import service as missions
from server.missions.schemas import MissionCreate
from server.models import Base
from server.rovers import service as rovers
from server.rovers.schemas import RoverCreate
from server.runs import service as runs
from server.runtime import runtime_of
from server.yards import service as yards
from tests.backends import EMBEDDED, PostgresDatabases, migrated_postgres
from tests.server.conftest import Actor, make_settings

ROLES = ("admin", "teacher", "student", "owner", "observer", "teacher2", "anon")
# tables that change on reads or refusals by design (sessions seen, failed logins counted)
VOLATILE_TABLES = frozenset({"browser_sessions", "api_tokens", "login_failures"})


@dataclass
class World:
    actors: dict[str, Actor]
    ids: dict[str, int] = field(default_factory=dict)

    def headers(self, role: str) -> dict[str, str]:
        return {} if role == "anon" else self.actors[role].headers

    def user(self, role: str) -> User:
        return self.actors[role].user


def mission_body(
    yard_id: int, rover_id: int | None, class_ids: list[int], **extra: Any
) -> dict[str, Any]:
    body: dict[str, Any] = {
        "title": "Drive to the red ball",
        "yard_id": yard_id,
        "rover_id": rover_id,
        "kind": "teleop" if rover_id is not None else "teamsim",
        "uplink_delay_s": 2.5,
        "downlink_delay_s": 2.5,
        "class_ids": class_ids,
    }
    body.update(extra)
    return body


# (world name, role, school, may_own_rovers); usernames are "w-" + the world name
PEOPLE = [
    ("admin", Role.admin, 1, False),
    ("teacher", Role.teacher, 1, False),
    ("student", Role.student, 1, False),
    ("student2", Role.student, 1, False),
    ("owner", Role.student, 1, True),
    ("teacher2", Role.teacher, 2, False),
    ("observer", Role.observer, 2, False),
    ("student3", Role.student, 2, False),
]


async def build_world(app: FastAPI) -> World:
    db, hasher, settings = runtime_of(app).db, runtime_of(app).hasher, runtime_of(app).settings
    async with db.transaction() as session:
        other_school = School(name="Other School")
        session.add(other_school)
    actors = {}
    async with db.transaction() as session:
        for name, role, school_id, may_own in PEOPLE:
            password = f"pw-{name}-secret"
            data = UserCreate(
                username=f"w-{name}",
                password=password,
                role=role,
                school_id=school_id,
                may_own_rovers=may_own,
            )
            user = await create_user(session, hasher, None, data)
            token = await issue_api_token(session, settings, user)
            actors[name] = Actor(user=user, token=token, password=password)
    world = World(actors)
    ids = world.ids
    ids.update({name: actor.id for name, actor in actors.items()})
    ids.update(school1=1, school2=other_school.id)
    u = world.user
    async with db.transaction() as session:
        listed, _ = await yards.list_visible_yards(session, u("admin"), 0, 9)
        shipped = {
            y["name"]: y["id"] for y in (dict(zip(listed.columns, r, strict=True)) for r in listed)
        }
        ids.update(mini=shipped["mini"], main=shipped["main"])
        hall = load_yard("mini").to_dict() | {"name": "hall-1", "title": "Hall of school 1"}
        ids["hall1"] = (await yards.create_yard(session, hall, school_id=1)).id

        async def new_class(role: str, name: str, *members: str) -> int:
            school_class = await classes.create_class(session, u(role), ClassCreate(name=name))
            for member in members:
                await classes.add_member(
                    session, u(role), school_class.id, MemberAdd(user_id=ids[member])
                )
            return school_class.id

        ids["A"] = await new_class("teacher", "Class A", "student")
        ids["B"] = await new_class("teacher", "Class B", "student2")
        ids["O"] = await new_class("teacher2", "Class O", "observer")
        ids["C2"] = await new_class("teacher2", "Class C2", "student3")

        for role, name in [
            ("teacher", "R"),
            ("teacher", "R2"),
            ("teacher", "R_idle"),
            ("owner", "RO"),
            ("teacher2", "R_2"),
        ]:
            rover, _token = await rovers.register_rover(
                session, u(role), RoverCreate(name=name, yard_id=ids["mini"])
            )
            ids[name] = rover.id

        async def new_mission(role: str, rover: str, classes_: list[str], **extra: Any) -> int:
            body = mission_body(ids["mini"], ids[rover], [ids[c] for c in classes_], **extra)
            return (await missions.create_mission(session, u(role), MissionCreate(**body))).id

        ids["M"] = await new_mission("teacher", "R", ["A"], observer_class_ids=[ids["O"]])
        ids["M2"] = await new_mission("teacher", "R2", ["B"])
        ids["M_idle"] = await new_mission("teacher", "R_idle", ["A"])
        ids["MO"] = await new_mission("owner", "RO", [])
        ids["M_2"] = await new_mission("teacher2", "R_2", ["C2"])
        ids["X"] = (await runs.start_run(session, u("student"), ids["M"], False)).id
        ids["Y"] = (await runs.start_run(session, u("student2"), ids["M2"], False)).id
        ids["Z"] = (await runs.start_run(session, u("student3"), ids["M_2"], False)).id
    return world


@dataclass(frozen=True)
class WorldTemplate:
    world: World
    database: Path  # the SQLite file (embedded)
    postgres: PostgresDatabases | None = None  # else the template database `WORLD_DATABASE`


WORLD_DATABASE = "world_template"
APP_DATABASE = "shared_app"  # --backend=postgres-redis: the world's copy each test runs on


def _postgres(request: pytest.FixtureRequest) -> PostgresDatabases | None:
    if request.config.getoption("--backend") == EMBEDDED:
        return None
    databases: PostgresDatabases = request.getfixturevalue("postgres_databases")
    return databases


@pytest.fixture(scope="session")
def world_template(
    tmp_path_factory: pytest.TempPathFactory, request: pytest.FixtureRequest
) -> WorldTemplate:
    data_dir = tmp_path_factory.mktemp("world")
    databases = _postgres(request)
    overrides: dict[str, Any] = {}
    if databases is None:
        shutil.copy(request.getfixturevalue("migrated_template"), data_dir / "marsyard.db")
    else:
        overrides["database_url"] = databases.copy(migrated_postgres(databases), WORLD_DATABASE)

    async def build() -> World:
        app = create_app(make_settings(data_dir, **overrides))
        async with app.router.lifespan_context(app):
            return await build_world(app)

    world = asyncio.run(build())
    return WorldTemplate(world, data_dir / "marsyard.db", databases)


@pytest.fixture(scope="session")
def shared_app(tmp_path_factory: pytest.TempPathFactory, request: pytest.FixtureRequest) -> FastAPI:
    """One app object per test process, started afresh on each test's database.

    FastAPI builds each route's state on an app's first request (about half a second for the
    thirty routes here); reusing the object pays that once. Every test still gets its own
    copy of the world's database and its own lifespan (engine, hub)."""
    databases = _postgres(request)
    overrides: dict[str, Any] = {}
    if databases is not None:
        overrides["database_url"] = databases.url(APP_DATABASE)
        overrides["bus_url"] = request.getfixturevalue("redis_url")
    return create_app(make_settings(tmp_path_factory.mktemp("shared-app"), **overrides))


@pytest.fixture
def settings(shared_app: FastAPI) -> Settings:
    settings: Settings = runtime_of(shared_app).settings
    return settings


@pytest.fixture
async def app(shared_app: FastAPI, world_template: WorldTemplate) -> AsyncIterator[FastAPI]:
    """The shared app, its lifespan running on a fresh copy of the world's database."""
    if world_template.postgres is not None:
        world_template.postgres.copy(WORLD_DATABASE, APP_DATABASE)
        async with shared_app.router.lifespan_context(shared_app):
            yield shared_app
        return
    database = runtime_of(shared_app).settings.data_dir / "marsyard.db"
    for leftover in (
        database,
        database.with_name("marsyard.db-wal"),
        database.with_name("marsyard.db-shm"),
    ):
        leftover.unlink(missing_ok=True)
    shutil.copy(world_template.database, database)
    async with shared_app.router.lifespan_context(shared_app):
        yield shared_app


@pytest.fixture
def world(world_template: WorldTemplate, app: FastAPI) -> World:
    return world_template.world


async def fingerprint(app: FastAPI) -> dict[str, list[tuple[Any, ...]]]:
    """Every row of every table but the volatile ones: equal before and after means nothing
    changed. Read with the plain sqlite3 module on the database file (committed data only,
    which is what a later request would see), as it is a couple of hundred rows."""
    path = runtime_of(app).settings.data_dir / "marsyard.db"
    tables = [t.name for t in Base.metadata.sorted_tables if t.name not in VOLATILE_TABLES]
    with contextlib.closing(sqlite3.connect(path)) as connection:
        return {
            name: connection.execute(f'SELECT * FROM "{name}" ORDER BY 1, 2').fetchall()
            for name in tables
        }
