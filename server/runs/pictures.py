"""The pictures a run's scripts took (`capture`), kept on disk beside the database.

A capture is the full-quality JPEG the rover publishes on its camera topic with the frame id
`capture:{command_id}:{step}` just before the `capture` event. The store keeps one file per
picture in `data_dir/pictures/{run_id}/` with a small JSON sidecar (camera, key, times), and
bounds what it keeps: pictures and bytes per run, bytes per user over all their runs (a
picture past a bound is refused and logged, never kept in part). Names on disk are made
here, never taken from the rover.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import logging
import os
import re
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import orjson

log = logging.getLogger(__name__)

CAPTURE_PREFIX = "capture:"
JPEG_MAGIC = b"\xff\xd8"
NAME_RE = re.compile(r"^[0-9a-f]{16}$")


@dataclass(frozen=True)
class PictureLimits:
    max_bytes: int = 4_000_000  # one picture
    per_run: int = 200  # pictures
    per_run_bytes: int = 100_000_000
    per_user_bytes: int = 500_000_000  # over all the runs a user drove


@dataclass(frozen=True)
class Picture:
    """One stored picture: `name` is its file's stem (16 hex digits), `key` the rover's
    `{command_id}:{step}`, times in seconds since the epoch."""

    run_id: int
    name: str
    key: str
    camera: str
    stamp: float | None
    received: float
    size_bytes: int

    @property
    def command_id(self) -> str:
        return self.key.rpartition(":")[0]

    @property
    def step(self) -> int | None:
        tail = self.key.rpartition(":")[2]
        return int(tail) if tail.isdigit() else None

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "key": self.key,
            "command_id": self.command_id,
            "step": self.step,
            "camera": self.camera,
            "stamp": self.stamp,
            "received_at": dt.datetime.fromtimestamp(self.received, dt.UTC).isoformat(),
            "size_bytes": self.size_bytes,
            "url": f"/api/runs/{self.run_id}/pictures/{self.name}",
        }


class PictureRefused(Exception):
    """Why a picture was not kept (a bound, or not a JPEG)."""


def picture_name(key: str) -> str:
    """A file name of a capture key: the rover's text never reaches the file system."""
    return hashlib.sha256(key.encode()).hexdigest()[:16]


class PictureStore:
    """Files under `root/{run_id}/`; every method does blocking I/O (call it in a thread)."""

    def __init__(self, root: Path, limits: PictureLimits | None = None) -> None:
        self.root = root
        self.limits = limits or PictureLimits()

    def run_dir(self, run_id: int) -> Path:
        return self.root / str(int(run_id))

    def pictures(self, run_id: int) -> list[Picture]:
        """The run's pictures in the order they came."""
        folder = self.run_dir(run_id)
        if not folder.is_dir():
            return []
        found = []
        for sidecar in folder.glob("*.json"):
            try:
                meta = orjson.loads(sidecar.read_bytes())
                found.append(Picture(run_id=run_id, name=sidecar.stem, **meta))
            except (OSError, orjson.JSONDecodeError, TypeError):
                log.warning("picture %s is unreadable; left out", sidecar)
        return sorted(found, key=lambda p: (p.received, p.name))

    def read(self, run_id: int, name: str) -> bytes | None:
        if not NAME_RE.match(name):
            return None
        try:
            return (self.run_dir(run_id) / f"{name}.jpg").read_bytes()
        except OSError:
            return None

    def bytes_of_runs(self, run_ids: list[int]) -> int:
        total = 0
        for run_id in run_ids:
            folder = self.run_dir(run_id)
            if folder.is_dir():
                total += sum(f.stat().st_size for f in folder.glob("*.jpg"))
        return total

    def check(self, run_id: int, size: int, user_bytes: int) -> None:
        """Raise PictureRefused if a picture of `size` bytes would pass a bound."""
        limits = self.limits
        if size > limits.max_bytes:
            raise PictureRefused(f"a picture of {size} bytes is over {limits.max_bytes}")
        kept = self.pictures(run_id)
        if len(kept) >= limits.per_run:
            raise PictureRefused(f"run {run_id} has {len(kept)} pictures, the most kept")
        if sum(p.size_bytes for p in kept) + size > limits.per_run_bytes:
            raise PictureRefused(f"run {run_id}'s pictures would pass {limits.per_run_bytes} bytes")
        if user_bytes + size > limits.per_user_bytes:
            raise PictureRefused(f"the driver's pictures would pass {limits.per_user_bytes} bytes")

    def save(
        self, run_id: int, key: str, camera: str, stamp: float | None, received: float, jpeg: bytes
    ) -> Picture:
        """Write the picture (the JPEG first, then its sidecar: a listed picture is whole).
        The same key again (the rover resent it) replaces the picture."""
        if not jpeg.startswith(JPEG_MAGIC):
            raise PictureRefused("the capture is not a JPEG")
        folder = self.run_dir(run_id)
        folder.mkdir(parents=True, exist_ok=True, mode=0o700)
        name = picture_name(key)
        meta: dict[str, Any] = {
            "key": key[:200],
            "camera": camera[:64],
            "stamp": stamp,
            "received": received,
            "size_bytes": len(jpeg),
        }
        for suffix, data in ((".jpg", jpeg), (".json", orjson.dumps(meta))):
            partial = folder / f"{name}{suffix}.part"
            partial.write_bytes(data)
            os.replace(partial, folder / f"{name}{suffix}")
        return Picture(run_id=run_id, name=name, **meta)

    def run_ids(self) -> list[int]:
        """The runs that have pictures here (their folders), in id order."""
        try:
            names = [entry.name for entry in os.scandir(self.root) if entry.is_dir()]
        except FileNotFoundError:
            return []
        return sorted(int(name) for name in names if name.isdigit())

    def remove_run(self, run_id: int) -> None:
        shutil.rmtree(self.run_dir(run_id), ignore_errors=True)
