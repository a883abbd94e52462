"""One `marsyard serve` per SQLite file, until a multi-process mode exists.

Two servers on one file both number each run's commands from the table and collide on the
line's unique (run, direction, seq). The first server holds an advisory lock (flock) on
`<database>.lock` for its lifetime and writes who it is there; a second one refuses to start
and names it. The kernel drops the lock when the process dies, kill -9 included.
"""

from __future__ import annotations

import datetime as dt
import fcntl
import os
import socket
from pathlib import Path
from typing import IO

from sqlalchemy.engine import make_url


class AlreadyServing(RuntimeError):
    pass


def sqlite_file(database_url: str) -> Path | None:
    url = make_url(database_url)
    if not url.get_backend_name().startswith("sqlite") or url.database in (None, "", ":memory:"):
        return None
    return Path(url.database)


def hold_single_server_lock(database_url: str, port: int) -> IO[str] | None:
    """Lock the database file for this process (keep the returned file open while serving);
    None for a database that is not a SQLite file. Raises AlreadyServing naming the holder."""
    path = sqlite_file(database_url)
    if path is None:
        return None
    lock_path = path.with_name(path.name + ".lock")
    handle = open(lock_path, "a+", encoding="utf-8")  # noqa: SIM115 (held while serving)
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        handle.seek(0)
        holder = handle.read().strip() or "another process"
        handle.close()
        raise AlreadyServing(
            f"{path} is already served by {holder}; one server per SQLite file "
            "(stop it first, or use PostgreSQL)"
        ) from None
    handle.seek(0)
    handle.truncate()
    started = dt.datetime.now(dt.UTC).isoformat(timespec="seconds")
    handle.write(f"pid {os.getpid()} on {socket.gethostname()}, port {port}, since {started}\n")
    handle.flush()
    return handle
