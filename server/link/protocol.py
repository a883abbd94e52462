"""The rosbridge v2 protocol as a core that does no I/O: frame text in, a typed op or an error out.

`parse_frame(text, max_bytes)` turns one websocket text frame into one of the op dataclasses
below, or a `ProtocolError` that names the problem and carries the frame's `id` (when one could
be read), so the shell can answer with a `status` message. `StatusLevel` and `ProtocolState`
hold what `set_level` changed; `encode_*` build the frames the server sends.

Shapes follow the rosbridge v2 specification: `{"op": "publish", "id"?, "topic", "msg"}`,
`{"op": "subscribe", "id"?, "topic", "type"?, "throttle_rate"? [ms], "queue_length"?,
"compression"? ("none", "cbor", "cbor-raw")}`,
`{"op": "call_service", "id"?, "service", "args"?}`, `{"op": "service_response", "id"?,
"service", "values"?, "result"}`, `{"op": "status", "id"?, "level", "msg"}`, ...
"""

from __future__ import annotations

import enum
import re
from dataclasses import dataclass, field
from typing import Any

import orjson

# an id may be a string or a number (roslibpy and roslibjs send strings)
Id = str | int | float | None

NAME_RE = re.compile(r"^/?[A-Za-z~][A-Za-z0-9_/~]{0,254}$")
# the id of a frame too large (or too broken) to parse, read from its first bytes
ID_PEEK_RE = re.compile(r'"id"\s*:\s*("(?:[^"\\]|\\.){0,256}"|-?\d{1,20})')
ID_PEEK_CHARS = 4096
MAX_ID_CHARS = 256
# the forms a subscription may take (rosbridge's `compression`; see encodings.py)
COMPRESSIONS = ("none", "cbor", "cbor-raw")


class StatusLevel(enum.IntEnum):
    """rosbridge status levels; a client receives statuses at or above its level."""

    info = 0
    warning = 1
    error = 2
    none = 3


@dataclass(frozen=True, slots=True)
class ProtocolError:
    """A frame refused: `message` says why, `id` is the frame's id if one could be read."""

    message: str
    id: Id = None
    op: str | None = None
    level: StatusLevel = StatusLevel.error


@dataclass(frozen=True, slots=True)
class Advertise:
    topic: str
    type: str
    id: Id = None
    latch: bool = False


@dataclass(frozen=True, slots=True)
class Unadvertise:
    topic: str
    id: Id = None


@dataclass(frozen=True, slots=True)
class Publish:
    topic: str
    msg: dict[str, Any]
    id: Id = None
    latch: bool = False
    # the frame as received, so a relay can forward it without encoding it again
    raw: str = field(default="", repr=False, compare=False)


@dataclass(frozen=True, slots=True)
class Subscribe:
    topic: str
    id: Id = None
    type: str | None = None
    throttle_rate_ms: int = 0
    queue_length: int = 0
    compression: str = "none"


@dataclass(frozen=True, slots=True)
class Unsubscribe:
    topic: str
    id: Id = None


@dataclass(frozen=True, slots=True)
class CallService:
    service: str
    args: dict[str, Any] | list[Any]
    id: Id = None
    type: str | None = None


@dataclass(frozen=True, slots=True)
class ServiceResponse:
    service: str
    values: Any
    result: bool
    id: Id = None


@dataclass(frozen=True, slots=True)
class AdvertiseService:
    service: str
    type: str
    id: Id = None


@dataclass(frozen=True, slots=True)
class UnadvertiseService:
    service: str
    id: Id = None


@dataclass(frozen=True, slots=True)
class SetLevel:
    level: StatusLevel
    id: Id = None


@dataclass(frozen=True, slots=True)
class Status:
    """A status a client sent us (accepted and ignored)."""

    level: str
    msg: str
    id: Id = None


Op = (
    Advertise
    | Unadvertise
    | Publish
    | Subscribe
    | Unsubscribe
    | CallService
    | ServiceResponse
    | AdvertiseService
    | UnadvertiseService
    | SetLevel
    | Status
)


class _Invalid(Exception):
    """A field is missing or of the wrong type (internal to the parser)."""


def _peek_id(text: str) -> Id:
    match = ID_PEEK_RE.search(text[:ID_PEEK_CHARS])
    if match is None:
        return None
    try:
        value = orjson.loads(match.group(1))
    except orjson.JSONDecodeError:
        return None
    return value if isinstance(value, str | int) else None


