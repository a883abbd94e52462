"""The data directory and the SQLite file, created readable by their owner only.

The database holds password hashes and token digests, the directory its WAL and backups:
0700 and 0600 from the start (SQLite gives its -wal and -shm files the database file's mode).
What exists already is left as its owner set it.
"""

from __future__ import annotations

import os
from pathlib import Path

from server.core.settings import Settings

DIR_MODE = 0o700
FILE_MODE = 0o600


def sqlite_path(settings: Settings) -> Path | None:
    """The file of the default (embedded) database; None for any other URL."""
    if settings.database_url is not None:
        return None
    return settings.data_dir / "marsyard.db"


def private_data_dir(settings: Settings) -> None:
    data_dir = settings.data_dir
    if not data_dir.exists():
        data_dir.parent.mkdir(parents=True, exist_ok=True)
        data_dir.mkdir(mode=DIR_MODE)
        os.chmod(data_dir, DIR_MODE)  # mkdir's mode is filtered by the umask
    path = sqlite_path(settings)
    if path is not None and not path.exists():
        fd = os.open(path, os.O_CREAT | os.O_WRONLY | os.O_EXCL, FILE_MODE)
        os.close(fd)
        os.chmod(path, FILE_MODE)
