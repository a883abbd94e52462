"""Fixtures shared by the whole suite."""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest
from hypothesis import HealthCheck, settings

from tests.backends import (
    BACKENDS,
    EMBEDDED,
    MARKER,
    PostgresDatabases,
    redis_binary,
    running_redis,
)

# the tests build their own settings; nothing from the developer's environment leaks in
for _name in list(os.environ):
    if _name.startswith("MARSYARD_"):
        del os.environ[_name]

# Property tests: no per-example deadline and no "too slow" health check (on the shared CI
# machine an example may take a second for reasons that are not the code's), one fixed
# sequence of examples per test (CI runs once: a run must say what the last one said), and
# no example database written into the checkout.
settings.register_profile(
    "suite",
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile("suite")


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--backend",
        choices=BACKENDS,
        default=EMBEDDED,
        help="the database and bus of the shared server fixtures (tests/backends.py); "
        f"on anything but {EMBEDDED}, only the tests marked `{MARKER}` run",
    )


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers",
        f"{MARKER}: passes on every --backend (PostgreSQL and the Redis bus too)",
    )


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    run_long_modules_first(items)
    if config.getoption("--backend") == EMBEDDED:
        return
    kept = [item for item in items if item.get_closest_marker(MARKER)]
    dropped = [item for item in items if not item.get_closest_marker(MARKER)]
    if dropped:
        config.hook.pytest_deselected(items=dropped)
        items[:] = kept


def run_long_modules_first(items: list[pytest.Item]) -> None:
    """Moves the modules with a slow or browser test to the front, each module's tests kept
    together and in order (its module fixtures are set up once). pytest-xdist hands tests out
    in this order, so the long ones start early on both workers and the short ones fill the
    end, instead of one worker finishing a browser module alone while the other waits."""

    def long(item: pytest.Item) -> bool:
        return item.get_closest_marker("slow") is not None or "browser" in item.fixturenames

    long_modules = {item.nodeid.split("::")[0] for item in items if long(item)}
    items.sort(key=lambda item: item.nodeid.split("::")[0] not in long_modules)


@pytest.fixture(scope="session")
def backend(request: pytest.FixtureRequest) -> str:
    """The --backend this run gives the server fixtures."""
    return str(request.config.getoption("--backend"))


@pytest.fixture(scope="session")
def redis_url() -> Iterator[str]:
    """A private redis-server for this test process (skips, saying why, where missing)."""
    with running_redis(redis_binary()) as url:
        yield url


@pytest.fixture(scope="session")
def postgres_url() -> Iterator[str]:
    """A private PostgreSQL server for this test process (skips, saying why, where missing)."""
    from tests.server.postgres.conftest import _as_postgres_user, _postgres_bin, running_postgres

    bindir = _postgres_bin()
    if bindir is None:
        pytest.skip("PostgreSQL server binaries (initdb, postgres) are not installed")
    with running_postgres(bindir, _as_postgres_user(), []) as url:
        yield url


@pytest.fixture(scope="session")
def postgres_databases(postgres_url: str) -> PostgresDatabases:
    return PostgresDatabases(postgres_url)
