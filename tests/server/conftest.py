"""Server fixtures: a fresh app per test on its own database, built by the real migrations.

The migrations run once per test session into a template file; each test copies it, so every
test is isolated and none pays for the migrations again. With `--backend=postgres-redis`
(tests/backends.py) the template is a PostgreSQL database, each test gets a clone of it, and
the app's bus is Redis.
"""

from __future__ import annotations

import datetime as dt
import shutil
import sqlite3
import uuid
from collections.abc import AsyncIterator, Awaitable, Callable, Iterator
from contextlib import asynccontextmanager, contextmanager
from dataclasses import dataclass
from pathlib import Path

import httpx
import pytest
from fastapi import FastAPI
from sqlalchemy import event

from server.accounts.models import Role, User
from server.accounts.schemas import UserCreate
from server.accounts.service import create_user, issue_api_token
from server.app import create_app
from server.core.database import Base, Database
from server.core.migrate import upgrade_to_head
from server.core.settings import Settings
from server.runtime import runtime_of
from tests.backends import EMBEDDED, PostgresDatabases, migrated_postgres


@pytest.fixture(scope="session")
def migrated_template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("template") / "marsyard.db"
    upgrade_to_head(f"sqlite+aiosqlite:///{path}")
    return path


@pytest.fixture
async def units_db(tmp_path: Path) -> AsyncIterator[Database]:
    """A `Database` with no app on a fresh SQLite file holding the models' tables: for the
    tests of its units of work themselves."""
    database = Database(f"sqlite+aiosqlite:///{tmp_path / 'units.sqlite'}")
    async with database.engine.begin() as connection:
        await connection.run_sync(Base.metadata.create_all)
    yield database
    await database.dispose()


def make_settings(data_dir: Path, **overrides: object) -> Settings:
    values: dict[str, object] = {
        "environment": "test",
        "data_dir": data_dir,
        # cheap hashing in tests; production parameters are checked in test_security
        "argon2_memory_kib": 64,
        "argon2_time_cost": 1,
        "sqlite_synchronous": "NORMAL",
        "allowed_origins": ["http://testserver"],
        # many apps in one process: freezing each one's objects would keep them all
        "gc_freeze_on_start": False,
    }
    values.update(overrides)
    return Settings(**values)  # type: ignore[arg-type]


def own_database(request: pytest.FixtureRequest, data_dir: Path) -> dict[str, object]:
    """A migrated database of the test's own on the run's --backend: settings overrides (none
    on the embedded default: the SQLite file is put in `data_dir`)."""
    if request.config.getoption("--backend") == EMBEDDED:
        shutil.copy(request.getfixturevalue("migrated_template"), data_dir / "marsyard.db")
        return {}
    databases: PostgresDatabases = request.getfixturevalue("postgres_databases")
    name = f"t_{uuid.uuid4().hex[:12]}"
    url = databases.copy(migrated_postgres(databases), name)
    request.addfinalizer(lambda: databases.drop(name))
    return {"database_url": url, "bus_url": request.getfixturevalue("redis_url")}


@pytest.fixture
def settings(tmp_path: Path, request: pytest.FixtureRequest) -> Settings:
    data_dir = tmp_path / "data"
    data_dir.mkdir()
    return make_settings(data_dir, **own_database(request, data_dir))


@pytest.fixture
async def app(settings: Settings) -> AsyncIterator[FastAPI]:
    application = create_app(settings)
    async with application.router.lifespan_context(application):
        yield application


@asynccontextmanager
async def client_for(app: FastAPI) -> AsyncIterator[httpx.AsyncClient]:
    """An HTTP client that calls `app` in process."""
    transport = httpx.ASGITransport(app=app)
    async with httpx.AsyncClient(transport=transport, base_url="http://testserver") as http:
        yield http


@pytest.fixture
async def client(app: FastAPI) -> AsyncIterator[httpx.AsyncClient]:
    async with client_for(app) as http:
        yield http


@asynccontextmanager
async def second_app(app: FastAPI, **overrides: object) -> AsyncIterator[FastAPI]:
    """Another app, started, on `app`'s database (as a second server would be), with
    settings `overrides`."""
    first = runtime_of(app).settings
    shared = {"database_url": first.database_url, "bus_url": first.bus_url}
    other = create_app(make_settings(first.data_dir, **(shared | overrides)))
    async with other.router.lifespan_context(other):
        yield other


@dataclass
class Actor:
    """A user with a bearer token, ready to call the API."""

    user: User
    token: str
    password: str

    @property
    def headers(self) -> dict[str, str]:
        return {"Authorization": f"Bearer {self.token}"}

    @property
    def id(self) -> int:
        return self.user.id


MakeActor = Callable[..., Awaitable[Actor]]


@pytest.fixture
def make_actor(app: FastAPI) -> MakeActor:
    """`await make_actor("teacher", school_id=1, username=...)` -> Actor with a token."""
    counter = 0

    async def make(
        role: str | Role,
        *,
        school_id: int = 1,
        username: str | None = None,
        may_own_rovers: bool = False,
    ) -> Actor:
        nonlocal counter
        counter += 1
        name = username or f"{Role(role).value}{counter}"
        password = f"pw-{name}-secret"
        async with runtime_of(app).db.transaction() as session:
            user = await create_user(
                session,
                runtime_of(app).hasher,
                None,
                UserCreate(
                    username=name,
                    password=password,
                    role=Role(role),
                    school_id=school_id,
                    may_own_rovers=may_own_rovers,
                ),
            )
            token = await issue_api_token(session, runtime_of(app).settings, user)
        return Actor(user=user, token=token, password=password)

    return make


@contextmanager
def statements_run(app: FastAPI) -> Iterator[list[str]]:
    """The SQL statements `app` runs through its engine inside the block."""
    seen: list[str] = []

    def note(_conn: object, _cursor: object, statement: str, *_args: object) -> None:
        seen.append(statement)

    engine = runtime_of(app).db.engine.sync_engine
    event.listen(engine, "before_cursor_execute", note)
    try:
        yield seen
    finally:
        event.remove(engine, "before_cursor_execute", note)


def write_elsewhere(app: FastAPI, sql: str, *params: object) -> None:
    """Writes `app`'s database file as another process would, behind the app's back."""
    with sqlite3.connect(runtime_of(app).settings.data_dir / "marsyard.db") as other_process:
        other_process.execute(sql, params)


def revoke_tokens_elsewhere(app: FastAPI, user_id: int) -> None:
    """Revokes `user_id`'s bearer tokens as another process would (the command line, say)."""
    now = dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M:%S.%f")
    write_elsewhere(app, "UPDATE api_tokens SET revoked_at = ? WHERE user_id = ?", now, user_id)
