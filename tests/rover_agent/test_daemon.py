"""The rover daemon's cores without a socket: link frames, deadman, at-most-once, scripts,
the command pool, limits before motion, the CLI and rover.json."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from localization.odometry import body_motion, integrate_pose
from localization.yard import load_yard
from rover_agent.backends import BackendContext, make_backend
from rover_agent.backends.sim import SimBackend
from rover_agent.brain import Brain
from rover_agent.cli import main
from rover_agent.config import ConfigError, RoverConfig, read_config
from rover_agent.link import Acked, Inbound, LinkCore, Outbox, Problem, rover_url
from rover_agent.msgs import Event, Odometry, Script, Twist
from rover_agent.script import ScriptLimits, parse_script
from rover_agent.telemetry import odometry

TWIST = {"linear": {"x": 0.2, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": 0.1}}
MINI = load_yard("mini")


def twist_frame(frame_id: str) -> str:
    return json.dumps({"op": "publish", "id": frame_id, "topic": "/cmd_vel", "msg": TWIST})


def script_inbound(
    text: str, script_id: str, frame_id: str = "", priority: int = 50, preempt: str = "resume"
) -> Inbound:
    message = parse_script(text, ScriptLimits()).to_message(script_id)
    message.update(priority=priority, preempt=preempt)
    frame = json.dumps(
        {"op": "publish", "id": frame_id, "topic": "/marsyard/script", "msg": message}
    )
    item = LinkCore().receive(frame)
    assert isinstance(item, Inbound)
    return item


def brain_for(**config: object) -> Brain:
    return Brain(RoverConfig.model_validate(config), MINI, wall=lambda: 1000.0)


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


def test_core_takes_acknowledgements_of_events_and_refusals() -> None:
    core = LinkCore()
    acked = core.receive('{"op": "status", "level": "info", "msg": "queued", "id": "ev-a-1"}')
    assert acked == Acked("ev-a-1")
    refused = core.receive(
        '{"op": "status", "level": "warning", "msg": "no active run", "id": "ev-a-2"}'
    )
    assert isinstance(refused, Acked) and "no active run" in refused.refusal
    assert core.receive('{"op": "status", "level": "info", "msg": "hello"}') is None


def drain(box: Outbox) -> list[str]:
    """Every frame the outbox holds, taken as the link sends them."""
    sent = []
    while (entry := box.take()) is not None:
        sent.append(entry.frame)
    return sent


def test_outbox_drops_oldest_telemetry_first_and_never_events() -> None:
    box = Outbox(max_telemetry=3)
    box.put("event", "event-0", "e0")
    for i in range(6):
        box.put("telemetry", f"odom-{i}")
    box.put("event", "event-1", "e1")
    sent = drain(box)
    assert sent == ["event-0", "odom-3", "odom-4", "odom-5", "event-1"]
    assert box.dropped == 3


def test_outbox_keeps_only_the_newest_frame_of_each_camera() -> None:
    box = Outbox()
    for i in range(5):
        box.put("frame", f"front-{i}", "/camera/front/image/compressed")
        box.put("frame", f"rear-{i}", "/camera/rear/image/compressed")
    box.put("event", "event-0", "e0")
    sent = drain(box)
    assert sent == ["front-4", "rear-4", "event-0"]
    assert box.dropped == 8


def test_outbox_resends_unacknowledged_events_first_and_in_order() -> None:
    box = Outbox()
    for i in range(3):
        box.put("event", f"event-{i}", f"e{i}")
    box.put("telemetry", "odom")
    drain(box)  # all sent; the link drops before any acknowledgement but e1's
    assert box.ack("e1") and not box.ack("e1")
    box.put("event", "event-3", "e3")
    assert box.pending_events() == [("e0", "event-0"), ("e2", "event-2"), ("e3", "event-3")]
    box.resend_unacked()
    sent = drain(box)
    assert sent == ["event-0", "event-2", "event-3"]
    assert box.events_waiting == 3  # none acknowledged yet


def test_rover_url_from_the_server_url() -> None:
    assert rover_url("http://127.0.0.1:8000/") == "ws://127.0.0.1:8000/ws/rover"
    assert rover_url("https://yard.example") == "wss://yard.example/ws/rover"
    with pytest.raises(ValueError, match="http"):
        rover_url("ftp://x")


# ---- deadman, at-most-once, scripts, the pool, on a fake clock and a simulated body ----


class Rig:
    """The brain driving a simulated body on a fake clock, as the daemon's loop does."""

    def __init__(self, brain: Brain) -> None:
        self.brain = brain
        self.backend = SimBackend(BackendContext(MINI, brain.config))
        start = self.backend.true_pose()
        assert start is not None
        self.pose, self.now, self.collided = start, 0.0, False

    async def drive(self, seconds: float) -> list[Event]:
        events: list[Event] = []
        for _ in range(round(seconds / 0.1)):
            v, w, new = self.brain.tick(self.now, self.pose, self.pose, self.collided, False)
            events += new
            reading = await self.backend.drive(v, w, 0.1)
            self.collided = reading.collided
            odo = reading.odometry
            assert odo is not None
            motion = body_motion(odo.left, odo.right, self.backend.geometry)
            self.pose = integrate_pose(self.pose, *motion)
            self.now += 0.1
        return events


