"""The daemon's state on disk: one JSON file a person can read, replaced atomically.

It holds what must survive a restart, even a kill -9: the ids of the commands already executed
(so a redelivered one never runs twice), the commands that were unfinished (reported as
interrupted on restart), the events not yet acknowledged by the server (sent again), the
localizer's state and the simulated body's. Each save writes a temporary file, fsyncs it and
renames it over the old one, so the file is always one whole save or the one before.
"""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

VERSION = 1


class StateStore:
    def __init__(self, path: Path) -> None:
        self.path = path

    def load(self) -> dict[str, Any] | None:
        """The last save, or None. A file that cannot be read is kept aside, not lost."""
        try:
            text = self.path.read_text(encoding="utf-8")
        except FileNotFoundError:
            return None
        try:
            document = json.loads(text)
            if not isinstance(document, dict) or document.get("version") != VERSION:
                raise ValueError(f"expected a JSON object with version {VERSION}")
        except ValueError as error:
            aside = self.path.with_suffix(".unreadable.json")
            os.replace(self.path, aside)
            log.error(
                "state %s is unreadable (%s): kept as %s, starting fresh", self.path, error, aside
            )
            return None
        return document

    def save(self, document: dict[str, Any]) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_suffix(".tmp")
        data = json.dumps({"version": VERSION, **document}, separators=(",", ":"))
        with open(tmp, "w", encoding="utf-8") as file:
            file.write(data)
            file.flush()
            os.fsync(file.fileno())
        os.replace(tmp, self.path)
