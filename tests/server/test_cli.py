"""The command line a yard administrator uses: migrate, user create, serve."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import httpx
import pytest

from tests.server.live import free_port, listens_on

MARSYARD = [sys.executable, "-m", "server.cli"]


def _env(data_dir: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("MARSYARD_")}
    env.update(
        MARSYARD_DATA_DIR=str(data_dir),
        MARSYARD_ARGON2_MEMORY_KIB="64",
        MARSYARD_ARGON2_TIME_COST="1",
    )
    return env


def _run(data_dir: Path, *args: str, stdin: str = "") -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*MARSYARD, *args],
        input=stdin,
        capture_output=True,
        text=True,
        env=_env(data_dir),
        timeout=120,
        check=False,
    )


@contextmanager
def serving(data_dir: Path, *args: str) -> Iterator[tuple[str, subprocess.Popen[str]]]:
    process, url = _start_serving(data_dir, *args)
    try:
        yield url, process
    finally:
        process.terminate()
        try:
            process.wait(timeout=15)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def _start_serving(
    data_dir: Path, *args: str, attempts: int = 3
) -> tuple[subprocess.Popen[str], str]:
    """The server up on a free port. The port is picked before the server binds it, so another
    test may take it meanwhile: then another port is tried."""
    for _attempt in range(attempts):
        port = free_port()
        process = subprocess.Popen(
            [*MARSYARD, *args, "--host", "127.0.0.1", "--port", str(port)],
            env=_env(data_dir),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        url = f"http://127.0.0.1:{port}"
        deadline = time.monotonic() + 150  # an import of the whole server is slow under load
        while process.poll() is None:
            try:
                answered = httpx.get(f"{url}/healthz", timeout=1).status_code == 200
                if answered and listens_on(process.pid, port):  # not another test's server
                    return process, url
            except httpx.TransportError:
                pass
            if time.monotonic() > deadline:
                process.kill()
                process.wait()
                raise AssertionError("server did not come up in 150 s")
            time.sleep(0.1)
        stderr = process.stderr.read() if process.stderr else ""
        if "address already in use" not in stderr.lower():
            raise AssertionError(f"server exited: {stderr}")
    raise AssertionError(f"server found no free port in {attempts} attempts")


@pytest.mark.slow
def test_user_create_reads_password_from_stdin(tmp_path: Path) -> None:
    made = _run(
        tmp_path,
        "user",
        "create",
        "--username",
        "root",
        "--role",
        "admin",
        stdin="a-long-password\n",
    )
    assert made.returncode == 0, made.stderr
    assert "created admin root" in made.stdout
    again = _run(
        tmp_path,
        "user",
        "create",
        "--username",
        "root",
        "--role",
        "admin",
        stdin="a-long-password\n",
    )
    assert again.returncode != 0
    assert "Username already exists" in again.stderr


@pytest.mark.slow
def test_user_create_bad_input_is_named(tmp_path: Path) -> None:
    short = _run(
        tmp_path, "user", "create", "--username", "shorty", "--role", "teacher", stdin="abc\n"
    )
    assert short.returncode != 0 and "password" in short.stderr
    role = _run(
        tmp_path, "user", "create", "--username", "someone", "--role", "pilot", stdin="x" * 10
    )
    assert role.returncode != 0 and "--role" in role.stderr


@pytest.mark.slow
def test_migrate_is_idempotent(tmp_path: Path) -> None:
    for _ in range(2):
        done = _run(tmp_path, "migrate")
        assert done.returncode == 0, done.stderr
        assert "database at head" in done.stdout
    assert (tmp_path / "marsyard.db").exists()


def test_bad_settings_fail_with_a_clear_message(tmp_path: Path) -> None:
    env = _env(tmp_path) | {"MARSYARD_ENVIRONMENT": "production"}
    done = subprocess.run(
        [*MARSYARD, "migrate"], capture_output=True, text=True, env=env, timeout=60, check=False
    )
    assert done.returncode != 0
    assert "MARSYARD_SECRET_KEY" in done.stderr
    assert "Traceback" not in done.stderr


@pytest.mark.slow
def test_serve_migrates_and_answers(tmp_path: Path) -> None:
    assert (
        _run(
            tmp_path,
            "user",
            "create",
            "--username",
            "root",
            "--role",
            "admin",
            stdin="a-long-password\n",
        ).returncode
        == 0
    )
    with serving(tmp_path, "serve") as (url, _):
        token = httpx.post(
            f"{url}/api/auth/token", data={"username": "root", "password": "a-long-password"}
        )
        assert token.status_code == 200
        me = httpx.get(
            f"{url}/api/me", headers={"Authorization": f"Bearer {token.json()['access_token']}"}
        )
        assert me.json()["role"] == "admin"
        metrics = httpx.get(f"{url}/metrics").text
        assert 'marsyard_logins_total{kind="token",result="ok"} 1.0' in metrics
        assert (
            'marsyard_http_requests_total{method="GET",route="/api/me",status="200"} 1.0' in metrics
        )
        assert "marsyard_http_request_duration_seconds_bucket" in metrics
        schema = httpx.get(f"{url}/api/openapi.json").json()
        assert "/api/auth/token" in schema["paths"]