async def drive(brain: Brain, seconds: float) -> tuple[list[Event], np.ndarray]:
    """Drive the brain's commands on a fresh simulated body; all events and the pose."""
    rig = Rig(brain)
    return await rig.drive(seconds), rig.pose


def test_deadman_stops_a_stream_that_stops_on_the_receipt_clock() -> None:
    brain = brain_for(deadman_s=0.5)
    core, pose = LinkCore(), np.array([3.0, 1.0, 0.0])
    for n, now in enumerate([10.0, 10.3, 10.6]):  # a delayed stream still drives
        item = core.receive(twist_frame(f"f{n}"))
        assert isinstance(item, Inbound)
        brain.on_inbound(item, now)
        v, w, _ = brain.tick(now + 0.1, pose, pose, False, False)
        assert (v, w) == (0.2, 0.1)
    assert brain.tick(11.05, pose, pose, False, False)[:2] == (0.2, 0.1)  # 0.45 s after
    assert brain.tick(11.2, pose, pose, False, False)[:2] == (0.0, 0.0)  # 0.6 s: stopped


def test_teleop_is_clamped_to_the_speed_limit_and_at_the_boundary() -> None:
    brain = brain_for(max_speed_mps=0.1)
    fast = json.dumps({"op": "publish", "topic": "/cmd_vel", "msg": {"linear": {"x": 3.0}}})
    item = LinkCore().receive(fast)
    assert isinstance(item, Inbound)
    brain.on_inbound(item, 0.0)
    middle = np.array([3.0, 1.0, 0.0])
    assert brain.tick(0.1, middle, middle, False, False)[0] == 0.1
    # 0.04 m further, the rover's disc (0.15 m) would cross the east wall at x = 6
    facing_the_east_wall = np.array([5.82, 1.0, 0.0])
    assert brain.tick(0.2, facing_the_east_wall, facing_the_east_wall, False, False)[0] == 0.0
    backing_away = np.array([5.82, 1.0, math.pi])
    assert brain.tick(0.3, backing_away, backing_away, False, False)[0] == 0.1


async def test_a_command_id_runs_at_most_once() -> None:
    brain = brain_for()
    accepted = brain.on_inbound(script_inbound("forward 0.2", "s1", "m1"), 0.0)
    assert [(e.kind, e.status) for e in accepted] == [
        ("pool_changed", "pending"),
        ("pool_changed", "active"),
    ]
    assert brain.on_inbound(script_inbound("forward 0.2", "s1", "m1"), 0.0) == []  # same frame
    again = brain.on_inbound(script_inbound("forward 0.2", "s1", "m2"), 0.0)  # same script id
    assert [e.kind for e in again] == ["refused"] and again[0].command_id == "s1"
    events, pose = await drive(brain, 5.0)
    assert [e.kind for e in events].count("script_done") == 1
    assert float(pose[0]) == pytest.approx(1.2, abs=0.02)  # once, not twice


async def test_script_steps_are_bounded_moves_with_events() -> None:
    brain = brain_for()
    brain.on_inbound(script_inbound("forward 0.3\nturn 90\ncapture\nwait 0.5", "s2"), 0.0)
    events: list[Event] = []
    backend = SimBackend(BackendContext(MINI, brain.config))
    pose = backend.true_pose()
    assert pose is not None
    now = 0.0
    for _ in range(80):
        v, w, new = brain.tick(now, pose, pose, False, False)
        events += new
        while brain.capture_requests:  # the daemon's camera takes the picture
            events += brain.capture_done(brain.capture_requests.popleft())
        odo = (await backend.drive(v, w, 0.1)).odometry
        assert odo is not None
        pose = integrate_pose(pose, *body_motion(odo.left, odo.right, backend.geometry))
        now += 0.1
    kinds = [(e.kind, e.step) for e in events if e.kind != "pool_changed"]
    assert kinds == [
        ("script_started", -1),
        ("step_started", 0),
        ("step_done", 0),
        ("step_started", 1),
        ("step_done", 1),
        ("step_started", 2),
        ("capture", 2),
        ("step_done", 2),
        ("step_started", 3),
        ("step_done", 3),
        ("script_done", -1),
    ]
    capture = next(e for e in events if e.kind == "capture")
    assert capture.camera == "front" and capture.line == 3
    assert capture.pose.x == pytest.approx(1.3, abs=0.02)  # the pose it was taken from
    assert [e.status for e in events if e.kind == "pool_changed"][-1] == "complete"
    x, y, heading = pose
    assert (x, y) == pytest.approx((1.3, 1.0), abs=0.02)
    assert heading == pytest.approx(math.pi / 2, abs=0.03)


