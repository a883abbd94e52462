"""The rover daemon's cores without a socket: link frames, deadman, at-most-once, scripts, CLI."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from localization.yard import load_yard
from rover_agent.cli import main, read_config
from rover_agent.daemon import Brain, DaemonConfig, SimBackend
from rover_agent.link import Inbound, LinkCore, Outbox, Problem, rover_url
from rover_agent.msgs import Event, Odometry, Script, Twist
from rover_agent.script import ScriptLimits, parse_script

TWIST = {"linear": {"x": 0.2, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": 0.1}}


def twist_frame(frame_id: str) -> str:
    return json.dumps({"op": "publish", "id": frame_id, "topic": "/cmd_vel", "msg": TWIST})


def script_inbound(text: str, script_id: str, frame_id: str = "") -> Inbound:
    message = parse_script(text, ScriptLimits()).to_message(script_id)
    frame = json.dumps(
        {"op": "publish", "id": frame_id, "topic": "/marsyard/script", "msg": message}
    )
    item = LinkCore().receive(frame)
    assert isinstance(item, Inbound)
    return item


# ---- the link core, raw frames in ----


def test_hello_advertises_down_topics_and_subscribes_commands() -> None:
    frames = [json.loads(f) for f in LinkCore().hello()]
    advertised = {f["topic"]: f["type"] for f in frames if f["op"] == "advertise"}
    subscribed = {f["topic"]: f["type"] for f in frames if f["op"] == "subscribe"}
    assert advertised["/odom"] == "nav_msgs/Odometry"
    assert advertised["/marsyard/events"] == "marsyard_msgs/Event"
    assert subscribed == {
        "/cmd_vel": "geometry_msgs/Twist",
        "/marsyard/script": "marsyard_msgs/Script",
    }


def test_core_turns_a_publish_frame_into_a_validated_command() -> None:
    item = LinkCore().receive(twist_frame("r1u7"))
    assert isinstance(item, Inbound)
    assert item.topic == "/cmd_vel" and item.frame_id == "r1u7"
    assert isinstance(item.message, Twist) and item.message.linear.x == 0.2


@pytest.mark.parametrize(
    ("frame", "words"),
    [
        ("not json", "not JSON"),
        ("[1, 2]", "not a JSON object"),
        ('{"op": "publish", "topic": "/odom", "msg": {}}', "not a command topic"),
        ('{"op": "publish", "topic": "/cmd_vel", "msg": {"linear": {"x": "fast"}}}', "linear.x"),
        ('{"op": "status", "level": "error", "msg": "nope"}', "nope"),
    ],
)
def test_core_reports_unusable_frames_without_failing(frame: str, words: str) -> None:
    item = LinkCore().receive(frame)
    assert isinstance(item, Problem) and words in item.text


def test_outbox_drops_oldest_telemetry_first_and_never_events() -> None:
    box = Outbox(max_telemetry=3)
    box.put("event-0", durable=True)
    for i in range(6):
        box.put(f"odom-{i}", durable=False)
    box.put("event-1", durable=True)
    sent = []
    while box:
        sent.append(box.peek())
        box.pop()
    assert sent == ["event-0", "odom-3", "odom-4", "odom-5", "event-1"]
    assert box.dropped == 3


def test_rover_url_from_the_server_url() -> None:
    assert rover_url("http://127.0.0.1:8000/") == "ws://127.0.0.1:8000/ws/rover"
    assert rover_url("https://yard.example") == "wss://yard.example/ws/rover"
    with pytest.raises(ValueError, match="http"):
        rover_url("ftp://x")


# ---- deadman, at-most-once, scripts on a fake clock ----


def test_deadman_stops_a_stream_that_stops_on_the_receipt_clock() -> None:
    brain = Brain(DaemonConfig(deadman_s=0.5), wall=lambda: 1000.0)
    core, pose = LinkCore(), np.zeros(3)
    for n, now in enumerate([10.0, 10.3, 10.6]):  # a delayed stream still drives
        item = core.receive(twist_frame(f"f{n}"))
        assert isinstance(item, Inbound)
        brain.on_inbound(item, now)
        v, w, _ = brain.tick(now + 0.1, pose, False)
        assert (v, w) == (0.2, 0.1)
    assert brain.tick(11.05, pose, False)[:2] == (0.2, 0.1)  # 0.45 s after the last
    assert brain.tick(11.2, pose, False)[:2] == (0.0, 0.0)  # 0.6 s: stopped


def test_teleop_is_clamped_to_the_speed_limit() -> None:
    brain = Brain(DaemonConfig(max_speed_mps=0.1))
    fast = json.dumps({"op": "publish", "topic": "/cmd_vel", "msg": {"linear": {"x": 3.0}}})
    item = LinkCore().receive(fast)
    assert isinstance(item, Inbound)
    brain.on_inbound(item, 0.0)
    assert brain.tick(0.1, np.zeros(3), False)[0] == 0.1


def run_brain(brain: Brain, seconds: float, dt: float = 0.1) -> tuple[list[Event], SimBackend]:
    """Drive a sim body with the brain on a fake clock; all events."""
    backend = SimBackend(load_yard("mini"), brain.config)
    events: list[Event] = []
    collided, now = False, 0.0
    for _ in range(round(seconds / dt)):
        v, w, new = brain.tick(now, backend.odom_pose, collided)
        events += new
        collided = backend.drive(v, w, dt)
        now += dt
    return events, backend


def test_a_command_id_runs_at_most_once() -> None:
    brain = Brain(DaemonConfig())
    assert brain.on_inbound(script_inbound("forward 0.2", "s1", "m1"), 0.0) == []
    assert brain.on_inbound(script_inbound("forward 0.2", "s1", "m1"), 0.0) == []  # same frame
    again = brain.on_inbound(script_inbound("forward 0.2", "s1", "m2"), 0.0)  # same script id
    assert [e.kind for e in again] == ["refused"] and again[0].command_id == "s1"
    events, backend = run_brain(brain, 5.0)
    assert [e.kind for e in events].count("script_done") == 1
    assert float(backend.odom_pose[0]) == pytest.approx(1.2, abs=0.02)  # once, not twice


def test_script_steps_are_bounded_moves_with_events() -> None:
    brain = Brain(DaemonConfig())
    brain.on_inbound(script_inbound("forward 0.3\nturn 90\ncapture\nwait 0.5", "s2"), 0.0)
    events, backend = run_brain(brain, 8.0)
    kinds = [(e.kind, e.step) for e in events]
    assert kinds == [
        ("script_started", -1),
        ("step_started", 0),
        ("step_done", 0),
        ("step_started", 1),
        ("step_done", 1),
        ("step_started", 2),
        ("step_failed", 2),
        ("step_started", 3),
        ("step_done", 3),
        ("script_done", -1),
    ]
    assert "not supported" in events[6].message
    x, y, heading = backend.odom_pose
    assert (x, y) == pytest.approx((1.3, 1.0), abs=0.02)
    assert heading == pytest.approx(math.pi / 2, abs=0.03)


def test_a_script_beyond_the_rovers_limits_is_refused_before_anything_moves() -> None:
    brain = Brain(DaemonConfig(max_speed_mps=0.3))
    refused = brain.on_inbound(script_inbound("forward 0.5\nspeed 0.5\nforward 1", "s3"), 0.0)
    assert [e.kind for e in refused] == ["refused"] and refused[0].command_id == "s3"
    assert "line 2" in refused[0].message and "0.3" in refused[0].message
    events, backend = run_brain(brain, 2.0)
    assert events == []
    assert float(backend.odom_pose[0]) == pytest.approx(1.0, abs=1e-6)


def test_a_script_whose_steps_do_not_match_its_text_is_refused() -> None:
    item = script_inbound("forward 0.5", "s6")
    assert isinstance(item.message, Script)
    forged = item.message.model_copy(update={"text": "forward 5"})
    refused = Brain(DaemonConfig()).on_inbound(Inbound(item.topic, forged, ""), 0.0)
    assert [e.kind for e in refused] == ["refused"] and "does not match" in refused[0].message


def test_emergency_stop_cancels_the_script_at_once() -> None:
    brain = Brain(DaemonConfig())
    brain.on_inbound(script_inbound("forward 2", "s7"), 0.0)
    run_brain(brain, 1.0)
    frame = json.dumps(
        {"op": "publish", "topic": "/marsyard/estop", "msg": {"reason": "wall", "issued_by": "t"}}
    )
    item = LinkCore().receive(frame)
    assert isinstance(item, Inbound)
    events = brain.on_inbound(item, 1.0)
    assert [e.kind for e in events] == ["emergency_stop", "step_failed", "script_failed"]
    assert "wall" in events[0].message
    assert brain.tick(1.1, np.zeros(3), False)[:2] == (0.0, 0.0)


def test_stop_cancels_the_script_and_refuses_new_commands() -> None:
    brain = Brain(DaemonConfig())
    brain.on_inbound(script_inbound("forward 2", "s4"), 0.0)
    run_brain(brain, 1.0)
    stopped = brain.stop("the rover daemon is stopping")
    assert [e.kind for e in stopped] == ["step_failed", "script_failed"]
    brain.refusing = True
    refused = brain.on_inbound(script_inbound("forward 1", "s5"), 2.0)
    assert [e.kind for e in refused] == ["refused"]
    assert brain.tick(2.1, np.zeros(3), False)[:2] == (0.0, 0.0)


def test_odometry_message_is_a_valid_nav_msgs_odometry() -> None:
    backend = SimBackend(load_yard("mini"), DaemonConfig(start=(2.0, 3.0, 90.0)))
    message = Odometry.from_ros(backend.odometry(1700000000.5))
    assert message.pose.pose.position.x == pytest.approx(2.0)
    assert message.pose.pose.orientation.yaw() == pytest.approx(math.pi / 2)
    assert message.header.frame_id == "odom"


# ---- the command line ----


def test_cli_refuses_an_unbuilt_backend(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    token = tmp_path / "token"
    token.write_text("secret\n")
    argv = ["--server", "http://x", "--rover", "r", "--token-file", str(token)]
    assert main([*argv, "--backend", "serial:/dev/ttyUSB0"]) == 2
    assert "'serial' backend is not built yet" in capsys.readouterr().err


def test_cli_names_a_missing_or_empty_token_file(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    empty = tmp_path / "empty"
    empty.write_text("  \n")
    for path, words in [(tmp_path / "nope", "cannot read"), (empty, "empty")]:
        argv = ["--server", "http://x", "--rover", "r", "--token-file", str(path)]
        assert main([*argv, "--backend", "sim"]) == 2
        err = capsys.readouterr().err
        assert str(path) in err and words in err


def test_config_errors_name_the_file_and_the_field(tmp_path: Path) -> None:
    path = tmp_path / "rover.json"
    path.write_text(json.dumps({"yard": "mini", "max_speed_mps": "fast"}))
    with pytest.raises(Exception, match=r"rover\.json: field 'max_speed_mps'"):
        read_config(path)
    path.write_text(json.dumps({"deadmen_s": 1}))
    with pytest.raises(Exception, match=r"field 'deadmen_s': unknown"):
        read_config(path)
    path.write_text(json.dumps({"start": [1, 2, 45], "deadman_s": 0.25}))
    config = read_config(path)
    assert config.start == (1.0, 2.0, 45.0) and config.deadman_s == 0.25
