"""`mount_web`: the pages served with their security and caching headers, behind the API.

Plain functions, not asyncio tests: in a worker that also drives Chromium, Playwright's sync
API owns the main thread's event loop, so each ASGI call runs in a thread of its own.
"""

from __future__ import annotations

import asyncio
import re
import shutil
import subprocess
from collections.abc import Coroutine
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, TypeVar

import httpx
import pytest
from fastapi import FastAPI
from starlette.types import Message

from server.web import CONTENT_SECURITY_POLICY, DEFAULT_WEB_DIR, WebFiles, mount_web
from tests.web.axe import ARTIFACTS
from tests.web.live import REPO

T = TypeVar("T")


def in_thread(coroutine: Coroutine[Any, Any, T]) -> T:
    with ThreadPoolExecutor(max_workers=1) as pool:
        return pool.submit(asyncio.run, coroutine).result()


def get(app: FastAPI, path: str, headers: dict[str, str] | None = None) -> httpx.Response:
    async def call() -> httpx.Response:
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(transport=transport, base_url="http://testserver") as http:
            response = await http.get(path, headers=headers)
            await response.aread()
            return response

    return in_thread(call())


@pytest.fixture
def app() -> FastAPI:
    application = FastAPI()

    @application.get("/api/ping")
    async def ping() -> dict[str, str]:
        return {"pong": "yes"}

    assert mount_web(application)
    return application


def test_the_page_is_served_at_the_root_with_a_strict_policy(app: FastAPI) -> None:
    page = get(app, "/")
    assert page.status_code == 200
    assert page.headers["content-type"].startswith("text/html")
    assert '<script type="module" src="/js/app.js">' in page.text
    policy = page.headers["content-security-policy"]
    assert policy == CONTENT_SECURITY_POLICY
    for part in ["default-src 'self'", "connect-src 'self' ws: wss:", "img-src 'self' data: blob:"]:
        assert part in policy.split("; ")
    assert page.headers["x-content-type-options"] == "nosniff"


def test_modules_are_javascript_and_revalidated_on_every_load(app: FastAPI) -> None:
    module = get(app, "/js/app.js")
    assert module.status_code == 200
    kind = module.headers["content-type"].split(";")[0]
    assert kind in {"text/javascript", "application/javascript"}
    assert module.headers["cache-control"] == "no-cache"
    # unchanged since: a cheap 304
    assert get(app, "/js/app.js", {"If-None-Match": module.headers["etag"]}).status_code == 304


def test_the_api_wins_and_unknown_paths_answer_json(app: FastAPI) -> None:
    assert get(app, "/api/ping").json() == {"pong": "yes"}
    missing = get(app, "/api/not-there")
    assert missing.status_code == 404
    assert missing.json() == {"detail": "Not Found"}


def test_a_websocket_to_no_route_is_refused() -> None:
    sent: list[Message] = []

    async def receive() -> Message:
        return {"type": "websocket.connect"}

    async def send(message: Message) -> None:
        sent.append(message)

    scope = {"type": "websocket", "path": "/ws/nowhere", "headers": [], "query_string": b""}
    in_thread(WebFiles(directory=DEFAULT_WEB_DIR, html=True)(scope, receive, send))
    assert sent == [{"type": "websocket.close", "code": 1008}]


def test_every_module_the_page_imports_is_there() -> None:
    """A module named in an import but missing would break the page only in a browser."""
    for module in DEFAULT_WEB_DIR.rglob("*.js"):
        text = module.read_text()
        for target in re.findall(r"""(?:from|import\()\s*["'](\.{1,2}/[^"']+)["']""", text):
            assert (module.parent / target).resolve().is_file(), f"{module}: {target}"


def test_a_missing_front_end_leaves_the_api_serving(tmp_path: Path) -> None:
    bare = FastAPI()
    assert not mount_web(bare, tmp_path / "nothing-here")
    assert get(bare, "/").status_code == 404


IMPORT = re.compile(r'^\s*import\s[^;]*?from\s+"(\.[^"]+)"|^\s*import\s+"(\.[^"]+)"', re.M)


def static_imports(start: Path) -> set[Path]:
    """The module and every module it imports statically, at any depth."""
    seen: set[Path] = set()
    todo = [start.resolve()]
    while todo:
        module = todo.pop()
        if module in seen:
            continue
        seen.add(module)
        for found in IMPORT.finditer(module.read_text(encoding="utf-8")):
            todo.append((module.parent / (found.group(1) or found.group(2))).resolve())
    return seen


def test_the_shell_preloads_every_module_of_the_console() -> None:
    """app.js asks for the login, home and console modules all at once while the person logs
    in: the list must be their whole import graph (beyond the shell's own), or the console
    waits for a round of imports after the login."""
    js = DEFAULT_WEB_DIR / "js"
    text = (js / "app.js").read_text(encoding="utf-8")
    listed = re.search(r"PRELOADED_MODULES = \[(.*?)\];", text, re.S)
    assert listed is not None
    preloaded = {(js / name).resolve() for name in re.findall(r'"([^"]+)"', listed.group(1))}
    views = ("login.js", "home.js", "run.js")
    needed = set().union(*(static_imports(js / "views" / view) for view in views))
    needed -= static_imports(js / "app.js")
    assert preloaded == needed, {
        "missing": sorted(str(p.relative_to(js)) for p in needed - preloaded),
        "not needed": sorted(str(p.relative_to(js)) for p in preloaded - needed),
    }


def test_the_screenshots_folder_is_ignored_by_git() -> None:
    """The browser tests write their screenshots to artifacts/screenshots/ (CI keeps them):
    never committed by accident."""
    if shutil.which("git") is None or not (REPO / ".git").exists():
        pytest.skip("not a git checkout")
    if not ARTIFACTS.is_relative_to(REPO):
        pytest.skip(f"MARSYARD_ARTIFACTS moved the screenshots out of the checkout: {ARTIFACTS}")
    shot = ARTIFACTS / "console-phone.png"
    ignored = subprocess.run(
        ["git", "check-ignore", "-q", str(shot.relative_to(REPO))], cwd=REPO, check=False
    )
    assert ignored.returncode == 0, f"{shot} is not ignored by git"
