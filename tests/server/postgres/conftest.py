"""A throwaway PostgreSQL server for the tests that check "PostgreSQL by URL".

It starts a private cluster (initdb in a temporary folder, a free loopback port) and stops it
after the session (the `postgres_url` fixture, in tests/conftest.py). Where the PostgreSQL
server binaries are not installed the tests skip, saying so; CI installs them.
"""

from __future__ import annotations

import glob
import os
import shutil
import subprocess
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from tests.backends import start_on_free_port, stop


def _postgres_bin() -> Path | None:
    found = shutil.which("initdb")
    if found:
        return Path(found).resolve().parent
    candidates = sorted(glob.glob("/usr/lib/postgresql/*/bin/initdb"))
    return Path(candidates[-1]).parent if candidates else None


def _as_postgres_user() -> list[str]:
    """PostgreSQL refuses to run as root: run it as the `postgres` system user then."""
    if os.geteuid() != 0:
        return []
    runuser = shutil.which("runuser")
    if runuser is None:
        pytest.skip("running as root without runuser: cannot start PostgreSQL")
    return [runuser, "-u", "postgres", "--"]


def _start_postgres(
    prefix: list[str], bindir: Path, data: Path, sockets: Path, settings: list[str]
) -> tuple[subprocess.Popen[bytes], int]:
    """The cluster's server on a free loopback port. Readiness is asked over the cluster's
    own socket folder, so another test worker's server on the same port cannot answer for it."""

    def command(port: int) -> list[str]:
        return [
            *prefix,
            str(bindir / "postgres"),
            *("-D", str(data), "-k", str(sockets), "-h", "127.0.0.1", "-p", str(port)),
            *("-c", "fsync=off"),
            *(arg for setting in settings for arg in ("-c", setting)),
        ]

    def ready(port: int) -> bool:
        asked = [str(bindir / "pg_isready"), "-h", str(sockets), "-p", str(port)]
        return subprocess.run(asked, capture_output=True).returncode == 0

    return start_on_free_port(command, ready, "PostgreSQL")


@contextmanager
def running_postgres(bindir: Path, prefix: list[str], settings: list[str]) -> Iterator[str]:
    """A private cluster (user and database `marsyard`) with the server `settings` beside
    fsync=off, run through `prefix` (see `_as_postgres_user`); its URL for asyncpg. Stopped
    and deleted on leaving."""
    # not under pytest's tmp folder: that is private to root, and the server runs as postgres
    root = Path(tempfile.mkdtemp(prefix="marsyard-pg-"))
    data, sockets = root / "data", root / "sock"
    sockets.mkdir()
    if prefix:
        shutil.chown(root, "postgres")
        shutil.chown(sockets, "postgres")
    subprocess.run(
        [
            *prefix,
            str(bindir / "initdb"),
            "-D",
            str(data),
            "-U",
            "marsyard",
            "-A",
            "trust",
            "--no-sync",
        ],
        check=True,
        capture_output=True,
    )
    server, port = _start_postgres(prefix, bindir, data, sockets, settings)
    try:
        subprocess.run(
            [
                str(bindir / "createdb"),
                "-h",
                str(sockets),
                "-p",
                str(port),
                "-U",
                "marsyard",
                "marsyard",
            ],
            check=True,
            capture_output=True,
        )
        yield f"postgresql+asyncpg://marsyard@127.0.0.1:{port}/marsyard"
    finally:
        stop(server)
        shutil.rmtree(root, ignore_errors=True)
