"""The forms a viewer may take a topic in, as rosbridge's `compression` on subscribe names them.

- `none`: the rosbridge JSON frame, as it crossed the line (text).
- `cbor`: the same publish frame as CBOR (binary), typed as rosbridge sends it: `uint8[]` as
  bytes, numeric arrays as typed-array tags (see `ros1.Ros1Codec.cbor_values`).
- `cbor-raw`: `{"op": "publish", "topic", "msg": {"secs", "nsecs", "bytes"}}` as CBOR, with the
  ROS 1 serialized message and the time it was encoded (it came off the delay line), which is
  what Foxglove and Lichtblick subscribe with.

`FrameEncoder.encode` turns one frame into one form once, however many viewers take it: the bus
hands every subscriber of a channel the same frame object, and the encoder keeps the last frame
of each channel and form with its encoding. A message that does not fit its definition, or a
type the project has no definition for, comes back as the error (the viewer then gets JSON).
"""

from __future__ import annotations

import enum
import functools
import time
from collections import OrderedDict
from collections.abc import Callable
from typing import Any

import cbor2
import orjson

from server.link.ros1 import EncodeError, MissingDefinition, Ros1Codec

# channels x forms whose last encoding is kept (a run has a few topics)
MAX_CACHED = 1024

Frame = str | bytes
Failure = EncodeError | MissingDefinition


class Compression(enum.StrEnum):
    none = "none"
    cbor = "cbor"
    cbor_raw = "cbor-raw"


@functools.cache
def shared_codec() -> Ros1Codec:
    """The definitions are the package's files: one codec serves the whole process."""
    return Ros1Codec()


class FrameEncoder:
    """Publish frames in each form, encoded once per frame; `clock` gives epoch seconds."""

    def __init__(
        self,
        codec: Callable[[], Ros1Codec] = shared_codec,
        clock: Callable[[], float] = time.time,
        max_cached: int = MAX_CACHED,
    ) -> None:
        self._codec = codec
        self._clock = clock
        self._max = max_cached
        self._last: OrderedDict[tuple[str, Compression], tuple[str, Frame | Failure]] = (
            OrderedDict()
        )
        self.encoded = 0  # encodings made (not served from the cache)

    def encode(
        self, channel: str, ros_type: str | None, frame: str, form: Compression
    ) -> Frame | Failure:
        """`frame` (a rosbridge publish frame) in `form`; the error if it cannot be."""
        if form is Compression.none:
            return frame
        key = (channel, form)
        last = self._last.get(key)
        if last is not None and last[0] is frame:
            return last[1]
        result = self._encode(ros_type, frame, form)
        self.encoded += 1
        self._last[key] = (frame, result)
        self._last.move_to_end(key)
        if len(self._last) > self._max:
            self._last.popitem(last=False)
        return result

    def _encode(self, ros_type: str | None, frame: str, form: Compression) -> Frame | Failure:
        body: dict[str, Any] = orjson.loads(frame)
        msg = body.get("msg")
        try:
            if form is Compression.cbor:
                if ros_type is not None and self._codec().has(ros_type):
                    body["msg"] = self._codec().cbor_values(ros_type, msg)
                return cbor2.dumps(body)  # a type without definition: its JSON, as CBOR
            if ros_type is None:
                return MissingDefinition("(unknown type)")
            raw = self._codec().serialize(ros_type, msg)
        except (EncodeError, MissingDefinition) as exc:
            return exc
        now = self._clock()
        secs = int(now)
        body["msg"] = {"secs": secs, "nsecs": int((now - secs) * 1e9), "bytes": raw}
        return cbor2.dumps(body)


def subscriber_encoding(
    encoder: FrameEncoder,
    channel: str,
    ros_type: str | None,
    form: Compression,
    failed: Callable[[Failure], None],
) -> Callable[[str], Frame] | None:
    """What a subscription applies to each frame before queueing it (None: JSON as it is).

    A frame that cannot take the form goes out as JSON, and `failed` hears why (the caller
    tells its client once)."""
    if form is Compression.none:
        return None

    def encode(frame: str) -> Frame:
        result = encoder.encode(channel, ros_type, frame, form)
        if isinstance(result, EncodeError | MissingDefinition):
            failed(result)
            return frame
        return result

    return encode
