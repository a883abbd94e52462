"""The real server for the browser tests: `marsyard serve` in a subprocess on a free port.

Its database lives in a temporary data folder; users and domain objects are seeded through
the command line and the REST API, as an administrator or a teacher would.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
import pytest

from tests.server.live import free_port, listens_on

MARSYARD = [sys.executable, "-m", "server.cli"]
REPO = Path(__file__).resolve().parents[2]
# generous: the machine is shared, and an import of the whole server is slow under load
STARTUP_TIMEOUT_S = 150.0


def server_env(data_dir: Path, port: int) -> dict[str, str]:
    """The server's settings: this data folder, cheap hashing, this page's origin allowed."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("MARSYARD_")}
    env.update(
        MARSYARD_ENVIRONMENT="test",
        MARSYARD_DATA_DIR=str(data_dir),
        MARSYARD_ARGON2_MEMORY_KIB="64",
        MARSYARD_ARGON2_TIME_COST="1",
        MARSYARD_SQLITE_SYNCHRONOUS="NORMAL",
        MARSYARD_ALLOWED_ORIGINS=json.dumps([f"http://127.0.0.1:{port}"]),
        MARSYARD_PUBLIC_URL=f"http://127.0.0.1:{port}",
    )
    return env


@dataclass
class LiveServer:
    """A running `marsyard serve`; `cli()` runs other `marsyard` commands on its data."""

    url: str
    data_dir: Path
    env: dict[str, str]
    process: subprocess.Popen[bytes]
    stderr_path: Path
    _clients: list[httpx.Client] = field(default_factory=list)

    def cli(self, *args: str, stdin: str = "") -> str:
        done = subprocess.run(
            [*MARSYARD, *args],
            input=stdin,
            capture_output=True,
            text=True,
            env=self.env,
            cwd=REPO,
            timeout=120,
            check=False,
        )
        assert done.returncode == 0, f"marsyard {' '.join(args)} failed:\n{done.stderr}"
        return done.stdout

    def api(self, username: str, password: str) -> httpx.Client:
        """An API client with a bearer token of this user."""
        answer = httpx.post(
            f"{self.url}/api/auth/token", data={"username": username, "password": password}
        )
        assert answer.status_code == 200, answer.text
        client = httpx.Client(
            base_url=self.url,
            headers={"Authorization": f"Bearer {answer.json()['access_token']}"},
            timeout=30,
        )
        self._clients.append(client)
        return client

    def stderr(self) -> str:
        return self.stderr_path.read_text(errors="replace")

    def stop(self) -> None:
        for client in self._clients:
            client.close()
        self.process.terminate()
        try:
            self.process.wait(timeout=15)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()


def server_routes() -> set[str]:
    """Paths of the app's HTTP and websocket routes: the engineers land theirs one by one."""
    from server.app import create_app
    from server.core.settings import Settings

    def walk(routes: list[Any], prefix: str) -> Iterator[str]:
        for route in routes:
            inner = getattr(route, "original_router", None)  # FastAPI's included routers
            if inner is not None:
                yield from walk(inner.routes, prefix + route.include_context.prefix)
            else:
                yield prefix + getattr(route, "path", "") or getattr(route, "name", "")

    return set(walk(create_app(Settings(environment="test")).routes, ""))


def missing_routes(*paths: str) -> pytest.MarkDecorator:
    """Skip, naming them, while these routes (or the `web` mount) are not in the app yet."""
    missing = sorted(set(paths) - server_routes())
    return pytest.mark.skipif(bool(missing), reason=f"the server has no {', '.join(missing)} yet")


def start_server(
    data_dir: Path, attempts: int = 3, extra_env: dict[str, str] | None = None
) -> LiveServer:
    """Start `marsyard serve` (with `extra_env` settings) and wait for /healthz; raise with
    its stderr if it fails."""
    data_dir.mkdir(parents=True, exist_ok=True)
    failure = ""
    for attempt in range(attempts):
        port = free_port()
        env = server_env(data_dir, port) | (extra_env or {})
        stderr_path = data_dir / f"server-{attempt}.stderr"
        with stderr_path.open("wb") as stderr:
            process = subprocess.Popen(
                [*MARSYARD, "serve", "--host", "127.0.0.1", "--port", str(port)],
                env=env,
                cwd=REPO,
                stdout=subprocess.DEVNULL,
                stderr=stderr,
            )
        server = LiveServer(f"http://127.0.0.1:{port}", data_dir, env, process, stderr_path)
        deadline = time.monotonic() + STARTUP_TIMEOUT_S
        while time.monotonic() < deadline and process.poll() is None:
            try:
                answered = httpx.get(f"{server.url}/healthz", timeout=1).status_code == 200
                if answered and listens_on(process.pid, port):
                    return server
            except httpx.TransportError:
                pass
            time.sleep(0.1)
        exited = process.poll()
        server.stop()
        failure = server.stderr() or "(nothing)"
        if exited is None:
            failure = f"(no answer on /healthz within {STARTUP_TIMEOUT_S:.0f} s)\n{failure}"
        if "address already in use" not in failure.lower():
            break  # another port will not help
    raise RuntimeError(f"marsyard serve did not come up; its stderr:\n{failure}")