def _byte_length_over(text: str | bytes, max_bytes: int) -> bool:
    if isinstance(text, bytes):
        return len(text) > max_bytes
    if len(text) > max_bytes:
        return True
    # a character is at most 4 bytes of UTF-8: encode only when it could matter
    return len(text) * 4 > max_bytes and len(text.encode()) > max_bytes


def _field(
    data: dict[str, Any], key: str, kind: type | tuple[type, ...], default: Any = ...
) -> Any:
    if key not in data or data[key] is None:
        if default is ...:
            raise _Invalid(f"missing field '{key}'")
        return default
    value = data[key]
    # bool is an int in Python: never accept it where a number is wanted, nor the reverse
    if isinstance(value, bool) and bool not in (kind if isinstance(kind, tuple) else (kind,)):
        raise _Invalid(f"field '{key}' must be {_kind_name(kind)}")
    if not isinstance(value, kind):
        raise _Invalid(f"field '{key}' must be {_kind_name(kind)}")
    return value


def _kind_name(kind: type | tuple[type, ...]) -> str:
    names = {str: "a string", int: "an integer", float: "a number", bool: "a boolean"}
    names.update({dict: "an object", list: "an array"})
    kinds = kind if isinstance(kind, tuple) else (kind,)
    return " or ".join(names.get(k, k.__name__) for k in kinds)


def _name(data: dict[str, Any], key: str) -> str:
    value = _field(data, key, str)
    if not NAME_RE.match(value):
        raise _Invalid(f"field '{key}' is not a valid ROS name: {value[:80]!r}")
    return value if value.startswith("/") else "/" + value


def _non_negative_int(data: dict[str, Any], key: str) -> int:
    value = _field(data, key, (int, float), 0)
    if value < 0 or value != value or value > 2**31:
        raise _Invalid(f"field '{key}' must be a number between 0 and 2^31")
    return int(value)


def _level(value: Any) -> StatusLevel:
    if isinstance(value, str) and value in StatusLevel.__members__:
        return StatusLevel[value]
    raise _Invalid("field 'level' must be one of info, warning, error, none")


def _build(op: str, data: dict[str, Any], frame_id: Id, raw: str) -> Op:
    if op == "publish":
        msg = _field(data, "msg", dict)
        latch = _field(data, "latch", bool, False)
        return Publish(_name(data, "topic"), msg, frame_id, latch, raw)
    if op == "subscribe":
        kind = _field(data, "type", str, None)
        throttle = _non_negative_int(data, "throttle_rate")
        queue = _non_negative_int(data, "queue_length")
        compression = _field(data, "compression", str, "none")
        if compression not in COMPRESSIONS:
            raise _Invalid(
                f"field 'compression' must be one of {', '.join(COMPRESSIONS)}, "
                f"got {compression[:40]!r}"
            )
        return Subscribe(_name(data, "topic"), frame_id, kind, throttle, queue, compression)
    if op == "unsubscribe":
        return Unsubscribe(_name(data, "topic"), frame_id)
    if op == "advertise":
        return Advertise(
            _name(data, "topic"),
            _field(data, "type", str),
            frame_id,
            _field(data, "latch", bool, False),
        )
    if op == "unadvertise":
        return Unadvertise(_name(data, "topic"), frame_id)
    if op == "call_service":
        args = _field(data, "args", (dict, list), {})
        return CallService(_name(data, "service"), args, frame_id, _field(data, "type", str, None))
    if op == "service_response":
        values = data.get("values")
        result = _field(data, "result", bool, True)
        return ServiceResponse(_name(data, "service"), values, result, frame_id)
    if op == "advertise_service":
        return AdvertiseService(_name(data, "service"), _field(data, "type", str), frame_id)
    if op == "unadvertise_service":
        return UnadvertiseService(_name(data, "service"), frame_id)
    if op == "set_level":
        return SetLevel(_level(data.get("level")), frame_id)
    if op == "status":
        return Status(_field(data, "level", str, "info"), _field(data, "msg", str, ""), frame_id)
    raise _Invalid(f"unknown op '{op[:40]}'")


