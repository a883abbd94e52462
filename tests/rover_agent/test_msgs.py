"""The link's message types in rosbridge JSON form, and the topic table."""

from __future__ import annotations

import json
import math
from typing import Any

import cv2
import numpy as np
import pytest

from rover_agent import msgs
from rover_agent.msgs import (
    CompressedImage,
    Event,
    InFlight,
    LinkLine,
    LinkState,
    MessageError,
    Odometry,
    PoolEntry,
    PoseWithCovarianceStamped,
    Quaternion,
    RosMessage,
    RoverStatus,
    Script,
    Time,
    Twist,
)
from rover_agent.script import Program, ScriptError, ScriptLimits, parse_script


def wire(message: RosMessage) -> Any:
    """What crosses a websocket: the JSON text, parsed again."""
    return json.loads(json.dumps(message.to_ros(), allow_nan=False))


def jpeg(seed: int) -> bytes:
    image = np.random.default_rng(seed).integers(0, 256, (24, 32, 3), dtype=np.uint8)
    ok, encoded = cv2.imencode(".jpg", image)
    assert ok
    return encoded.tobytes()


SAMPLES: list[RosMessage] = [
    Twist.from_ros({"linear": {"x": 0.2}, "angular": {"z": -0.5}}),
    Odometry.from_ros(
        {
            "header": {"seq": 3, "stamp": {"secs": 10, "nsecs": 5}, "frame_id": "odom"},
            "child_frame_id": "base_link",
            "pose": {"pose": {"position": {"x": 1.0, "y": 2.0}}, "covariance": [0.1] * 36},
        }
    ),
    PoseWithCovarianceStamped.from_ros(
        {"pose": {"pose": {"orientation": Quaternion.from_yaw(1.0).to_ros()}}}
    ),
    CompressedImage(data=jpeg(1), format="jpeg"),
    Event(
        kind="step_done",
        command_id="c-1",
        step=3,
        line=4,
        message="forward 1 done",
        stamp=Time.from_seconds(1700000000.25),
    ),
    Event(kind="pool_changed", command_id="c-2", status="preempted", priority=80),
    RoverStatus(
        battery_voltage=7.4,
        battery_percentage=81.5,
        health="warning",
        health_message="left wheel slipping",
        localized=True,
        active_command_id="c-1",
        pool=[PoolEntry(command_id="c-1", kind="script", priority=50, status="active")],
    ),
    LinkState(
        uplink=LinkLine(delay_s=5.0, open=True, next_change=Time.from_seconds(100.5)),
        downlink=LinkLine(delay_s=7.5, open=False, bandwidth_bps=9600),
        in_flight=[
            InFlight(id="m-1", topic="/marsyard/script", direction="up", due=Time(secs=105)),
        ],
    ),
    Script.from_ros(parse_script("forward 1\ncapture mast").to_message("s-1")),
    msgs.EmergencyStop(stamp=Time(secs=5), reason="rover near the stairs", issued_by="teacher"),
]


@pytest.mark.parametrize("message", SAMPLES, ids=lambda m: m.ros_type)
def test_every_message_round_trips_through_rosbridge_json(message: RosMessage) -> None:
    again = type(message).from_ros(wire(message))
    assert again == message
    assert again.to_ros() == message.to_ros()


def test_missing_fields_of_standard_messages_default_as_rosbridge_fills_them() -> None:
    twist = Twist.from_ros({"linear": {"x": 0.1}})
    assert (twist.linear.x, twist.linear.y, twist.angular.z) == (0.1, 0.0, 0.0)
    odom = Odometry.from_ros({})
    assert odom.pose.pose.orientation.w == 1.0
    assert odom.pose.covariance == [0.0] * 36
    assert Twist.from_ros({"linear": {"x": 1}, "unknown": 1}).linear.x == 1.0


def test_compressed_image_data_is_base64_on_the_wire_and_bytes_here() -> None:
    data = jpeg(2)
    on_wire = CompressedImage(data=data).to_ros()
    assert isinstance(on_wire["data"], str)
    decoded = CompressedImage.from_ros(on_wire)
    assert decoded.data == data
    image = cv2.imdecode(np.frombuffer(decoded.data, np.uint8), cv2.IMREAD_COLOR)
    assert image is not None
    assert image.shape == (24, 32, 3)
    assert CompressedImage.from_ros({"data": [255, 216, 255]}).data == b"\xff\xd8\xff"


def test_times_convert_and_accept_ros2_names() -> None:
    stamp = Time.from_seconds(12.5)
    assert (stamp.secs, stamp.nsecs) == (12, 500_000_000)
    assert stamp.to_seconds() == 12.5
    assert Time.from_ros({"sec": 3, "nanosec": 7}) == Time(secs=3, nsecs=7)
    with pytest.raises(ValueError):
        Time.from_seconds(math.nan)


def test_quaternion_yaw_round_trips() -> None:
    for yaw in np.random.default_rng(3).uniform(-math.pi, math.pi, 20):
        assert Quaternion.from_yaw(float(yaw)).yaw() == pytest.approx(float(yaw))


