"""Three `marsyard serve` on one PostgreSQL and one Redis: a roslibpy rover on process 1 and
a roslibpy student on process 3 drive one run through its 2 s delay, both ways: a command up,
odometry down, and a service call up with its answer down."""

from __future__ import annotations

import threading
import time
from typing import Any

import pytest
import roslibpy

from tests.cluster.conftest import Cluster

DELAY_S = 2.0


def _connect(url: str, headers: dict[str, str] | None = None) -> roslibpy.Ros:
    ros = roslibpy.Ros(url, headers=headers, transport="asyncio")
    ros.run(timeout=20)
    return ros


def _across(cluster: Cluster) -> dict[str, Any]:
    world = cluster.world
    first, third = cluster.processes[0], cluster.processes[2]
    rover = _connect(first.ws("/ws/rover"), {"Authorization": f"Bearer {world.rover_token}"})
    student = _connect(third.ws(f"/ws/runs/{world.run_id}?token={world.student.token}"))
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

        # telemetry is a stream (lost while nobody listens yet): each carries its send time
        odom = roslibpy.Topic(rover, "/odom", "nav_msgs/Odometry")
        deadline = time.monotonic() + 60
        while not got_odom.is_set() and time.monotonic() < deadline:
            sent = time.time()
            odom.publish(roslibpy.Message({"pose": {"pose": {"position": {"x": sent}}}}))
            got_odom.wait(0.2)
        assert got_odom.is_set(), "no odometry reached the student on process 3 in 60 s"
        assert got_cmd.wait(60), "the command did not reach the rover on process 1 in 60 s"

        # a service call crosses up to the rover's process and its answer comes back down
        seen["call_sent"] = time.time()
        service = roslibpy.Service(student, "/rover/ping", "std_srvs/Trigger")
        seen["reply"] = dict(service.call(roslibpy.ServiceRequest({"n": 7}), timeout=60))
        seen["reply_at"] = time.time()
    finally:
        rover.close()
        student.close()
    return seen


@pytest.mark.slow
async def test_rover_on_one_process_student_on_another(cluster: Cluster) -> None:
    import asyncio

    seen = await asyncio.to_thread(_across, cluster)
    assert seen["cmd"]["linear"]["x"] == 0.3
    assert seen["cmd_at"] - seen["cmd_sent"] >= DELAY_S - 0.02
    sent_at = seen["odom"]["pose"]["pose"]["position"]["x"]
    assert seen["odom_at"] - sent_at >= DELAY_S - 0.02
    assert seen["reply"] == {"success": True, "message": "pong 7"}
    assert seen["reply_at"] - seen["call_sent"] >= 2 * DELAY_S - 0.05
