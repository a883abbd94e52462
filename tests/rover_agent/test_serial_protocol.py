"""The serial protocol core fed raw bytes: no port, no event loop."""

from __future__ import annotations

import binascii

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rover_agent.backends.serial_protocol import (
    LINE_MAX,
    Acked,
    Booted,
    Frame,
    Handshaken,
    LineError,
    LineReader,
    LineRefused,
    LinesLost,
    Report,
    ResetDetected,
    SerialProtocol,
    State,
    VersionMismatch,
    encode,
    parse_line,
    tick_delta,
)

# derandomized: the same examples every run, so a CRC-16 collision (1 in 65536 for an
# arbitrary change) could never make the suite flaky; the guaranteed cases are separate
FIXED = settings(derandomize=True, max_examples=300, suppress_health_check=[HealthCheck.too_slow])

verbs = st.sampled_from("ABEHMNPRSTVWX")
seqs = st.integers(0, 65535)
small_args = st.lists(st.integers(-(2**31), 2**31 - 1), max_size=3)
frames = st.builds(lambda v, s, a: Frame(v, s, tuple(a)), verbs, seqs, small_args)


def test_crc_is_ccitt_false_as_the_firmware_computes_it():
    assert binascii.crc_hqx(b"123456789", 0xFFFF) == 0x29B1  # the standard check value
    assert encode("P", 7) == b"P 7*%04X\n" % binascii.crc_hqx(b"P 7", 0xFFFF)


@given(frames)
def test_a_frame_round_trips(frame):
    line = encode(frame.verb, frame.seq, *frame.args)
    assert len(line) <= LINE_MAX + 1 and line.endswith(b"\n")
    assert parse_line(line[:-1]) == frame


@given(frames, st.data())
def test_any_burst_of_up_to_16_bits_is_detected(frame, data):
    line = bytearray(encode(frame.verb, frame.seq, *frame.args)[:-1])
    at = data.draw(st.integers(0, len(line) - 2))
    new = data.draw(st.binary(min_size=2, max_size=2))
    corrupted = bytes(line[:at]) + new + bytes(line[at + 2 :])
    result = parse_line(corrupted)
    assert isinstance(result, LineError) or corrupted == bytes(line)


@given(frames, st.data())
def test_up_to_three_flipped_bits_are_detected(frame, data):
    line = bytearray(encode(frame.verb, frame.seq, *frame.args)[:-1])
    bits = data.draw(st.sets(st.integers(0, len(line) * 8 - 1), min_size=1, max_size=3))
    for bit in bits:
        line[bit // 8] ^= 1 << (bit % 8)
    assert isinstance(parse_line(bytes(line)), LineError)


corruption = st.one_of(
    st.tuples(st.just("replace"), st.integers(0, 200), st.binary(min_size=1, max_size=8)),
    st.tuples(st.just("insert"), st.integers(0, 200), st.binary(min_size=1, max_size=80)),
    st.tuples(st.just("delete"), st.integers(0, 200), st.integers(1, 30)),
)


@FIXED
@given(st.lists(frames, min_size=1, max_size=6), st.lists(corruption, max_size=4))
def test_any_corruption_of_a_stream_is_detected_or_harmless(sent, changes):
    """Whatever happens to the bytes, every frame read is one that was sent (harmless) and
    every other line is refused and counted."""
    stream = bytearray(b"".join(encode(f.verb, f.seq, *f.args) for f in sent))
    for kind, at, what in changes:
        at = at % (len(stream) + 1)
        if kind == "replace":
            stream[at : at + len(what)] = what  # type: ignore[arg-type]
        elif kind == "insert":
            stream[at:at] = what  # type: ignore[index]
        else:
            del stream[at : at + what]  # type: ignore[operator]
    reader, accepted, refused = LineReader(), [], 0
    for line in reader.feed(bytes(stream)):
        result = line if isinstance(line, LineError) else parse_line(line)
        if isinstance(result, LineError):
            refused += 1
        else:
            accepted.append(result)
    assert all(frame in sent for frame in accepted)
    complete_lines = bytes(stream).count(b"\n")
    assert len(accepted) + refused == complete_lines


def test_the_reader_is_bounded_and_counts_an_over_long_line():
    reader = LineReader(limit=16)
    out = list(reader.feed(b"x" * 10))
    out += list(reader.feed(b"y" * 10_000))  # never held: the limit is a security bound
    assert out == [] and len(reader._buffer) == 0
    assert list(reader.feed(b"zz\nP 1*0000\n")) == [LineError.TOO_LONG, b"P 1*0000"]


@given(st.binary(max_size=300), st.integers(1, 50))
def test_garbage_in_any_chunks_never_raises_and_acts_on_nothing(noise, chunk):
    protocol = SerialProtocol()
    events = []
    for start in range(0, len(noise), chunk):
        events += protocol.receive(noise[start : start + chunk])
    assert all(isinstance(event, LineRefused | LinesLost) for event in events)
    assert protocol.state is State.HANDSHAKING


def answer(protocol: SerialProtocol, verb: str, seq: int, *args: int) -> list:
    return protocol.receive(encode(verb, seq, *args))


def test_handshake_then_a_reset_restarts_it():
    protocol = SerialProtocol()
    seq, line = protocol.hello()
    assert parse_line(line[:-1]) == Frame("H", seq, (1,))
    assert answer(protocol, "V", 0, seq, 1, 1, 0, 1) == [Handshaken(1, "1.0", 1)]
    assert protocol.state is State.READY
    seq, _ = protocol.motors(100, -100)
    assert answer(protocol, "A", 1, seq) == [Acked(seq, "M")]
    events = answer(protocol, "B", 0, 1, 1, 0, 8)
    assert events == [Booted(1, "1.0", 8, was_ready=True)]
    assert protocol.state is State.HANDSHAKING and protocol.counts["resets"] == 1


def test_a_reset_whose_banner_was_lost_is_detected_from_the_reports():
    protocol = SerialProtocol()
    seq, _ = protocol.hello()
    answer(protocol, "V", 7, seq, 1, 1, 0, 1)
    answer(protocol, "T", 8, 20, 0, 0, 0, 7400, 4)
    events = answer(protocol, "T", 1, 20, 0, 0, 0, 7400, 0)  # numbering restarted, no banner
    assert events[0] == ResetDetected("a report says the firmware is not handshaken")
    assert protocol.state is State.HANDSHAKING
    assert protocol.counts["resets"] == 1 and protocol.counts["lines_lost"] == 0


def test_a_wrong_firmware_version_is_refused_naming_the_versions_that_fit():
    protocol = SerialProtocol()
    seq, _ = protocol.hello()
    [event] = answer(protocol, "V", 0, seq, 2, 2, 1, 1)
    assert isinstance(event, VersionMismatch) and protocol.state is State.INCOMPATIBLE
    assert "protocol 2" in event.message and "speaks protocol 1" in event.message


def test_lost_lines_reports_and_answers_to_nothing_are_counted():
    protocol = SerialProtocol()
    answer(protocol, "T", 0, 20, 0, 0, 0, 7400, 0)
    events = answer(protocol, "T", 3, 40, 5, -5, 120, 7400, 6)
    assert events[0] == LinesLost(2)
    assert events[1] == Report(40, 5, -5, 120, 7400, False, True, True)
    assert answer(protocol, "A", 4, 999) == [] and protocol.counts["unexpected_answers"] == 1


def test_encoder_counters_wrap():
    assert tick_delta(2**31 - 10, -(2**31) + 5) == 15
    assert tick_delta(5, -5) == -10
