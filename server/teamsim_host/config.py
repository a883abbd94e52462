"""The host's tuning, one frozen dataclass (tests make small ones)."""

from __future__ import annotations

import sys
from dataclasses import dataclass


@dataclass(frozen=True)
class HostConfig:
    """max_line_bytes: the longest worker line taken;
    stop_grace_s: how long a worker gets to stop, then to terminate, before it is killed [s];
    restart_backoff_s .. restart_backoff_max_s: the wait before a crashed worker is started
    again, doubling [s]; max_failures: crashes in a row before giving up; healthy_after_s: a
    worker that lived this long resets the count [s]; silent_s: a worker that says nothing
    this long (or three snapshot intervals, if longer) is taken as hung, killed and restarted
    [s]; max_points: points per progress series."""

    max_line_bytes: int = 1 << 20
    stop_grace_s: float = 2.0
    restart_backoff_s: float = 1.0
    restart_backoff_max_s: float = 30.0
    max_failures: int = 5
    healthy_after_s: float = 60.0
    silent_s: float = 120.0
    max_points: int = 100
    python: str = sys.executable
