"""`marsyard serve --workers N`: refused, naming what is missing, without PostgreSQL and Redis;
on them, N processes serve one port."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from tests.server.live import free_port

MARSYARD = [sys.executable, "-m", "server.cli"]


def _env(data_dir: Path, **values: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("MARSYARD_")}
    env.update(MARSYARD_DATA_DIR=str(data_dir), **values)
    return env


@pytest.mark.slow
def test_workers_on_sqlite_are_refused_naming_what_is_needed(tmp_path: Path) -> None:
    refused = subprocess.run(
        [*MARSYARD, "serve", "--workers", "3", "--port", str(free_port())],
        env=_env(tmp_path),
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert refused.returncode != 0
    assert "--workers 3" in refused.stderr and "PostgreSQL" in refused.stderr


@pytest.mark.slow
def test_workers_on_postgres_without_redis_are_refused(tmp_path: Path) -> None:
    url = "postgresql+asyncpg://nobody@127.0.0.1:1/none"
    refused = subprocess.run(
        [*MARSYARD, "serve", "--workers", "2", "--port", str(free_port())],
        env=_env(tmp_path, MARSYARD_DATABASE_URL=url),
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert refused.returncode != 0 and "MARSYARD_BUS_URL=redis://" in refused.stderr


@pytest.mark.slow
def test_two_workers_serve_one_port(fresh_postgres: str, redis_url: str, tmp_path: Path) -> None:
    port = free_port()
    log = tmp_path / "serve.log"
    env = _env(tmp_path, MARSYARD_DATABASE_URL=fresh_postgres, MARSYARD_BUS_URL=redis_url)
    with log.open("wb") as out:
        server = subprocess.Popen(
            [*MARSYARD, "serve", "--workers", "2", "--host", "127.0.0.1", "--port", str(port)],
            env=env,
            stdout=out,
            stderr=subprocess.STDOUT,
        )
    try:
        deadline = time.monotonic() + 240
        while "Application startup complete" not in log.read_text(errors="replace") or (
            log.read_text(errors="replace").count("Application startup complete") < 2
        ):
            assert server.poll() is None, log.read_text(errors="replace")[-3000:]
            assert time.monotonic() < deadline, log.read_text(errors="replace")[-3000:]
            time.sleep(0.2)
        assert httpx.get(f"http://127.0.0.1:{port}/healthz", timeout=10).status_code == 200
    finally:
        server.terminate()
        try:
            server.wait(timeout=30)
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait()
