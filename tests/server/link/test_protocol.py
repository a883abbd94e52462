"""The rosbridge core fed raw frame text: every op, and every way a frame can be wrong."""

from __future__ import annotations

import orjson
import pytest

from server.link.protocol import (
    CallService,
    ProtocolError,
    ProtocolState,
    Publish,
    RateLimiter,
    ServiceResponse,
    SetLevel,
    StatusLevel,
    Subscribe,
    parse_frame,
)

LIMIT = 64 * 1024


def test_publish_keeps_its_id_and_the_raw_frame() -> None:
    text = '{"op":"publish","id":"publish:/cmd_vel:3","topic":"/cmd_vel","msg":{"linear":{"x":1}}}'
    op = parse_frame(text, LIMIT)
    assert isinstance(op, Publish)
    assert (op.topic, op.id, op.msg, op.raw) == (
        "/cmd_vel",
        "publish:/cmd_vel:3",
        {"linear": {"x": 1}},
        text,
    )


def test_subscribe_reads_throttle_and_queue_length() -> None:
    op = parse_frame(
        '{"op":"subscribe","id":"s1","topic":"odom","type":"nav_msgs/Odometry",'
        '"throttle_rate":100,"queue_length":2,"compression":"none"}',
        LIMIT,
    )
    assert op == Subscribe("/odom", "s1", "nav_msgs/Odometry", 100, 2)


def test_services_both_ways() -> None:
    call = parse_frame('{"op":"call_service","id":7,"service":"/add","args":{"a":1}}', LIMIT)
    assert call == CallService("/add", {"a": 1}, 7)
    reply = parse_frame(
        '{"op":"service_response","id":"c1","service":"/add","values":{"s":2},"result":true}',
        LIMIT,
    )
    assert reply == ServiceResponse("/add", {"s": 2}, True, "c1")


@pytest.mark.parametrize(
    ("text", "fragment", "frame_id"),
    [
        ('{"op":"publish","id":"p1","topic":"/cmd_vel","msg":', "malformed JSON", "p1"),
        ('{"op":"fly","id":"x9"}', "unknown op 'fly'", "x9"),
        ('{"id":"n1","topic":"/a"}', "missing field 'op'", "n1"),
        ('{"op":"publish","id":"m1","msg":{}}', "missing field 'topic'", "m1"),
        (
            '{"op":"publish","id":"t1","topic":"/cmd_vel","msg":[1]}',
            "'msg' must be an object",
            "t1",
        ),
        ('{"op":"publish","id":"t2","topic":7,"msg":{}}', "'topic' must be a string", "t2"),
        ('{"op":"subscribe","id":"t3","topic":"/odom","throttle_rate":"x"}', "throttle_rate", "t3"),
        ('{"op":"subscribe","id":"t4","topic":"/odom","queue_length":true}', "queue_length", "t4"),
        ('{"op":"subscribe","id":"t5","topic":"bad name!"}', "not a valid ROS name", "t5"),
        ('{"op":"set_level","id":"l1","level":"loud"}', "field 'level'", "l1"),
        ('{"op":"publish","id":"b1","topic":"/a","msg":{},"latch":"yes"}', "'latch'", "b1"),
        ("[1, 2]", "must be a JSON object", None),
        ('{"op":3,"id":"o1"}', "'op' must be a string", "o1"),
        ('{"op":"publish","id":{"x":1},"topic":"/a","msg":{}}', "'id' must be", None),
    ],
)
def test_bad_frames_name_the_problem_and_keep_the_id(
    text: str, fragment: str, frame_id: str | None
) -> None:
    error = parse_frame(text, LIMIT)
    assert isinstance(error, ProtocolError)
    assert fragment in error.message
    assert error.id == frame_id


def test_oversized_frame_is_refused_with_its_id() -> None:
    big = orjson.dumps(
        {"op": "publish", "id": "big-1", "topic": "/cmd_vel", "msg": {"x": "a" * LIMIT}}
    ).decode()
    error = parse_frame(big, LIMIT)
    assert isinstance(error, ProtocolError)
    assert "too large" in error.message and error.id == "big-1"
    # multi-byte characters count in bytes, not characters
    wide = '{"op":"publish","id":"w","topic":"/a","msg":{"x":"' + "é" * (LIMIT // 2 + 10) + '"}}'
    assert isinstance(parse_frame(wide, LIMIT), ProtocolError)
    assert isinstance(parse_frame(wide.encode(), LIMIT), ProtocolError)


def test_status_only_at_or_above_the_level_the_client_set() -> None:
    state = ProtocolState()
    assert state.status(StatusLevel.error, "bad", "x") is None  # roslibpy never asked
    op = parse_frame('{"op":"set_level","level":"info","id":"lvl"}', LIMIT)
    assert isinstance(op, SetLevel)
    state.apply(op)
    frame = state.status(StatusLevel.warning, "careful", "p7", due=12.5)
    assert frame is not None
    assert orjson.loads(frame) == {
        "op": "status",
        "level": "warning",
        "msg": "careful",
        "id": "p7",
        "due": 12.5,
    }
    state.apply(SetLevel(StatusLevel.error))
    assert state.status(StatusLevel.info, "fine") is None
    assert state.status(StatusLevel.error, "broken") is not None


def test_rate_limiter_allows_a_burst_then_the_rate() -> None:
    limiter = RateLimiter(rate_per_s=10.0, burst=5.0)
    allowed = [limiter.allow(100.0) for _ in range(8)]
    assert allowed == [True] * 5 + [False] * 3
    assert limiter.allow(100.11) and not limiter.allow(100.11)
