"""One run driven by roslibpy, unchanged, as the rover and as the student: a command up,
odometry down, a service call up and its answer down. Shared by the one-process test
(tests/server/link/test_roslibpy.py) and the three-process one (tests/cluster)."""

from __future__ import annotations

import threading
import time
from typing import Any

import roslibpy

WAIT_S = 60.0  # generous: the machine may be loaded


def connect(url: str, headers: dict[str, str] | None = None) -> roslibpy.Ros:
    ros = roslibpy.Ros(url, headers=headers, transport="asyncio")
    ros.run(timeout=30)
    return ros


def drive(rover_url: str, rover_token: str, student_url: str) -> dict[str, Any]:
    """What the rover and the student saw, and when (blocking: run it in a thread)."""
    rover = connect(rover_url, {"Authorization": f"Bearer {rover_token}"})
    student = connect(student_url)
    seen: dict[str, Any] = {}
    got_cmd, got_odom = threading.Event(), threading.Event()
    try:

        def on_cmd(message: dict[str, Any]) -> None:
            seen.setdefault("cmd_at", time.time())
            seen.setdefault("cmd", message)
            got_cmd.set()

        def on_odom(message: dict[str, Any]) -> None:
            if "odom" not in seen:
                seen["odom_at"] = time.time()
                seen["odom"] = message
            got_odom.set()

        def ping(request: dict[str, Any], response: dict[str, Any]) -> bool:
            response["success"] = True
            response["message"] = f"pong {request.get('n')}"
            return True

        roslibpy.Topic(rover, "/cmd_vel", "geometry_msgs/Twist").subscribe(on_cmd)
        roslibpy.Service(rover, "/rover/ping", "std_srvs/Trigger").advertise(ping)
        roslibpy.Topic(student, "/odom", "nav_msgs/Odometry").subscribe(on_odom)

        # the command is stored: it waits on the line for the rover wherever it is
        cmd = roslibpy.Topic(student, "/cmd_vel", "geometry_msgs/Twist")
        seen["cmd_sent"] = time.time()
        twist = {"linear": {"x": 0.3, "y": 0.0, "z": 0.0}, "angular": {"x": 0, "y": 0, "z": 0}}
        cmd.publish(roslibpy.Message(twist))

        # telemetry is a stream (lost while nobody listens yet): sent until one arrives, each
        # carrying its send time
        odom = roslibpy.Topic(rover, "/odom", "nav_msgs/Odometry")
        deadline = time.monotonic() + WAIT_S
        while not got_odom.is_set() and time.monotonic() < deadline:
            sent = time.time()
            odom.publish(roslibpy.Message({"pose": {"pose": {"position": {"x": sent}}}}))
            got_odom.wait(0.2)
        assert got_odom.is_set(), f"no odometry reached the student in {WAIT_S:.0f} s"
        assert got_cmd.wait(WAIT_S), f"the command did not reach the rover in {WAIT_S:.0f} s"

        # a service call crosses up to the rover and its answer comes back down
        seen["call_sent"] = time.time()
        service = roslibpy.Service(student, "/rover/ping", "std_srvs/Trigger")
        seen["reply"] = dict(service.call(roslibpy.ServiceRequest({"n": 7}), timeout=WAIT_S))
        seen["reply_at"] = time.time()
    finally:
        rover.close()
        student.close()
    return seen


def assert_through_the_delay(seen: dict[str, Any], delay_s: float) -> None:
    """Each way took at least the delay, and the service call two of them."""
    assert seen["cmd"]["linear"]["x"] == 0.3
    assert seen["cmd_at"] - seen["cmd_sent"] >= delay_s - 0.02
    sent_at = seen["odom"]["pose"]["pose"]["position"]["x"]
    assert seen["odom_at"] - sent_at >= delay_s - 0.02
    assert seen["reply"] == {"success": True, "message": "pong 7"}
    assert seen["reply_at"] - seen["call_sent"] >= 2 * delay_s - 0.05