async def test_a_higher_priority_script_preempts_and_the_first_resumes() -> None:
    brain = brain_for()
    rig = Rig(brain)
    events = brain.on_inbound(script_inbound("forward 1.0", "long"), 0.0)
    events += await rig.drive(2.0)  # about 0.4 m done
    events += brain.on_inbound(script_inbound("turn 90", "urgent", priority=90), 2.0)
    events += await rig.drive(10.0)
    pose = rig.pose
    changes = [(e.command_id, e.status) for e in events if e.kind == "pool_changed"]
    assert changes == [
        ("long", "pending"),
        ("long", "active"),
        ("urgent", "pending"),
        ("long", "preempted"),
        ("urgent", "active"),
        ("urgent", "complete"),
        ("long", "active"),
        ("long", "complete"),
    ]
    # the rest of the 1 m was driven after the turn: north, not east
    assert float(pose[0]) - 1.0 == pytest.approx(0.4, abs=0.05)
    assert float(pose[0]) - 1.0 + float(pose[1]) - 1.0 == pytest.approx(1.0, abs=0.05)


async def test_a_priority_100_stop_cancels_what_it_preempts() -> None:
    brain = brain_for()
    rig = Rig(brain)
    brain.on_inbound(script_inbound("forward 2", "long"), 0.0)
    brain.on_inbound(script_inbound("forward 1", "queued", priority=20), 0.0)
    await rig.drive(1.0)
    stop = brain.on_inbound(script_inbound("wait 0.2", "stop", priority=100, preempt="cancel"), 1.0)
    assert ("script_failed", "long") in [(e.kind, e.command_id) for e in stop]
    assert ("script_failed", "queued") in [(e.kind, e.command_id) for e in stop]
    events = await rig.drive(2.0)
    assert [(e.kind, e.command_id) for e in events if e.kind.startswith("script")] == [
        ("script_started", "stop"),
        ("script_done", "stop"),
    ]
    assert brain.pool.active is None and brain.unfinished() == []


async def test_a_script_that_would_leave_the_yard_is_refused_before_it_moves() -> None:
    brain = brain_for()
    brain.on_inbound(script_inbound("forward 1\nturn -90\nforward 2", "out"), 0.0)
    events, pose = await drive(brain, 1.0)
    refused = next(e for e in events if e.kind == "refused")
    assert "step 3 (line 3) would leave the yard" in refused.message
    assert [e.kind for e in events if e.kind.startswith("script")] == ["script_failed"]
    assert float(pose[0]) == pytest.approx(1.0, abs=1e-6)  # nothing moved


async def test_a_script_beyond_the_rovers_limits_is_refused_before_anything_moves() -> None:
    brain = brain_for(max_speed_mps=0.3)
    refused = brain.on_inbound(script_inbound("forward 0.5\nspeed 0.5\nforward 1", "s3"), 0.0)
    assert [e.kind for e in refused] == ["refused"] and refused[0].command_id == "s3"
    assert "line 2" in refused[0].message and "0.3" in refused[0].message
    events, pose = await drive(brain, 2.0)
    assert events == []
    assert float(pose[0]) == pytest.approx(1.0, abs=1e-6)


def test_a_script_whose_steps_do_not_match_its_text_is_refused() -> None:
    item = script_inbound("forward 0.5", "s6")
    assert isinstance(item.message, Script)
    forged = item.message.model_copy(update={"text": "forward 5"})
    refused = brain_for().on_inbound(Inbound(item.topic, forged, ""), 0.0)
    assert [e.kind for e in refused] == ["refused"] and "does not match" in refused[0].message


async def test_emergency_stop_cancels_the_script_at_once() -> None:
    brain = brain_for()
    brain.on_inbound(script_inbound("forward 2", "s7"), 0.0)
    await drive(brain, 1.0)
    frame = json.dumps(
        {"op": "publish", "topic": "/marsyard/estop", "msg": {"reason": "wall", "issued_by": "t"}}
    )
    item = LinkCore().receive(frame)
    assert isinstance(item, Inbound)
    events = brain.on_inbound(item, 1.0)
    assert [e.kind for e in events] == [
        "emergency_stop",
        "pool_changed",
        "step_failed",
        "script_failed",
    ]
    assert "wall" in events[0].message and events[1].status == "cancelled"
    pose = np.array([2.0, 1.0, 0.0])
    assert brain.tick(1.1, pose, pose, False, False)[:2] == (0.0, 0.0)


