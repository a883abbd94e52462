"""The rover firmware's line protocol as a core that does no I/O (rover_agent/firmware/PROTOCOL.md).

Bytes from the serial port go into `SerialProtocol.receive`, which returns typed events;
commands come out of it as the bytes to write. Lines are bounded (`LINE_MAX`): an over-long,
garbled or badly checksummed line is counted and refused, never acted on. The state is
explicit: HANDSHAKING until the firmware answers `H` with a protocol version this side
speaks, READY after, INCOMPATIBLE when it speaks another one; a boot banner while READY means
the board was reset, and the handshake starts again.
"""

from __future__ import annotations

import binascii
import enum
import re
from collections import Counter, OrderedDict
from collections.abc import Iterator
from dataclasses import dataclass

PROTOCOL_VERSION = 1
SUPPORTED_VERSIONS = frozenset({1})
LINE_MAX = 64  # bytes before the '\n', checksum included; the firmware's limit too
PENDING_MAX = 64  # commands awaiting an answer; older ones count as unanswered
SEQ_MODULO = 65536

_LINE = re.compile(rb"([A-Z]) (\d{1,5})((?: -?\d{1,10})*)\*([0-9A-F]{4})")


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF), as the firmware computes it."""
    return binascii.crc_hqx(data, 0xFFFF)


class LineError(enum.IntEnum):
    """Why a line was refused; the values are the firmware's E kinds."""

    CHECKSUM = 1
    SYNTAX = 2
    TOO_LONG = 3
    GARBAGE = 4


@dataclass(frozen=True)
class Frame:
    verb: str
    seq: int
    args: tuple[int, ...]


def encode(verb: str, seq: int, *args: int) -> bytes:
    """One framed line, '\n' included; ValueError if it would exceed LINE_MAX."""
    if len(verb) != 1 or not "A" <= verb <= "Z" or not 0 <= seq < SEQ_MODULO:
        raise ValueError(f"bad frame head {verb!r} {seq}")
    head = " ".join([verb, str(seq), *(str(int(a)) for a in args)]).encode("ascii")
    line = head + b"*%04X" % crc16(head)
    if len(line) > LINE_MAX:
        raise ValueError(f"a {len(line)}-byte line exceeds the {LINE_MAX}-byte limit")
    return line + b"\n"


def parse_line(line: bytes) -> Frame | LineError:
    """One line without its '\n' (and any trailing '\r'): a Frame, or why it is refused."""
    if len(line) > LINE_MAX:
        return LineError.TOO_LONG
    if any(byte < 0x20 or byte > 0x7E for byte in line):
        return LineError.GARBAGE
    star = line.rfind(b"*")
    if star < 0 or len(line) - star != 5:
        return LineError.SYNTAX
    try:
        sent = int(line[star + 1 :], 16)
    except ValueError:
        return LineError.SYNTAX
    if crc16(line[:star]) != sent:
        return LineError.CHECKSUM
    match = _LINE.fullmatch(line)
    if match is None:
        return LineError.SYNTAX
    seq = int(match.group(2))
    args = tuple(int(field) for field in match.group(3).split())
    if seq >= SEQ_MODULO or any(not -(2**31) <= a < 2**32 for a in args):
        return LineError.SYNTAX
    return Frame(match.group(1).decode(), seq, args)


class LineReader:
    """Splits bytes into lines of at most `limit` bytes; longer ones are reported, not kept."""

    def __init__(self, limit: int = LINE_MAX) -> None:
        self.limit = limit
        self._buffer = bytearray()
        self._too_long = False

    def feed(self, data: bytes) -> Iterator[bytes | LineError]:
        start = 0
        while True:
            end = data.find(b"\n", start)
            piece = data[start:] if end < 0 else data[start:end]
            if not self._too_long:
                self._buffer += piece
                if len(self._buffer.rstrip(b"\r")) > self.limit:
                    self._too_long = True
                    self._buffer.clear()
            if end < 0:
                return
            if self._too_long:
                yield LineError.TOO_LONG
            else:
                yield bytes(self._buffer.rstrip(b"\r"))
            self._buffer.clear()
            self._too_long = False
            start = end + 1


