"""A run's record as the console, the results page and the exports read it: every message
that crossed its link (commands up, events down) with its times and its decoded message, and
what follows from the events (the path through their poses, the final pose, the captures).

A core that does no I/O: stored rows in, plain values out. Telemetry and camera frames are
not stored by the link (they may be thinned), so the path is that of the events' poses.
"""

from __future__ import annotations

import datetime as dt
import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any, Protocol

import orjson


class StoredMessage(Protocol):
    """What a stored link message (`server.link.models.LinkMessage`) offers the record."""

    run_id: int
    direction: Any
    seq: int
    op: str
    topic: str
    payload: str
    size_bytes: int
    status: Any
    bypass: bool
    sent_at: dt.datetime
    departed_at: dt.datetime | None
    due_at: dt.datetime | None
    delivered_at: dt.datetime | None
    note: str


@dataclass(frozen=True)
class PathPoint:
    """A pose of the rover at an event [m, m, rad], and when the event was stamped [s, epoch]."""

    x: float
    y: float
    theta: float
    t: float | None
    kind: str

    def to_dict(self) -> dict[str, Any]:
        return {"x": self.x, "y": self.y, "theta": self.theta, "t": self.t, "kind": self.kind}


def _iso(value: dt.datetime | None) -> str | None:
    return value.isoformat() if value is not None else None


def _value(enum_or_text: Any) -> str:
    return str(getattr(enum_or_text, "value", enum_or_text))


def decoded(payload: str) -> Any:
    """The ROS message inside a stored rosbridge frame (None if it is not one)."""
    try:
        frame = orjson.loads(payload)
    except orjson.JSONDecodeError:
        return None
    if not isinstance(frame, dict):
        return None
    return frame.get("msg", frame.get("values", frame.get("args")))


def message_entry(row: StoredMessage) -> dict[str, Any]:
    """One message of the record: the list's fields and the decoded message."""
    direction = _value(row.direction)
    return {
        "message_id": f"r{row.run_id}{direction[0]}{row.seq}",
        "direction": direction,
        "seq": row.seq,
        "op": row.op,
        "topic": row.topic,
        "status": _value(row.status),
        "bypass": row.bypass,
        "size_bytes": row.size_bytes,
        "sent_at": _iso(row.sent_at),
        "departed_at": _iso(row.departed_at),
        "due_at": _iso(row.due_at),
        "delivered_at": _iso(row.delivered_at),
        "note": row.note,
        "msg": decoded(row.payload),
    }


def stamp_seconds(stamp: Any) -> float | None:
    """A ROS time ({sec, nanosec} or {secs, nsecs}) in seconds; None when absent or zero."""
    if not isinstance(stamp, dict):
        return None
    secs = stamp.get("sec", stamp.get("secs", 0)) or 0
    nsecs = stamp.get("nanosec", stamp.get("nsecs", 0)) or 0
    value = float(secs) + float(nsecs) / 1e9
    return value if value > 0 else None


def event_pose(event: Any) -> tuple[float, float, float] | None:
    """The rover's pose at an event (the contract's Event.pose, Pose2D); None if unknown
    (absent, or all zeros as the rover sends when it knows none)."""
    pose = event.get("pose") if isinstance(event, dict) else None
    if not isinstance(pose, dict):
        return None
    try:
        x, y, theta = (float(pose.get(k, 0.0)) for k in ("x", "y", "theta"))
    except (TypeError, ValueError):
        return None
    if not all(map(math.isfinite, (x, y, theta))) or x == y == theta == 0.0:
        return None
    return x, y, theta


def build_record(run: dict[str, Any], rows: Iterable[StoredMessage]) -> dict[str, Any]:
    """The whole record of a run: `run` (its public fields), `messages` in sending order,
    `events` (the rover's, each with its delivery time), `path`, `final_pose`, `captures`."""
    messages = [message_entry(row) for row in rows]
    events: list[dict[str, Any]] = []
    path: list[PathPoint] = []
    for entry in messages:
        if entry["direction"] != "down" or entry["topic"] != "/marsyard/events":
            continue
        event = entry["msg"] if isinstance(entry["msg"], dict) else {}
        events.append({**event, "message_id": entry["message_id"], "at": entry["delivered_at"]})
        pose = event_pose(event)
        if pose is not None:
            path.append(PathPoint(*pose, stamp_seconds(event.get("stamp")), str(event.get("kind"))))
    captures = [e for e in events if e.get("kind") == "capture"]
    return {
        "run": run,
        "messages": messages,
        "events": events,
        "path": [point.to_dict() for point in path],
        "final_pose": path[-1].to_dict() if path else None,
        "captures": captures,
    }