@pytest.mark.parametrize(
    ("model", "data", "field"),
    [
        (Twist, {"linear": {"x": "fast"}}, "linear.x"),
        (Twist, {"linear": {"x": math.nan}}, "linear.x"),
        (Odometry, {"pose": {"covariance": [0.0] * 3}}, "pose.covariance"),
        (Odometry, {"header": {"stamp": {"secs": -1}}}, "header.stamp.secs"),
        (CompressedImage, {"data": "not base64!"}, "data"),
        (Event, {"kind": "exploded"}, "kind"),
        (Event, {"kind": "step_done", "step": "3"}, "step"),
        (Event, {"kind": "step_done", "line": True}, "line"),
        (Event, {"kind": "refused", "comand_id": "c"}, "comand_id"),
        (Event, {"kind": "pool_changed", "status": "asleep"}, "status"),
        (RoverStatus, {"battery_voltage": 7.0, "battery_percentage": 150}, "battery_percentage"),
        (RoverStatus, {"battery_percentage": 50}, "battery_voltage"),
        (LinkState, {"uplink": {"delay_s": 1}}, "downlink"),
        (LinkState, {"uplink": {"delay_s": -1}, "downlink": {"delay_s": 1}}, "uplink.delay_s"),
        (Script, {"id": "", "text": "scan"}, "id"),
        (
            Script,
            {"id": "s", "text": "x", "steps": [{"index": 0, "line": 1, "op": "fly"}]},
            "steps.0.op",
        ),
        (
            Script,
            {
                "id": "s",
                "text": "x",
                "steps": [{"index": 0, "line": 1, "op": "goto", "args": [1.0]}],
            },
            "args",
        ),
    ],
)
def test_validation_errors_name_the_field(model: type[RosMessage], data: Any, field: str) -> None:
    with pytest.raises(MessageError) as caught:
        model.from_ros(data)
    error = caught.value
    assert any(field in path or field in problem for path, problem in error.errors), error.errors
    assert str(error).startswith(model.ros_type)


def test_topic_table_matches_the_design() -> None:
    table = [(t.name, t.type, t.direction) for t in msgs.TOPICS]
    assert table == [
        ("/cmd_vel", "geometry_msgs/Twist", "up"),
        ("/marsyard/script", "marsyard_msgs/Script", "up"),
        ("/odom", "nav_msgs/Odometry", "down"),
        ("/localization/pose", "geometry_msgs/PoseWithCovarianceStamped", "down"),
        ("/camera/NAME/image/compressed", "sensor_msgs/CompressedImage", "down"),
        ("/marsyard/events", "marsyard_msgs/Event", "down"),
        ("/marsyard/status", "marsyard_msgs/RoverStatus", "down"),
        ("/marsyard/link", "marsyard_msgs/LinkState", "link"),
        ("/sim/ground_truth", "geometry_msgs/PoseStamped", "down"),
    ]
    for spec in (*msgs.TOPICS, msgs.ESTOP_TOPIC):
        assert spec.model.ros_type == spec.type
        assert msgs.MESSAGE_TYPES[spec.type] is spec.model


def test_topics_are_found_by_name_cameras_by_pattern() -> None:
    assert msgs.topic_spec("/odom").type == "nav_msgs/Odometry"  # type: ignore[union-attr]
    front = msgs.camera_topic("front")
    assert front == "/camera/front/image/compressed"
    assert msgs.topic_spec(front).model is CompressedImage  # type: ignore[union-attr]
    for unknown in ["/camera//image/compressed", "/camera/a/b/image/compressed", "/odometry"]:
        assert msgs.topic_spec(unknown) is None
    message = msgs.parse_topic_message("/cmd_vel", {"angular": {"z": 0.3}})
    assert isinstance(message, Twist) and message.angular.z == 0.3
    with pytest.raises(KeyError):
        msgs.parse_topic_message("/nope", {})
    with pytest.raises(MessageError, match=r"linear\.x"):
        msgs.parse_topic_message("/cmd_vel", {"linear": {"x": "1"}})


# ---- the Script message and programs ----


def test_a_program_round_trips_through_its_script_message() -> None:
    text = "# lap\nspeed 0.3\nrepeat 2 {\n  forward 1.5\n  turn -90\n}\ncapture mast\ngoto 1 2\n"
    program = parse_script(text)
    message = json.loads(json.dumps(program.to_message("script-7")))
    assert (message["id"], message["text"]) == ("script-7", text)
    assert message["steps"][1] == {
        "index": 1,
        "line": 4,
        "op": "forward",
        "args": [1.5],
        "camera": "",
    }
    assert message["steps"][5] == {
        "index": 5,
        "line": 7,
        "op": "capture",
        "args": [],
        "camera": "mast",
    }
    again = Program.from_message(message)
    assert again == program
    assert again.expand() == program.expand()


def test_a_program_built_in_code_sends_its_canonical_text() -> None:
    from rover_agent.script import Forward, Repeat, Scan

    built = Program((Repeat(2, (Forward(1.0), Scan())),))
    message = built.to_message("s")
    assert message["text"] == built.format()
    assert [s["line"] for s in message["steps"]] == [2, 3, 2, 3]
    assert Program.from_message(message) == built


def test_a_message_whose_steps_disagree_with_its_text_is_refused() -> None:
    message = parse_script("forward 1\nturn 90").to_message("s")
    message["steps"][1]["args"] = [180.0]
    with pytest.raises(ScriptError, match="step 1 does not match"):
        Program.from_message(message)
    message["steps"] = message["steps"][:1]
    with pytest.raises(ScriptError, match="1 steps, its text 2"):
        Program.from_message(message)


def test_the_receiver_checks_the_text_against_its_own_limits() -> None:
    message = parse_script("speed 0.8\nforward 1").to_message("s")
    with pytest.raises(ScriptError) as caught:
        Program.from_message(message, ScriptLimits(max_speed_mps=0.5))
    assert [(i.line, i.column) for i in caught.value.issues] == [(1, 7)]
    with pytest.raises(MessageError, match="text"):
        Program.from_message({"id": "s", "steps": []})
