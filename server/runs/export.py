"""A run's record as a download: JSON (the record itself), CSV (one row a message) and MCAP.

MCAP is written with the `mcap` package (the format's reference library, so Foxglove and
Lichtblick open the file as they open their own): one JSON-encoded channel per topic, each
with the JSON schema of its message type, and every message logged at its delivery time
(its due or sent time if it never arrived) and published at its sent time. The pictures the
run took are on `/marsyard/pictures` as `foxglove.CompressedImage` (the JPEG base64 in JSON,
as Foxglove's image panel reads it), logged when they reached the server. The recorded track
(odometry, the estimate, and for teachers the truth) is on `/marsyard/track/<source>` as
`foxglove.PoseInFrame` in the yard's frame, one message a sample at its time, so the 3D and
plot panels draw the path the record's `track` holds.
"""

from __future__ import annotations

import base64
import csv
import datetime as dt
import io
import math
from functools import cache
from typing import Any

import orjson
from mcap.writer import CompressionType, Writer

from rover_agent.msgs import ESTOP_TOPIC, topic_spec

CSV_COLUMNS = (
    "message_id",
    "direction",
    "topic",
    "op",
    "status",
    "bypass",
    "sent_at",
    "departed_at",
    "due_at",
    "delivered_at",
    "note",
    "msg",
)


def to_json(record: dict[str, Any]) -> bytes:
    return orjson.dumps(record)


def to_csv(record: dict[str, Any]) -> str:
    """One row a message, its decoded message as JSON text in the last column."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    for message in record["messages"]:
        row = [message.get(column) for column in CSV_COLUMNS[:-1]]
        row = ["" if value is None else value for value in row]
        writer.writerow([*row, orjson.dumps(message.get("msg")).decode()])
    return out.getvalue()


@cache
def _type_and_schema(topic: str) -> tuple[str, bytes]:
    spec = ESTOP_TOPIC if topic == ESTOP_TOPIC.name else topic_spec(topic)
    if spec is None:  # a service call or reply: no fixed type
        return "marsyard_msgs/Unknown", b'{"type": "object"}'
    return spec.type, orjson.dumps(spec.model.model_json_schema())


def _ns(value: str | None) -> int | None:
    if not value:
        return None
    return int(dt.datetime.fromisoformat(value).timestamp() * 1e9)


PICTURES_TOPIC = "/marsyard/pictures"
# Foxglove's well-known image schema, as JSON Schema (bytes as base64 text)
COMPRESSED_IMAGE_SCHEMA = {
    "title": "foxglove.CompressedImage",
    "type": "object",
    "properties": {
        "timestamp": {
            "type": "object",
            "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}},
        },
        "frame_id": {"type": "string"},
        "data": {"type": "string", "contentEncoding": "base64"},
        "format": {"type": "string"},
    },
}


TRACK_TOPIC = "/marsyard/track/{source}"
_TIME = {
    "type": "object",
    "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}},
}
_VECTOR = {"type": "object", "properties": {a: {"type": "number"} for a in ("x", "y", "z")}}
_QUATERNION = {
    "type": "object",
    "properties": {a: {"type": "number"} for a in ("x", "y", "z", "w")},
}
# Foxglove's well-known pose schema, as JSON Schema
POSE_IN_FRAME_SCHEMA = {
    "title": "foxglove.PoseInFrame",
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "frame_id": {"type": "string"},
        "pose": {
            "type": "object",
            "properties": {"position": _VECTOR, "orientation": _QUATERNION},
        },
    },
}


def _add_track(writer: Writer, track: dict[str, list[list[float]]]) -> None:
    """Each source's samples [t, x, y, theta, ...] as poses in the yard's frame."""
    if not any(track.values()):
        return
    schema_id = writer.register_schema(
        name="foxglove.PoseInFrame",
        encoding="jsonschema",
        data=orjson.dumps(POSE_IN_FRAME_SCHEMA),
    )
    for source, samples in sorted(track.items()):
        if not samples:
            continue
        channel = writer.register_channel(
            topic=TRACK_TOPIC.format(source=source), message_encoding="json", schema_id=schema_id
        )
        for sequence, (t, x, y, theta, *_sigmas) in enumerate(samples):
            at = int(t * 1e9)
            message = {
                "timestamp": {"sec": at // 1_000_000_000, "nsec": at % 1_000_000_000},
                "frame_id": "yard",
                "pose": {
                    "position": {"x": x, "y": y, "z": 0.0},
                    # a turn of theta about the vertical axis
                    "orientation": {
                        "x": 0.0,
                        "y": 0.0,
                        "z": math.sin(theta / 2),
                        "w": math.cos(theta / 2),
                    },
                },
            }
            writer.add_message(
                channel_id=channel,
                log_time=at,
                publish_time=at,
                sequence=sequence,
                data=orjson.dumps(message),
            )


def _add_pictures(writer: Writer, pictures: list[tuple[dict[str, Any], bytes]]) -> None:
    if not pictures:
        return
    schema_id = writer.register_schema(
        name="foxglove.CompressedImage",
        encoding="jsonschema",
        data=orjson.dumps(COMPRESSED_IMAGE_SCHEMA),
    )
    channel = writer.register_channel(
        topic=PICTURES_TOPIC, message_encoding="json", schema_id=schema_id
    )
    for sequence, (picture, jpeg) in enumerate(pictures):
        received = _ns(picture["received_at"]) or 0
        taken = int((picture.get("stamp") or 0) * 1e9) or received
        message = {
            "timestamp": {"sec": taken // 1_000_000_000, "nsec": taken % 1_000_000_000},
            "frame_id": picture.get("camera", ""),
            "data": base64.b64encode(jpeg).decode("ascii"),
            "format": "jpeg",
        }
        writer.add_message(
            channel_id=channel,
            log_time=received,
            publish_time=taken,
            sequence=sequence,
            data=orjson.dumps(message),
        )


def to_mcap(
    record: dict[str, Any], pictures: list[tuple[dict[str, Any], bytes]] | None = None
) -> bytes:
    out = io.BytesIO()
    writer = Writer(out, compression=CompressionType.NONE)
    writer.start(profile="", library="marsyard")
    run = record["run"]
    writer.add_metadata("marsyard.run", {k: str(v) for k, v in run.items()})
    channels: dict[str, int] = {}
    for sequence, message in enumerate(record["messages"]):
        topic = message["topic"]
        if topic not in channels:
            type_name, schema = _type_and_schema(topic)
            schema_id = writer.register_schema(name=type_name, encoding="jsonschema", data=schema)
            channels[topic] = writer.register_channel(
                topic=topic,
                message_encoding="json",
                schema_id=schema_id,
                metadata={"direction": message["direction"]},
            )
        sent = _ns(message["sent_at"]) or 0
        logged = _ns(message["delivered_at"]) or _ns(message["due_at"]) or sent
        writer.add_message(
            channel_id=channels[topic],
            log_time=logged,
            publish_time=sent,
            sequence=sequence,
            data=orjson.dumps(message["msg"] if message["msg"] is not None else {}),
        )
    _add_pictures(writer, pictures or [])
    _add_track(writer, record.get("track") or {})
    writer.finish()
    return out.getvalue()
