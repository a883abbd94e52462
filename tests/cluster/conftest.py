"""Real backplanes for the many-process tests: Debian's `redis-server` on a free port with
its own data folder, and the PostgreSQL of `tests/server/postgres` (one database per test);
both session fixtures (`redis_url`, `postgres_url`) are in tests/conftest.py.

Where `redis-server` is not installed the tests skip, saying so; CI installs it.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import subprocess
import sys
import time
import uuid
from collections.abc import AsyncIterator, Awaitable, Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
import pytest
from sqlalchemy.engine import make_url

from server.link.hub import Hub
from server.runtime import runtime_of
from tests.backends import PostgresDatabases, migrated_postgres, running_redis
from tests.server.conftest import make_settings
from tests.server.link.conftest import ThreadServer, World, build_world, link_app
from tests.server.live import free_port

__all__ = ["running_redis"]


@pytest.fixture
def fresh_postgres(postgres_url: str) -> Iterator[str]:
    """A database of its own on the session's PostgreSQL, empty, dropped after the test."""
    import psycopg

    name = f"t_{uuid.uuid4().hex[:12]}"
    admin = make_url(postgres_url).set(drivername="postgresql", database="postgres")
    dsn = admin.render_as_string(hide_password=False)
    with psycopg.connect(dsn, autocommit=True) as conn:
        conn.execute(f'CREATE DATABASE "{name}"')
    try:
        yield make_url(postgres_url).set(database=name).render_as_string(hide_password=False)
    finally:
        with psycopg.connect(dsn, autocommit=True) as conn:
            conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


@pytest.fixture
def migrated_postgres_db(postgres_databases: PostgresDatabases) -> Iterator[str]:
    """A database of its own at the migrations' head, dropped after the test: a clone of the
    session's migrated template (`CREATE DATABASE ... TEMPLATE`), so the migrations run once
    per test process, not once per test."""
    name = f"t_{uuid.uuid4().hex[:12]}"
    url = postgres_databases.copy(migrated_postgres(postgres_databases), name)
    try:
        yield url
    finally:
        postgres_databases.drop(name)


async def wait_for(
    condition: Callable[[], bool], within_s: float = 20.0, what: str = "the condition"
) -> None:
    """Polls `condition()` until true; fails naming `what` after `within_s`."""
    deadline = time.monotonic() + within_s
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"{what} did not happen within {within_s} s")
        await asyncio.sleep(0.02)


MARSYARD = [sys.executable, "-m", "server.cli"]


@dataclass
class Process:
    """One `marsyard serve` of the cluster."""

    port: int
    popen: subprocess.Popen[bytes]
    log: Path

    @property
    def http(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def ws(self, path: str) -> str:
        return f"ws://127.0.0.1:{self.port}{path}"

    def output(self) -> str:
        return self.log.read_text(errors="replace")[-4000:]


@dataclass
class Cluster:
    world: World
    processes: list[Process] = field(default_factory=list)


def _serve(env: dict[str, str], folder: Path, index: int) -> Process:
    port = free_port()
    log = folder / f"serve-{index}.log"
    with log.open("wb") as out:
        popen = subprocess.Popen(
            [*MARSYARD, "serve", "--host", "127.0.0.1", "--port", str(port)],
            env=env,
            stdout=out,
            stderr=subprocess.STDOUT,
        )
    return Process(port, popen, log)


def _wait_healthy(process: Process, within_s: float = 240.0) -> None:
    deadline = time.monotonic() + within_s
    while True:
        if process.popen.poll() is not None:
            raise AssertionError(f"marsyard serve exited:\n{process.output()}")
        try:
            if httpx.get(f"{process.http}/healthz", timeout=2).status_code == 200:
                return
        except httpx.TransportError:
            pass
        if time.monotonic() > deadline:
            raise AssertionError(f"marsyard serve did not come up:\n{process.output()}")
        time.sleep(0.1)


def stop(process: Process) -> None:
    if process.popen.poll() is None:
        process.popen.terminate()
        try:
            process.popen.wait(timeout=20)
        except subprocess.TimeoutExpired:
            process.popen.kill()
            process.popen.wait()


@pytest.fixture
async def cluster_factory(
    migrated_postgres_db: str, redis_url: str, tmp_path: Path
) -> AsyncIterator[Callable[..., Awaitable[Cluster]]]:
    """`await cluster_factory(env={...}, **mission_fields)`: three `marsyard serve` on one
    PostgreSQL database and one Redis, a world (school, run, rover) in it."""
    made: list[Cluster] = []

    async def make(env: dict[str, str] | None = None, **mission: Any) -> Cluster:
        data_dir = tmp_path / "data"
        data_dir.mkdir()
        settings = make_settings(data_dir, database_url=migrated_postgres_db)
        world = await build_world(settings, **mission)
        environment = {k: v for k, v in os.environ.items() if not k.startswith("MARSYARD_")}
        environment.update(
            MARSYARD_DATA_DIR=str(data_dir),
            MARSYARD_DATABASE_URL=migrated_postgres_db,
            MARSYARD_BUS_URL=redis_url,
            MARSYARD_ARGON2_MEMORY_KIB="64",
            MARSYARD_ARGON2_TIME_COST="1",
            # only a broadcast, not the periodic re-check, closes a revoked socket in a test
            MARSYARD_LINK_RECHECK_S="600",
        )
        environment.update(env or {})
        cluster = Cluster(world)
        made.append(cluster)
        for index in range(3):
            cluster.processes.append(_serve(environment, tmp_path, index + 1))
        for process in cluster.processes:
            await asyncio.to_thread(_wait_healthy, process)
        return cluster

    try:
        yield make
    finally:
        for cluster in made:
            for process in cluster.processes:
                stop(process)


@pytest.fixture
async def cluster(cluster_factory: Callable[..., Awaitable[Cluster]]) -> Cluster:
    return await cluster_factory()


@pytest.fixture
def process_settings(
    migrated_postgres_db: str, redis_url: str, tmp_path: Path
) -> Callable[[str], Any]:
    """`process_settings(name)` -> settings of one in-thread server process on the shared
    (migrated) PostgreSQL database and Redis bus, with a data folder of its own."""

    def settings(name: str) -> Any:
        data_dir = tmp_path / name
        data_dir.mkdir()
        return make_settings(data_dir, database_url=migrated_postgres_db, bus_url=redis_url)

    return settings


@pytest.fixture
def two_processes(
    process_settings: Callable[[str], Any],
) -> Callable[..., contextlib.AbstractAsyncContextManager[tuple[World, list[int], list[Hub]]]]:
    """`async with two_processes(**delays) as (world, ports, hubs)`: the link world (its
    mission's delays as given) served by two in-thread server processes on the shared
    PostgreSQL and Redis, stopped at the end."""

    @contextlib.asynccontextmanager
    async def serve(**delays: float) -> AsyncIterator[tuple[World, list[int], list[Hub]]]:
        world = await build_world(process_settings("world"), **delays)
        servers = [ThreadServer(link_app(process_settings(name))) for name in ("first", "second")]
        ports: list[int] = []
        try:
            for server in servers:
                ports.append(await asyncio.to_thread(server.start))
            yield world, ports, [runtime_of(server.app).hub for server in servers]
        finally:
            for server in servers[: len(ports)]:
                await asyncio.to_thread(server.stop)

    return serve