async def test_stop_cancels_the_script_and_refuses_new_commands() -> None:
    brain = brain_for()
    brain.on_inbound(script_inbound("forward 2", "s4"), 0.0)
    await drive(brain, 1.0)
    stopped = brain.stop("the rover daemon is stopping")
    assert [e.kind for e in stopped] == ["pool_changed", "step_failed", "script_failed"]
    brain.refusing = True
    refused = brain.on_inbound(script_inbound("forward 1", "s5"), 2.0)
    assert [e.kind for e in refused] == ["refused"]
    pose = np.array([2.0, 1.0, 0.0])
    assert brain.tick(2.1, pose, pose, False, False)[:2] == (0.0, 0.0)


def test_after_a_restart_unfinished_commands_are_reported_interrupted() -> None:
    brain = brain_for()
    brain.on_inbound(script_inbound("forward 2", "s8"), 0.0)
    assert brain.unfinished() == ["s8"]
    events = brain_for().interrupted(brain.unfinished())
    assert [(e.kind, e.command_id) for e in events] == [
        ("pool_changed", "s8"),
        ("script_failed", "s8"),
    ]
    assert "restarted" in events[1].message


def test_odometry_message_is_a_valid_nav_msgs_odometry() -> None:
    message = Odometry.from_ros(odometry(np.array([2.0, 3.0, math.pi / 2]), (0.2, 0.1), 1.7e9, 4))
    assert message.pose.pose.position.x == pytest.approx(2.0)
    assert message.pose.pose.orientation.yaw() == pytest.approx(math.pi / 2)
    assert message.twist.twist.linear.x == 0.2 and message.twist.twist.angular.z == 0.1
    assert message.header.frame_id == "odom" and message.header.seq == 4


def test_teleop_frames_are_validated_twists() -> None:
    item = LinkCore().receive(twist_frame("t1"))
    assert isinstance(item, Inbound) and isinstance(item.message, Twist)


# ---- the command line and rover.json ----


def cli_args(tmp_path: Path) -> list[str]:
    token = tmp_path / "token"
    token.write_text("secret\n")
    return ["--server", "http://x", "--rover", "r", "--token-file", str(token)]


def test_cli_refuses_an_unknown_backend_naming_the_ones_that_exist(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    assert main([*cli_args(tmp_path), "--backend", "lego"]) == 2
    err = capsys.readouterr().err
    assert "unknown backend 'lego'" in err and "none, serial, sim" in err
    assert main([*cli_args(tmp_path), "--backend", "sim", "--camera", "webcam"]) == 2
    assert "unknown camera 'webcam'" in capsys.readouterr().err
    assert main(cli_args(tmp_path)) == 2
    assert "--backend is required" in capsys.readouterr().err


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


def test_cli_refuses_a_fixed_camera_the_yard_does_not_have(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    config = tmp_path / "rover.json"
    config.write_text(json.dumps({"yard": "mini", "fixed_camera": "roof"}))
    argv = [*cli_args(tmp_path), "--backend", "none", "--camera", "sim", "--config", str(config)]
    assert main(argv) == 2
    assert "'roof': yard mini has no such camera (its cameras: north-east, south-west)" in (
        capsys.readouterr().err
    )


def test_config_errors_name_the_file_and_the_field(tmp_path: Path) -> None:
    path = tmp_path / "rover.json"
    path.write_text(json.dumps({"yard": "mini", "max_speed_mps": "fast"}))
    with pytest.raises(ConfigError, match=r"rover\.json: field 'max_speed_mps'"):
        read_config(path)
    path.write_text(json.dumps({"deadmen_s": 1}))
    with pytest.raises(ConfigError, match=r"field 'deadmen_s': Extra inputs are not permitted"):
        read_config(path)
    path.write_text(json.dumps({"camera": {"fps": 0}}))
    with pytest.raises(ConfigError, match=r"field 'camera.fps': Input should be greater than 0"):
        read_config(path)
    path.write_text(json.dumps({"link": {"frames_per_s": 0}}))
    with pytest.raises(ConfigError, match=r"field 'link.frames_per_s': .*greater than or equal"):
        read_config(path)
    path.write_text(json.dumps({"link": {"events_in_flight": 2.5}}))
    with pytest.raises(ConfigError, match=r"field 'link.events_in_flight': .*integer"):
        read_config(path)
    path.write_text("{not json")
    with pytest.raises(ConfigError, match="not valid JSON"):
        read_config(path)
    path.write_text(json.dumps({"start": [1, 2, 45], "deadman_s": 0.25, "backend": "sim"}))
    config = read_config(path)
    assert config.start == (1.0, 2.0, 45.0) and config.deadman_s == 0.25
    backend = make_backend(config.backend or "", BackendContext(MINI, config))
    assert backend.true_pose() == pytest.approx([1.0, 2.0, math.pi / 4])