class State(enum.Enum):
    HANDSHAKING = "handshaking"
    READY = "ready"
    INCOMPATIBLE = "incompatible"


# ---- events (firmware to host) ----


@dataclass(frozen=True)
class Booted:
    """The firmware (re)started: `cause` is the AVR's MCUSR (1 power-on, 2 reset button or
    USB, 4 brown-out, 8 its own watchdog). `was_ready`: a reset while we were driving."""

    protocol: int
    firmware: str
    cause: int
    was_ready: bool


@dataclass(frozen=True)
class ResetDetected:
    """The firmware forgot our handshake without a boot banner reaching us (it was lost)."""

    reason: str


@dataclass(frozen=True)
class Handshaken:
    protocol: int
    firmware: str
    cause: int


@dataclass(frozen=True)
class VersionMismatch:
    protocol: int
    firmware: str

    @property
    def message(self) -> str:
        fits = ", ".join(str(v) for v in sorted(SUPPORTED_VERSIONS))
        return (
            f"the firmware {self.firmware} speaks protocol {self.protocol}; this daemon speaks "
            f"protocol {fits} (firmware {fits}.x): flash the firmware that ships with this "
            "daemon (make firmware flash PORT=...)"
        )


@dataclass(frozen=True)
class Acked:
    seq: int
    verb: str  # the verb of the command it answers


@dataclass(frozen=True)
class Refused:
    """The firmware refused a well-formed command: 1 unknown verb, 2 arguments, 3 no
    handshake yet."""

    seq: int
    verb: str
    code: int


@dataclass(frozen=True)
class Report:
    ms: int  # the firmware's clock [ms], wraps at 2**32
    left_ticks: int  # encoder counters since boot, wrap at 2**32
    right_ticks: int
    range_mm: int  # 0: nothing within reach
    battery_mv: int
    watchdog_stopped: bool
    obstacle_stopped: bool
    handshaken: bool


@dataclass(frozen=True)
class WatchdogStopped:
    silent_ms: int  # how long no command had arrived


@dataclass(frozen=True)
class FirmwareRefusedLine:
    """The firmware refused a line it received (it arrived corrupted)."""

    error: LineError
    total: int


@dataclass(frozen=True)
class LineRefused:
    """We refused a line from the firmware."""

    error: LineError


@dataclass(frozen=True)
class LinesLost:
    count: int  # lines the firmware sent that never arrived whole (a gap in its numbering)


Event = (
    Booted | ResetDetected | Handshaken | VersionMismatch | Acked | Refused | Report
    | WatchdogStopped | FirmwareRefusedLine | LineRefused | LinesLost
)  # fmt: skip

_SHAPES = {"B": 4, "V": 5, "A": 1, "N": 2, "T": 6, "W": 1, "E": 2}


