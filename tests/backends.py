"""Which database and bus the shared server fixtures give a test: `pytest --backend=...`.

- `embedded` (the default): each test on its own copy of a migrated SQLite file, the
  in-process bus, one process: what `make demo` runs.
- `postgres-redis`: each test on its own PostgreSQL database (cloned from a migrated template
  database, `CREATE DATABASE ... TEMPLATE`), and the Redis bus, as one process of a cluster
  runs (leases, forwarding, broadcast revocations). Each test worker starts one private
  PostgreSQL (tests/server/postgres) and one `redis-server` (below) for its whole session.

Only tests marked `backends` (they read and write the database through the app, never the
SQLite file behind its back) run on `postgres-redis`; the others are deselected there.
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from sqlalchemy.engine import make_url

EMBEDDED = "embedded"
POSTGRES_REDIS = "postgres-redis"
BACKENDS = (EMBEDDED, POSTGRES_REDIS)
MARKER = "backends"


def start_on_free_port(
    command: Callable[[int], list[str]],
    ready: Callable[[int], bool],
    what: str,
    *,
    within_s: float = 90.0,
    attempts: int = 3,
) -> tuple[subprocess.Popen[bytes], int]:
    """A server `command(port)` on a free loopback port, once `ready(port)`; its process and
    port. If the port was taken between picking and binding it, the server exits and another
    port is tried; any other failure raises, with the server's output."""
    from tests.server.live import free_port

    output = ""
    for _attempt in range(attempts):
        port = free_port()
        server = subprocess.Popen(command(port), stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + within_s
        while server.poll() is None and time.monotonic() < deadline:
            if ready(port):
                return server, port
            time.sleep(0.1)
        if server.poll() is None:
            server.kill()
        server.wait()
        output = server.stdout.read().decode() if server.stdout else ""
        if not any(sign in output for sign in ("could not bind", "already in use")):
            break
    raise RuntimeError(f"{what} did not start:\n{output}")


def stop(server: subprocess.Popen[bytes]) -> None:
    """Ask the server to stop (SIGTERM); kill it if it has not within 20 s."""
    server.terminate()
    try:
        server.wait(timeout=20)
    except subprocess.TimeoutExpired:
        server.kill()
        server.wait()


@contextmanager
def running_redis(binary: str) -> Iterator[str]:
    """`binary` (a redis-server) on a free loopback port with a data folder of its own and
    nothing saved; its URL. Stopped and deleted on leaving."""
    import redis

    def ready(port: int) -> bool:
        try:
            return bool(redis.Redis(host="127.0.0.1", port=port).ping())
        except redis.ConnectionError:
            return False

    root = Path(tempfile.mkdtemp(prefix="marsyard-redis-"))
    command = [binary, "--bind", "127.0.0.1", "--dir", str(root), "--save", ""]
    command += ["--appendonly", "no", "--daemonize", "no"]
    try:
        server, port = start_on_free_port(
            lambda port: [*command, "--port", str(port)], ready, "redis-server", within_s=30
        )
        try:
            yield f"redis://127.0.0.1:{port}/0"
        finally:
            stop(server)
    finally:
        shutil.rmtree(root, ignore_errors=True)


def redis_binary() -> str:
    """The redis-server to start, or a skip saying what is missing."""
    binary = shutil.which("redis-server")
    if binary is None:
        pytest.skip("redis-server is not installed (apt-get install redis-server; CI does)")
    try:
        import redis  # noqa: F401
    except ImportError:
        pytest.skip("the redis package is missing (pip install -e '.[redis]'; make does)")
    return binary


class PostgresDatabases:
    """Databases on one PostgreSQL server: templates made once, and copies of them."""

    def __init__(self, server_url: str) -> None:
        self.server_url = server_url
        self._templates: set[str] = set()

    def url(self, name: str) -> str:
        return make_url(self.server_url).set(database=name).render_as_string(hide_password=False)

    def _admin(self, statement: str) -> None:
        import psycopg

        admin = make_url(self.server_url).set(drivername="postgresql", database="postgres")
        with psycopg.connect(admin.render_as_string(hide_password=False), autocommit=True) as c:
            c.execute(statement)

    def template(self, name: str, fill: Callable[[str], None]) -> str:
        """The template database `name`, made and filled by `fill(url)` on first use."""
        if name not in self._templates:
            self._admin(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')
            self._admin(f'CREATE DATABASE "{name}"')
            fill(self.url(name))
            self._templates.add(name)
        return name

    def copy(self, template: str, name: str | None = None) -> str:
        """A fresh database `name` (by default a new one) cloned from `template`; its URL."""
        name = name or f"t_{uuid.uuid4().hex[:12]}"
        self.drop(name)
        self._admin(f'CREATE DATABASE "{name}" TEMPLATE "{template}"')
        return self.url(name)

    def drop(self, name: str) -> None:
        self._admin(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


def migrated_postgres(databases: PostgresDatabases) -> str:
    """The name of a template database built by the real migrations."""
    from server.core.migrate import upgrade_to_head

    return databases.template("marsyard_migrated", upgrade_to_head)
