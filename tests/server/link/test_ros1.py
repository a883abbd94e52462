"""The .msg definitions, the ROS 1 codec and the per-form frame encoder, without a server."""

from __future__ import annotations

import base64

import cbor2
import numpy as np
import orjson
import pytest

from rover_agent import definitions
from rover_agent.msgs import MESSAGE_TYPES, TOPICS
from server.link.encodings import Compression, FrameEncoder
from server.link.ros1 import EncodeError, MissingDefinition, Ros1Codec
from server.link.topics import TOPIC_RULES

ODOM = {
    "header": {"seq": 7, "stamp": {"secs": 1_700_000_000, "nsecs": 250}, "frame_id": "odom"},
    "child_frame_id": "base_link",
    "pose": {
        "pose": {"position": {"x": 1.5, "y": -2.0, "z": 0.0}, "orientation": {"w": 1.0}},
        "covariance": [float(i) for i in range(36)],
    },
}


@pytest.fixture(scope="module")
def codec() -> Ros1Codec:
    return Ros1Codec()


def test_every_type_the_link_carries_has_a_definition() -> None:
    carried = {rule.type for rule in TOPIC_RULES} | {spec.type for spec in TOPICS}
    assert carried - set(definitions.known_types()) == set()


@pytest.mark.parametrize("ros_type", sorted(MESSAGE_TYPES))
def test_the_pydantic_models_name_the_fields_the_definitions_do(ros_type: str) -> None:
    if ros_type == "time":
        return
    fields, _ = definitions.parse(ros_type)
    assert [f.name for f in fields] == list(MESSAGE_TYPES[ros_type].model_fields)


def test_full_text_is_the_ros1_concatenation_with_each_dependency_once() -> None:
    text = definitions.full_text("geometry_msgs/PoseWithCovarianceStamped")
    sections = text.split("\n" + "=" * 80 + "\n")
    assert sections[0].strip().endswith("PoseWithCovariance pose")
    names = [section.splitlines()[0] for section in sections[1:]]
    assert names == [
        "MSG: std_msgs/Header",
        "MSG: geometry_msgs/PoseWithCovariance",
        "MSG: geometry_msgs/Pose",
        "MSG: geometry_msgs/Point",
        "MSG: geometry_msgs/Quaternion",
    ]
    with pytest.raises(MissingDefinition, match="acme_msgs/Thing"):
        definitions.full_text("acme_msgs/Thing")


def test_serialized_odometry_reads_back_with_defaults_filled(codec: Ros1Codec) -> None:
    raw = codec.serialize("nav_msgs/Odometry", ODOM)
    back = codec.deserialize("nav_msgs/Odometry", raw)
    assert back.header.seq == 7 and back.header.stamp.sec == 1_700_000_000
    assert back.header.stamp.nanosec == 250 and back.child_frame_id == "base_link"
    assert back.pose.pose.position.y == -2.0 and back.pose.pose.orientation.w == 1.0
    assert list(back.pose.covariance) == [float(i) for i in range(36)]
    assert back.twist.twist.linear.x == 0.0  # left out: zero, as rosbridge fills it
    assert len(back.twist.covariance) == 36


def test_picture_bytes_survive_base64_and_cbor_has_them_as_bytes(codec: Ros1Codec) -> None:
    data = bytes(range(256)) * 40
    msg = {"format": "jpeg", "data": base64.b64encode(data).decode()}
    back = codec.deserialize("sensor_msgs/CompressedImage", codec.serialize(
        "sensor_msgs/CompressedImage", msg
    ))  # fmt: skip
    assert bytes(back.data) == data
    values = codec.cbor_values("sensor_msgs/CompressedImage", msg)
    assert values["data"] == data and values["header"]["stamp"] == {"secs": 0, "nsecs": 0}
    covariance = codec.cbor_values("nav_msgs/Odometry", ODOM)["pose"]["covariance"]
    assert covariance.tag == 86  # float64 little-endian typed array, as rosbridge tags it
    assert np.frombuffer(covariance.value, "<f8").tolist() == [float(i) for i in range(36)]


@pytest.mark.parametrize(
    ("msg", "field"),
    [
        ({"header": {"seq": -1}}, "header.seq"),
        ({"header": {"stamp": {"secs": "now"}}}, "header.stamp"),
        ({"child_frame_id": 5}, "child_frame_id"),
        ({"pose": {"covariance": [0.0] * 35}}, "pose.covariance"),
        ({"pose": {"pose": {"position": {"x": True}}}}, "pose.pose.position.x"),
        ({"pose": "here"}, "pose"),
    ],
)
def test_a_message_that_does_not_fit_names_the_field(
    codec: Ros1Codec, msg: dict[str, object], field: str
) -> None:
    with pytest.raises(EncodeError) as caught:
        codec.serialize("nav_msgs/Odometry", msg)
    assert caught.value.field.startswith(field), caught.value


def test_a_team_simulation_snapshot_serializes_its_named_parts(codec: Ros1Codec) -> None:
    from teamsim.config import load_config
    from teamsim.simulation import Simulation

    sim = Simulation(load_config("3"), seed=1)
    sim.run(10.0)
    state = {**sim.snapshot(), "run_id": 4, "speed": 10.0, "restarts": 0, "history": {}}
    back = codec.deserialize("marsyard_msgs/TeamState", codec.serialize(
        "marsyard_msgs/TeamState", state
    ))  # fmt: skip
    assert back.case == "3" and back.time_s == state["time_s"] and back.run_id == 4
    assert [a.name for a in back.agents] == [a["name"] for a in state["agents"]]
    assert back.agents[1].pose.x == state["agents"][1]["pose"]["x"]
    assert back.progress.imaged_truth == state["progress"]["imaged_truth"]


def test_each_frame_is_encoded_once_per_form_however_many_viewers() -> None:
    encoder = FrameEncoder(clock=lambda: 1_700_000_000.5)
    frame = orjson.dumps({"op": "publish", "topic": "/odom", "msg": ODOM}).decode()
    for _viewer in range(50):
        raw = encoder.encode("run:1:/odom", "nav_msgs/Odometry", frame, Compression.cbor_raw)
        typed = encoder.encode("run:1:/odom", "nav_msgs/Odometry", frame, Compression.cbor)
    assert encoder.encoded == 2
    assert isinstance(raw, bytes) and isinstance(typed, bytes)
    body = cbor2.loads(raw)
    assert body["op"] == "publish" and body["topic"] == "/odom"
    assert body["msg"]["secs"] == 1_700_000_000 and body["msg"]["nsecs"] == 500_000_000
    assert body["msg"]["bytes"] == Ros1Codec().serialize("nav_msgs/Odometry", ODOM)
    assert cbor2.loads(typed)["msg"]["child_frame_id"] == "base_link"


def test_a_type_without_definition_is_refused_for_cbor_raw_and_kept_for_cbor() -> None:
    encoder = FrameEncoder()
    frame = orjson.dumps({"op": "publish", "topic": "/odom", "msg": {"a": 1}}).decode()
    assert isinstance(
        encoder.encode("c", "acme_msgs/Thing", frame, Compression.cbor_raw), MissingDefinition
    )
    typed = encoder.encode("c", "acme_msgs/Thing", frame, Compression.cbor)
    assert isinstance(typed, bytes) and cbor2.loads(typed)["msg"] == {"a": 1}
