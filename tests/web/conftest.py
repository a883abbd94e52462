"""Browser-test fixtures: one real server and one Chromium per test worker, seeded users.

Each test gets a fresh browser context (cookies and storage of its own), optionally starting
from a saved login, so tests do not see each other's sessions.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from playwright.sync_api import Browser, BrowserContext, Page, Playwright, sync_playwright

from tests.web.console_support import World, make_world
from tests.web.live import LiveServer, start_server
from tests.web.support import CHROMIUM, CHROMIUM_ARGS, TIMEOUT_MS, Person, save_login_state

__all__ = ["Person"]  # imported from here by the test modules

TEACHER = ("ms-rivera", "teacher-pass-1")
ADMIN = ("ada-admin", "admin-pass-12")


@pytest.fixture(scope="session")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    data_dir = tmp_path_factory.mktemp("webdata")
    live = start_server(data_dir)
    try:
        # the first teacher comes from the command line, as on a fresh installation
        live.cli(
            "user", "create", "--username", TEACHER[0], "--role", "teacher",
            "--display-name", "Ms Rivera", stdin=f"{TEACHER[1]}\n",
        )  # fmt: skip
        yield live
    finally:
        live.stop()


# Per module, not per session: while Playwright's sync API is open it holds a running
# asyncio loop in the main thread, and the asyncio tests a worker runs next would fail.
@pytest.fixture(scope="module")
def playwright() -> Iterator[Playwright]:
    if not CHROMIUM.exists():
        pytest.skip(f"{CHROMIUM} is missing")
    with sync_playwright() as p:
        yield p


@pytest.fixture(scope="module")
def browser(playwright: Playwright) -> Iterator[Browser]:
    chromium = playwright.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
    yield chromium
    chromium.close()


@pytest.fixture(scope="session")
def unique() -> Callable[[str], str]:
    """`unique("rover")` -> "rover-1", "rover-2", ...: names never repeat on one server."""
    counter = itertools.count(1)
    return lambda prefix: f"{prefix}-{next(counter)}"


@pytest.fixture(scope="session")
def teacher(server: LiveServer) -> Person:
    me = server.api(*TEACHER).get("/api/me").json()
    return Person(TEACHER[0], TEACHER[1], me["id"])


@pytest.fixture(scope="session")
def teacher_api(server: LiveServer) -> httpx.Client:
    return server.api(*TEACHER)


@pytest.fixture(scope="session")
def admin(server: LiveServer) -> Person:
    """The administrator, made from the command line (the API makes no admin) once per
    worker: a `marsyard` process is seconds of CPU, so the modules that need one share it."""
    server.cli(
        "user", "create", "--username", ADMIN[0], "--role", "admin",
        "--display-name", "Ada Admin", stdin=f"{ADMIN[1]}\n",
    )  # fmt: skip
    me = server.api(*ADMIN).get("/api/me").json()
    return Person(ADMIN[0], ADMIN[1], me["id"])


@pytest.fixture(scope="session")
def admin_api(server: LiveServer, admin: Person) -> httpx.Client:
    return server.api(admin.username, admin.password)


@pytest.fixture(scope="module")
def admin_state(
    browser: Browser, server: LiveServer, admin: Person, tmp_path_factory: pytest.TempPathFactory
) -> Path:
    """The administrator logged in once per module; contexts start from this saved state."""
    path = tmp_path_factory.mktemp("state") / "admin.json"
    return save_login_state(browser, server.url, admin.username, admin.password, path)


@pytest.fixture(scope="session")
def make_student(teacher_api: httpx.Client, unique: Callable[[str], str]) -> Callable[..., Person]:
    """Students created by the teacher through the API."""

    def make(**extra: Any) -> Person:
        username = unique("student")
        password = f"pw-{username}-secret"
        answer = teacher_api.post(
            "/api/users",
            json={"username": username, "password": password, "role": "student", **extra},
        )
        assert answer.status_code == 201, answer.text
        return Person(username, password, answer.json()["id"])

    return make


@pytest.fixture(scope="module")
def teacher_state(
    browser: Browser, server: LiveServer, tmp_path_factory: pytest.TempPathFactory
) -> Path:
    """The teacher logged in once per module; contexts start from this saved state."""
    path = tmp_path_factory.mktemp("state") / "teacher.json"
    return save_login_state(browser, server.url, *TEACHER, path)


@pytest.fixture(scope="module")
def world(
    teacher_api: httpx.Client,
    make_student: Callable[..., Person],
    unique: Callable[[str], str],
    request: pytest.FixtureRequest,
) -> World:
    """The module's student (named by the module's `STUDENT_NAME`) in a class of their own,
    and the mini yard: what the console's tests drive in."""
    name = getattr(request.module, "STUDENT_NAME", "Sally Ride")
    return make_world(teacher_api, make_student(display_name=name), unique)


@pytest.fixture(scope="module")
def student_state(
    browser: Browser, server: LiveServer, world: World, tmp_path_factory: pytest.TempPathFactory
) -> Path:
    """The module's student logged in once; contexts start from this saved state."""
    path = tmp_path_factory.mktemp("state") / "student.json"
    return save_login_state(
        browser, server.url, world.student.username, world.student.password, path
    )


@pytest.fixture
def open_page(browser: Browser, server: LiveServer) -> Iterator[Callable[..., Page]]:
    """`open_page(state=None)` -> a page in a fresh context on the server; uncaught script
    errors in any of them fail the test."""
    contexts: list[BrowserContext] = []
    errors: list[str] = []

    def open_(state: Path | None = None, **options: Any) -> Page:
        context = browser.new_context(
            base_url=server.url,
            storage_state=state,
            viewport={"width": 1280, "height": 900},
            **options,
        )
        context.set_default_timeout(TIMEOUT_MS)
        contexts.append(context)
        page = context.new_page()
        page.on("pageerror", lambda error: errors.append(str(error)))
        return page

    yield open_
    for context in contexts:
        context.close()
    assert not errors, f"uncaught errors in the page: {errors}"
