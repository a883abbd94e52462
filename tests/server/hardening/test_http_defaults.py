"""Bodies are limited before they are read; production answers carry safe defaults."""

from __future__ import annotations

import logging
import os
import shutil
import socket
import stat
from collections.abc import AsyncIterator, Iterator
from pathlib import Path

import httpx
import pytest
import websockets
import websockets.sync.client as ws
from fastapi import FastAPI

from server.app import create_app
from server.cli import _migrate
from server.runtime import runtime_of
from tests.server.conftest import MakeActor, client_for, make_settings
from tests.server.live import live_server

SECRET = "s" * 40


@pytest.fixture
async def production(tmp_path: Path, migrated_template: Path) -> AsyncIterator[FastAPI]:
    data_dir = tmp_path / "prod"
    data_dir.mkdir()
    shutil.copy(migrated_template, data_dir / "marsyard.db")
    application = create_app(make_settings(data_dir, environment="production", secret_key=SECRET))
    async with application.router.lifespan_context(application):
        yield application


def test_a_huge_login_body_is_refused_with_413_before_it_is_sent(app: FastAPI) -> None:
    with live_server(app) as url:
        port = int(url.rsplit(":", 1)[1])
        # the body never comes: an answer at all means it was refused before being read (a
        # server waiting for it would hang until this timeout)
        with socket.create_connection(("127.0.0.1", port), timeout=60) as sock:
            sock.sendall(
                b"POST /api/auth/login HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
                b'Content-Length: 300000000\r\n\r\n{"username": "'
            )
            answer = sock.recv(4096)
            assert answer.startswith(b"HTTP/1.1 413"), answer[:80]


def test_a_chunked_body_is_cut_off_at_the_limit(app: FastAPI) -> None:
    def endless() -> Iterator[bytes]:
        yield b'{"username": "'
        for _ in range(10_000):
            yield b"a" * 65536

    with live_server(app) as url:
        reply = httpx.post(f"{url}/api/auth/login", content=endless(), timeout=60)
    assert reply.status_code == 413
    assert "larger than" in reply.json()["detail"]


async def test_a_refused_body_is_counted_with_its_413(client: httpx.AsyncClient) -> None:
    """Refused before routing (its Content-Length: no route matched yet) or once a chunked
    body passed the limit (its route's own answer to the cut-off body is never sent): each
    counted as the 413 the client got."""

    async def chunked() -> AsyncIterator[bytes]:
        for _ in range(5):
            yield b"a" * 65536

    json_body = {"content-type": "application/json"}
    declared = await client.post("/api/auth/login", content=b"a" * 300_000, headers=json_body)
    cut_off = await client.post("/api/auth/login", content=chunked(), headers=json_body)
    assert declared.status_code == cut_off.status_code == 413
    counted = (await client.get("/metrics")).text
    for route in ("unmatched", "/api/auth/login"):
        labels = f'method="POST",route="{route}"'
        assert f'marsyard_http_requests_total{{{labels},status="413"}} 1.0' in counted
        assert f"marsyard_http_request_duration_seconds_count{{{labels}}} 1.0" in counted
    assert 'status="400"' not in counted  # (what the route made of the cut-off body)


async def test_small_bodies_still_work(client: httpx.AsyncClient, make_actor: MakeActor) -> None:
    student = await make_actor("student")
    reply = await client.post(
        "/api/auth/login", json={"username": student.user.username, "password": student.password}
    )
    assert reply.status_code == 200


async def test_production_defaults(production: FastAPI, make_actor: MakeActor) -> None:
    del make_actor  # the fixture's app is the test app; production has its own users below
    from server.accounts.models import Role
    from server.accounts.schemas import UserCreate
    from server.accounts.service import create_user

    async with runtime_of(production).db.transaction() as session:
        await create_user(
            session,
            runtime_of(production).hasher,
            None,
            UserCreate(username="prod-student", password="a-long-password", role=Role.student),
        )
    async with client_for(production) as client:
        assert (await client.get("/api/docs")).status_code == 404
        assert (await client.get("/api/openapi.json")).status_code == 404
        assert (await client.get("/metrics")).status_code == 404
        login = await client.post(
            "/api/auth/login", json={"username": "prod-student", "password": "a-long-password"}
        )
        assert login.status_code == 200
        assert "secure" in login.headers["set-cookie"].lower()
        assert login.headers["cache-control"] == "no-store"
        token = await client.post(
            "/api/auth/token", data={"username": "prod-student", "password": "a-long-password"}
        )
        assert token.headers["cache-control"] == "no-store"
        for path in ("/healthz", "/api/me", "/", "/api/missions"):
            assert (await client.get(path)).headers["x-content-type-options"] == "nosniff"


async def test_docs_and_metrics_behind_a_login_when_set(
    tmp_path: Path, migrated_template: Path
) -> None:
    data_dir = tmp_path / "login"
    data_dir.mkdir()
    shutil.copy(migrated_template, data_dir / "marsyard.db")
    settings = make_settings(
        data_dir,
        environment="production",
        secret_key=SECRET,
        api_docs="login",
        metrics_access="login",
    )
    application = create_app(settings)
    async with application.router.lifespan_context(application), client_for(application) as c:
        assert (await c.get("/api/openapi.json")).status_code == 401
        assert (await c.get("/metrics")).status_code == 401


def test_data_dir_and_database_are_created_for_their_owner_only(tmp_path: Path) -> None:
    settings = make_settings(tmp_path / "new" / "data")
    old = os.umask(0o022)
    try:
        _migrate(settings)
    finally:
        os.umask(old)
    assert stat.S_IMODE(os.stat(settings.data_dir).st_mode) == 0o700
    assert stat.S_IMODE(os.stat(settings.data_dir / "marsyard.db").st_mode) == 0o600


def test_no_token_reaches_the_access_log(app: FastAPI, make_actor: MakeActor) -> None:
    records: list[str] = []

    class Keep(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            records.append(self.format(record))

    handler = Keep()
    loggers = [logging.getLogger(n) for n in ("uvicorn.access", "uvicorn.error")]
    levels = [logger.level for logger in loggers]
    secret = "tok-" + "q" * 40
    try:
        with live_server(app) as url:
            for logger in loggers:  # after uvicorn configured them (to warning)
                logger.addHandler(handler)
                logger.setLevel(logging.INFO)
            httpx.get(f"{url}/api/me?token={secret}")
            httpx.get(f"{url}/api/me", headers={"Authorization": f"Bearer {secret}"})
            # a websocket refused: uvicorn logs its path too
            with pytest.raises(websockets.exceptions.InvalidStatus):
                ws.connect(url.replace("http", "ws") + f"/ws/rover?token={secret}").close()
    finally:
        for logger, level in zip(loggers, levels, strict=True):
            logger.removeHandler(handler)
            logger.setLevel(level)
    assert any("/api/me" in line for line in records)
    assert not [line for line in records if secret in line]
