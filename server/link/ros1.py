"""The link's JSON messages in their ROS 1 forms, from the project's `.msg` definitions.

`Ros1Codec` registers every definition of `rover_agent.definitions` in a rosbags typestore
(rosbags: maintained, typed, and its ROS 1 serializers are generated code: about 10 us for a
30 KB picture, where genpy's dynamic classes (mcap-ros1-support) took 4x longer per message
and write temporary modules). For one type it compiles, once, a converter from rosbridge JSON
(times `{"secs", "nsecs"}`, `uint8[]` base64 or a list of ints) to the typestore's message
objects; then
- `serialize(ros_type, msg) -> bytes`: the ROS 1 serialized message (as a bag or TCPROS has it);
- `cbor_values(ros_type, msg) -> dict`: the message as rosbridge's `cbor` compression sends it:
  `uint8[]` as bytes, other numeric arrays as little-endian typed-array tags (RFC 8746),
  times as `{"secs", "nsecs"}`, every field present.
A field left out or null takes its default (zero, "", false, empty, as rosbridge fills it);
fields the definition does not name are left out. `EncodeError` names a field of the wrong
type or range; `MissingDefinition` a type the project has no definition for.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import numpy as np
import pybase64
from cbor2 import CBORTag
from rosbags.interfaces import Nodetype
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from rover_agent import definitions
from rover_agent.definitions import MissingDefinition

__all__ = ["EncodeError", "MissingDefinition", "Ros1Codec"]

INT_RANGES: dict[str, tuple[int, int]] = {
    "bool": (0, 1),
    "byte": (-(2**7), 2**7 - 1),
    "char": (0, 2**8 - 1),
    "int8": (-(2**7), 2**7 - 1),
    "uint8": (0, 2**8 - 1),
    "int16": (-(2**15), 2**15 - 1),
    "uint16": (0, 2**16 - 1),
    "int32": (-(2**31), 2**31 - 1),
    "uint32": (0, 2**32 - 1),
    "int64": (-(2**63), 2**63 - 1),
    "uint64": (0, 2**64 - 1),
}
DTYPES: dict[str, type[np.generic]] = {
    "byte": np.int8,
    "char": np.uint8,
    "int8": np.int8,
    "uint8": np.uint8,
    "int16": np.int16,
    "uint16": np.uint16,
    "int32": np.int32,
    "uint32": np.uint32,
    "int64": np.int64,
    "uint64": np.uint64,
    "float32": np.float32,
    "float64": np.float64,
}
# rosbridge's typed-array tags (little-endian); uint8[] and char[] travel as plain bytes
ARRAY_TAGS: dict[type[np.generic], int] = {
    np.int8: 72,
    np.uint16: 69,
    np.uint32: 70,
    np.uint64: 71,
    np.int16: 77,
    np.int32: 78,
    np.int64: 79,
    np.float32: 85,
    np.float64: 86,
}
TIME_TYPES = ("builtin_interfaces/msg/Time", "builtin_interfaces/msg/Duration")

Convert = Callable[[Any], Any]


class EncodeError(ValueError):
    """A message that does not fit its definition: `field` is the dotted path of the culprit."""

    def __init__(self, field: str, problem: str) -> None:
        super().__init__(f"{field or 'message'}: {problem}")
        self.field = field
        self.problem = problem

    def within(self, outer: str) -> EncodeError:
        return EncodeError(f"{outer}.{self.field}" if self.field else outer, self.problem)


def _rosbags_name(ros_type: str) -> str:
    package, name = ros_type.split("/")
    return f"{package}/msg/{name}"


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _scalar(kind: str) -> Convert:
    if kind == "string":

        def string(value: Any) -> str:
            if value is None:
                return ""
            if not isinstance(value, str):
                raise EncodeError("", f"expected a string, got {type(value).__name__}")
            return value

        return string
    if kind == "bool":

        def boolean(value: Any) -> bool:
            if value is None:
                return False
            if not isinstance(value, bool):
                raise EncodeError("", f"expected a boolean, got {type(value).__name__}")
            return value

        return boolean
    if kind in ("float32", "float64"):

        def number(value: Any) -> float:
            if value is None:
                return 0.0
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise EncodeError("", f"expected a number, got {type(value).__name__}")
            return float(value)

        return number
    low, high = INT_RANGES[kind]

    def integer(value: Any) -> int:
        if value is None:
            return 0
        if not _is_int(value) or not low <= value <= high:
            raise EncodeError("", f"expected an integer {kind} ({low}..{high}), got {value!r}")
        return int(value)

    return integer


def _byte_array(length: int) -> Convert:
    def data(value: Any) -> np.ndarray:
        if value is None:
            return np.zeros(length, np.uint8)
        if isinstance(value, str):
            try:
                raw = pybase64.b64decode(value, validate=True)
            except ValueError:
                raise EncodeError("", "expected base64 text") from None
        elif isinstance(value, list) and all(_is_int(v) and 0 <= v < 256 for v in value):
            raw = bytes(value)
        else:
            raise EncodeError("", "expected base64 text or a list of bytes")
        if length and len(raw) != length:
            raise EncodeError("", f"expected {length} bytes, got {len(raw)}")
        return np.frombuffer(raw, np.uint8)

    return data


def _numeric_array(kind: str, length: int) -> Convert:
    dtype = DTYPES[kind]
    check = _scalar(kind)

    def numbers(value: Any) -> np.ndarray:
        if value is None:
            return np.zeros(length, dtype)
        if not isinstance(value, list):
            raise EncodeError("", f"expected an array of {kind}, got {type(value).__name__}")
        if length and len(value) != length:
            raise EncodeError("", f"expected {length} values, got {len(value)}")
        for index, item in enumerate(value):
            if item is None or (isinstance(item, bool) or not isinstance(item, int | float)):
                raise EncodeError(f"{index}", f"expected a number, got {item!r}")
        if dtype not in (np.float32, np.float64):
            for item in value:
                check(item)
        return np.array(value, dtype)

    return numbers


def _list_of(item: Convert, length: int, default: Callable[[], Any]) -> Convert:
    def items(value: Any) -> list[Any]:
        if value is None:
            return [default() for _ in range(length)]
        if not isinstance(value, list):
            raise EncodeError("", f"expected an array, got {type(value).__name__}")
        if length and len(value) != length:
            raise EncodeError("", f"expected {length} items, got {len(value)}")
        out = []
        for index, element in enumerate(value):
            try:
                out.append(item(element))
            except EncodeError as exc:
                raise exc.within(str(index)) from None
        return out

    return items


class Ros1Codec:
    """rosbridge JSON to ROS 1 bytes and to rosbridge's CBOR values, per `.msg` definition."""

    def __init__(self) -> None:
        self.store: Typestore = get_typestore(Stores.EMPTY)
        types: dict[str, Any] = {}
        for ros_type in definitions.known_types():
            types.update(get_types_from_msg(definitions.definition(ros_type), ros_type))
        self.store.register(types)
        self._converters: dict[str, Convert] = {}

    def has(self, ros_type: str) -> bool:
        return ros_type in definitions.known_types()

    def message(self, ros_type: str, msg: Any) -> Any:
        """The typestore's message object for a rosbridge JSON message."""
        return self._converter(_rosbags_name(self._known(ros_type)))(msg)

    def serialize(self, ros_type: str, msg: Any) -> bytes:
        name = _rosbags_name(self._known(ros_type))
        return bytes(self.store.serialize_ros1(self._converter(name)(msg), name))

    def deserialize(self, ros_type: str, raw: bytes) -> Any:
        return self.store.deserialize_ros1(raw, _rosbags_name(self._known(ros_type)))

    def cbor_values(self, ros_type: str, msg: Any) -> dict[str, Any]:
        name = _rosbags_name(self._known(ros_type))
        values: dict[str, Any] = self._cbor(self._converter(name)(msg), name)
        return values

    # --- internals ------------------------------------------------------------------------

    def _known(self, ros_type: str) -> str:
        if not self.has(ros_type):
            raise MissingDefinition(ros_type)
        return ros_type

    def _converter(self, name: str) -> Convert:
        found = self._converters.get(name)
        if found is None:
            found = self._converters[name] = self._compile(name)
        return found

    def _compile(self, name: str) -> Convert:
        cls: Any = self.store.get_msgdef(name).cls
        if name in TIME_TYPES:
            secs, nsecs = _scalar("uint32"), _scalar("uint32")

            def stamp(value: Any) -> Any:
                if value is None:
                    return cls(sec=0, nanosec=0)
                if not isinstance(value, dict):
                    raise EncodeError("", "expected a time {secs, nsecs}")
                whole = value.get("secs", value.get("sec"))
                part = value.get("nsecs", value.get("nanosec"))
                return cls(sec=secs(whole), nanosec=nsecs(part))

            return stamp
        fields = [(field, self._field(kind, spec)) for field, (kind, spec) in self._fields(name)]

        def build(value: Any) -> Any:
            if value is None:
                value = {}
            elif not isinstance(value, dict):
                raise EncodeError("", f"expected an object, got {type(value).__name__}")
            values = {}
            for field, convert in fields:
                try:
                    values[field] = convert(value.get(field))
                except EncodeError as exc:
                    raise exc.within(field) from None
            return cls(**values)

        return build

    def _fields(self, name: str) -> list[tuple[str, tuple[Nodetype, Any]]]:
        return list(self.store.get_msgdef(name).fields)

    def _field(self, kind: Nodetype, spec: Any) -> Convert:
        if kind == Nodetype.BASE:
            return _scalar(spec[0])
        if kind == Nodetype.NAME:
            return functools.partial(self._nested, spec)
        (item_kind, item_spec), length = spec
        if item_kind == Nodetype.BASE and item_spec[0] in ("uint8", "char"):
            return _byte_array(length)
        if item_kind == Nodetype.BASE and item_spec[0] in DTYPES:
            return _numeric_array(item_spec[0], length)
        item = self._field(item_kind, item_spec)
        return _list_of(item, length, lambda: item(None))

    def _nested(self, name: str, value: Any) -> Any:
        return self._converter(name)(value)

    def _cbor(self, message: Any, name: str) -> Any:
        if name in TIME_TYPES:
            return {"secs": message.sec, "nsecs": message.nanosec}
        out: dict[str, Any] = {}
        for field, (kind, spec) in self._fields(name):
            value = getattr(message, field)
            out[field] = self._cbor_value(value, kind, spec)
        return out

    def _cbor_value(self, value: Any, kind: Nodetype, spec: Any) -> Any:
        if kind == Nodetype.BASE:
            return value
        if kind == Nodetype.NAME:
            return self._cbor(value, spec)
        if isinstance(value, np.ndarray):
            if value.dtype == np.uint8:
                return value.tobytes()
            return CBORTag(
                ARRAY_TAGS[value.dtype.type], value.astype(value.dtype.newbyteorder("<")).tobytes()
            )
        (item_kind, item_spec), _length = spec
        return [self._cbor_value(item, item_kind, item_spec) for item in value]