class SerialProtocol:
    """The host's side of the line protocol; `counts` tallies every kind of trouble."""

    def __init__(self, supported: frozenset[int] = SUPPORTED_VERSIONS) -> None:
        self.supported = supported
        self.state = State.HANDSHAKING
        self.firmware = ""
        self.counts: Counter[str] = Counter()
        self._reader = LineReader()
        self._seq = 0
        self._pending: OrderedDict[int, str] = OrderedDict()
        self._expected_rx: int | None = None
        self._joining = False  # just opened: the first line may be the tail of one

    # ---- commands (host to firmware) ----

    def _command(self, verb: str, *args: int) -> tuple[int, bytes]:
        seq = self._seq
        self._seq = (self._seq + 1) % SEQ_MODULO
        self._pending[seq] = verb
        while len(self._pending) > PENDING_MAX:
            self._pending.popitem(last=False)
            self.counts["unanswered"] += 1
        return seq, encode(verb, seq, *args)

    def hello(self) -> tuple[int, bytes]:
        return self._command("H", PROTOCOL_VERSION)

    def motors(self, left: int, right: int) -> tuple[int, bytes]:
        """Signed PWM -255..255 for each wheel."""
        if not (-255 <= left <= 255 and -255 <= right <= 255):
            raise ValueError(f"motor PWM must be in -255..255, got {left}, {right}")
        return self._command("M", left, right)

    def stop(self) -> tuple[int, bytes]:
        return self._command("X")

    def gripper(self, degrees: int) -> tuple[int, bytes]:
        if not 0 <= degrees <= 180:
            raise ValueError(f"the gripper angle must be in 0..180, got {degrees}")
        return self._command("S", degrees)

    def report_rate(self, hz: int) -> tuple[int, bytes]:
        if not 0 <= hz <= 100:
            raise ValueError(f"the report rate must be in 0..100 Hz, got {hz}")
        return self._command("R", hz)

    def ping(self) -> tuple[int, bytes]:
        return self._command("P")

    def reset_link(self) -> None:
        """The port was (re)opened: forget what was in flight, shake hands again, and skip
        the partial line the port may open in the middle of."""
        self.state = State.HANDSHAKING
        self._reader = LineReader()
        self._pending.clear()
        self._expected_rx = None
        self._joining = True

    # ---- what the firmware sends ----

    def receive(self, data: bytes) -> list[Event]:
        events: list[Event] = []
        if self._joining:
            # A port opened mid-line: drop everything up to the first newline, uncounted.
            newline = data.find(b"\n")
            if newline < 0:
                return events
            data, self._joining = data[newline + 1 :], False
        for line in self._reader.feed(data):
            frame = line if isinstance(line, LineError) else parse_line(line)
            if isinstance(frame, LineError):
                self.counts[f"refused_{frame.name.lower()}"] += 1
                events.append(LineRefused(frame))
                continue
            if _SHAPES.get(frame.verb) != len(frame.args):
                self.counts["refused_syntax"] += 1
                events.append(LineRefused(LineError.SYNTAX))
                continue
            events.extend(self._on_frame(frame))
        return events

    def _on_frame(self, frame: Frame) -> Iterator[Event]:
        if frame.verb == "B":
            self._expected_rx = None  # the firmware numbers its lines from 0 again
        elif self._expected_rx is not None and frame.seq != self._expected_rx:
            lost = (frame.seq - self._expected_rx) % SEQ_MODULO
            if lost < SEQ_MODULO // 2:  # backwards: the numbering restarted, nothing was lost
                self.counts["lines_lost"] += lost
                yield LinesLost(lost)
        self._expected_rx = (frame.seq + 1) % SEQ_MODULO
        a = frame.args
        if frame.verb == "B":
            was_ready = self.state is State.READY
            self.state = State.HANDSHAKING
            self._pending.clear()
            self.counts["resets"] += was_ready
            yield Booted(a[0], f"{a[1]}.{a[2]}", a[3], was_ready)
        elif frame.verb == "V":
            self._pending.pop(a[0], None)
            self.firmware = f"{a[2]}.{a[3]}"
            if a[1] in self.supported:
                self.state = State.READY
                yield Handshaken(a[1], self.firmware, a[4])
            else:
                self.state = State.INCOMPATIBLE
                yield VersionMismatch(a[1], self.firmware)
        elif frame.verb in "AN":
            verb = self._pending.pop(a[0], None)
            if verb is None:
                self.counts["unexpected_answers"] += 1
                return
            if frame.verb == "A":
                yield Acked(a[0], verb)
            else:
                self.counts["refused_by_firmware"] += 1
                yield Refused(a[0], verb, a[1])
        elif frame.verb == "T":
            flags = a[5]
            if self.state is State.READY and not flags & 4:
                self.state = State.HANDSHAKING
                self._pending.clear()
                self.counts["resets"] += 1
                yield ResetDetected("a report says the firmware is not handshaken")
            yield Report(a[0], a[1], a[2], a[3], a[4], bool(flags & 1), bool(flags & 2),
                         bool(flags & 4))  # fmt: skip
        elif frame.verb == "W":
            self.counts["watchdog_stops"] += 1
            yield WatchdogStopped(a[0])
        elif frame.verb == "E":
            kind = LineError(a[0]) if a[0] in LineError._value2member_map_ else LineError.SYNTAX
            self.counts[f"firmware_refused_{kind.name.lower()}"] += 1
            yield FirmwareRefusedLine(kind, a[1])


def tick_delta(previous: int, current: int) -> int:
    """Encoder ticks between two readings of a counter that wraps at 2**32 (signed)."""
    delta = (current - previous) % 2**32
    return delta - 2**32 if delta >= 2**31 else delta
