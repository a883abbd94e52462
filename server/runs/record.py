"""A run's record as the console, the results page and the exports read it: every message
that crossed its link (commands up, events down) with its times and its decoded message, and
what follows from the events (the final pose, the captures and their pictures), and the track
of the rover's pose telemetry (odometry, localization; the true pose for teachers) that the
pose recorder kept, thinned.

A core that does no I/O: stored rows in, plain values out. A message on its way down is in
the record once it is due at the viewer's end (its time to arrive, windows included): before
that its content is not shown (a delayed rover is not seen early by reading the record).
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


def arrived(row: StoredMessage, now: dt.datetime) -> bool:
    """Whether a message has reached the viewer's end by `now` (commands up always have:
    their sender sent them)."""
    if _value(row.direction) != "down" or row.delivered_at is not None:
        return True
    due = row.due_at
    if due is None:
        return False
    if due.tzinfo is None:
        due = due.replace(tzinfo=dt.UTC)
    return due <= now


def message_entry(row: StoredMessage, now: dt.datetime | None = None) -> dict[str, Any]:
    """One message of the record: the list's fields and the decoded message (None for a
    message still on its way down at `now`)."""
    direction = _value(row.direction)
    shown = now is None or arrived(row, now)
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
        "msg": decoded(row.payload) if shown else None,
        "arrived": shown,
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


def thinned(points: list[Any], most: int) -> list[Any]:
    """At most `most` of `points`, evenly spaced, always with the last one."""
    if len(points) <= most:
        return points
    step = len(points) / most
    kept = [points[int(i * step)] for i in range(most - 1)]
    return [*kept, points[-1]]


def capture_key(event: dict[str, Any]) -> str:
    """The rover's key of a capture event's picture (`{command_id}:{step}`)."""
    return f"{event.get('command_id', '')}:{event.get('step', '')}"


def build_record(
    run: dict[str, Any],
    rows: Iterable[StoredMessage],
    *,
    now: dt.datetime | None = None,
    track: dict[str, list[list[float]]] | None = None,
    pictures: list[dict[str, Any]] | None = None,
) -> dict[str, Any]:
    """The whole record of a run: `run` (its public fields), `messages` in sending order,
    `events` (the rover's that have arrived, each with its delivery time), `path` (the poses
    of the events), `track` (source -> [[t, x, y, theta, sigma_xy, sigma_theta]...], the
    recorded telemetry), `final_pose` (the track's last, else the events'), `captures` (each
    with its `picture` once it is kept) and `pictures`."""
    messages = [message_entry(row, now) for row in rows]
    events: list[dict[str, Any]] = []
    path: list[PathPoint] = []
    for entry in messages:
        if entry["direction"] != "down" or entry["topic"] != "/marsyard/events":
            continue
        if not entry["arrived"]:
            continue
        event = entry["msg"] if isinstance(entry["msg"], dict) else {}
        events.append({**event, "message_id": entry["message_id"], "at": entry["delivered_at"]})
        pose = event_pose(event)
        if pose is not None:
            path.append(PathPoint(*pose, stamp_seconds(event.get("stamp")), str(event.get("kind"))))
    by_key = {p["key"]: p for p in pictures or []}
    captures = [
        {**e, "picture": by_key.get(capture_key(e))} for e in events if e.get("kind") == "capture"
    ]
    shown = [c["picture"] for c in captures if c["picture"] is not None]
    track = track or {}
    final = path[-1].to_dict() if path else None
    latest = track.get("estimate") or track.get("odom")
    if latest:
        t, x, y, theta = latest[-1][:4]
        final = {"x": x, "y": y, "theta": theta, "t": t, "kind": "telemetry"}
    return {
        "run": run,
        "messages": messages,
        "events": events,
        "path": [point.to_dict() for point in path],
        "track": track,
        "final_pose": final,
        "captures": captures,
        "pictures": shown,
    }