def parse_frame(text: str | bytes, max_bytes: int) -> Op | ProtocolError:
    """One websocket frame -> an op, or the error to report (with the frame's id if readable).

    `max_bytes` is the size limit of one frame in bytes of UTF-8.
    """
    if _byte_length_over(text, max_bytes):
        peek = text if isinstance(text, str) else text[:ID_PEEK_CHARS].decode("utf-8", "replace")
        return ProtocolError(f"message too large (limit {max_bytes} bytes)", _peek_id(peek))
    try:
        data = orjson.loads(text)
    except orjson.JSONDecodeError as exc:
        peek = text if isinstance(text, str) else text[:ID_PEEK_CHARS].decode("utf-8", "replace")
        return ProtocolError(f"malformed JSON: {exc.msg}", _peek_id(peek))
    if not isinstance(data, dict):
        return ProtocolError("a message must be a JSON object")
    frame_id = data.get("id")
    if frame_id is not None and (
        isinstance(frame_id, bool)
        or not isinstance(frame_id, str | int | float)
        or (isinstance(frame_id, str) and len(frame_id) > MAX_ID_CHARS)
    ):
        return ProtocolError(f"field 'id' must be a string of at most {MAX_ID_CHARS} characters")
    op = data.get("op")
    if not isinstance(op, str):
        return ProtocolError(
            "missing field 'op'" if op is None else "field 'op' must be a string", frame_id
        )
    raw = text if isinstance(text, str) else text.decode()
    try:
        return _build(op, data, frame_id, raw)
    except _Invalid as exc:
        return ProtocolError(f"{op[:40]}: {exc}", frame_id, op[:40])


@dataclass
class ProtocolState:
    """What one connection's client chose: its status level (rosbridge's `set_level`).

    The default is `none`: roslibpy treats an unexpected `status` frame as an error, so only a
    client that asked with `set_level` hears about problems.
    """

    level: StatusLevel = StatusLevel.none

    def apply(self, op: SetLevel) -> None:
        self.level = op.level

    def wants(self, level: StatusLevel) -> bool:
        return level is not StatusLevel.none and level >= self.level

    def status(
        self, level: StatusLevel, message: str, frame_id: Id = None, **extra: Any
    ) -> str | None:
        """The status frame to send, or None when the client's level filters it out."""
        if not self.wants(level):
            return None
        return encode_status(level, message, frame_id, **extra)


def encode_status(level: StatusLevel, message: str, frame_id: Id = None, **extra: Any) -> str:
    """`{"op": "status", "level", "msg", "id"?, ...extra}` (extra fields: e.g. a due time)."""
    body: dict[str, Any] = {"op": "status", "level": level.name, "msg": message}
    if frame_id is not None:
        body["id"] = frame_id
    body.update(extra)
    return orjson.dumps(body).decode()


def encode_publish(topic: str, msg: Any, frame_id: Id = None) -> str:
    body: dict[str, Any] = {"op": "publish", "topic": topic, "msg": msg}
    if frame_id is not None:
        body["id"] = frame_id
    return orjson.dumps(body).decode()


def encode_call_service(service: str, args: Any, frame_id: Id) -> str:
    return orjson.dumps(
        {"op": "call_service", "id": frame_id, "service": service, "args": args}
    ).decode()


def encode_service_response(service: str, values: Any, result: bool, frame_id: Id) -> str:
    body: dict[str, Any] = {"op": "service_response", "service": service, "values": values}
    body["result"] = result
    if frame_id is not None:
        body["id"] = frame_id
    return orjson.dumps(body).decode()


@dataclass
class RateLimiter:
    """A token bucket over a caller-supplied clock: `rate_per_s` sustained, `burst` at once."""

    rate_per_s: float
    burst: float
    tokens: float = -1.0
    updated_at: float = 0.0

    def allow(self, now: float, cost: float = 1.0) -> bool:
        """Take `cost` tokens (1: one message; or its bytes) if the bucket holds them."""
        if self.holds(now, cost):
            self.tokens -= cost
            return True
        return False

    def holds(self, now: float, cost: float = 1.0) -> bool:
        """Whether `allow(now, cost)` would take them (and take nothing)."""
        if self.tokens < 0:
            self.tokens, self.updated_at = self.burst, now
        self.tokens = min(self.burst, self.tokens + (now - self.updated_at) * self.rate_per_s)
        self.updated_at = now
        return self.tokens >= cost
