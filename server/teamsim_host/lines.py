"""A line splitter with a maximum length, as a security limit on what a worker may send.

Sans-IO: bytes in, complete lines out. A line longer than `max_bytes` is dropped whole (up to
its newline) and counted, so one runaway line cannot grow memory or desynchronise the stream.
"""

from __future__ import annotations


class LineSplitter:
    """`feed(chunk) -> [line, ...]` (without the newline); overlong lines are skipped."""

    def __init__(self, max_bytes: int) -> None:
        if max_bytes < 1:
            raise ValueError("max_bytes must be positive")
        self.max_bytes = max_bytes
        self.dropped = 0  # overlong lines skipped so far
        self._buffer = bytearray()
        self._skipping = False  # inside an overlong line: discard up to its newline

    def feed(self, chunk: bytes) -> list[bytes]:
        lines: list[bytes] = []
        start = 0
        while start < len(chunk):
            end = chunk.find(b"\n", start)
            if end < 0:
                self._keep(chunk[start:])
                break
            if self._skipping:
                self._skipping = False
            else:
                part = chunk[start:end]
                if len(self._buffer) + len(part) > self.max_bytes:
                    self.dropped += 1
                else:
                    self._buffer += part
                    lines.append(bytes(self._buffer))
                self._buffer.clear()
            start = end + 1
        return lines

    def _keep(self, tail: bytes) -> None:
        if self._skipping:
            return
        if len(self._buffer) + len(tail) > self.max_bytes:
            self._buffer.clear()
            self._skipping = True
            self.dropped += 1
            return
        self._buffer += tail

    def finish(self) -> bytes | None:
        """At end of stream: the last line if it had no newline (and was not too long)."""
        if self._skipping or not self._buffer:
            return None
        line = bytes(self._buffer)
        self._buffer.clear()
        return line
