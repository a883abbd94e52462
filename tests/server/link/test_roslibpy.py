"""roslibpy, unchanged, as the rover and as the student, through a run with 2 s each way."""

from __future__ import annotations

import asyncio
import threading
import time
from typing import Any

import pytest
import roslibpy

from tests.server.link.conftest import World

# runs on PostgreSQL and the Redis bus too: `pytest --backend=postgres-redis`
pytestmark = pytest.mark.backends

DELAY_S = 2.0


def _connect(url: str, headers: dict[str, str] | None = None) -> roslibpy.Ros:
    ros = roslibpy.Ros(url, headers=headers, transport="asyncio")
    ros.run(timeout=30)
    return ros


def _scenario(world: World) -> dict[str, Any]:
    rover = _connect(world.ws("/ws/rover"), {"Authorization": f"Bearer {world.rover_token}"})
    student = _connect(world.run_url(world.student))
    seen: dict[str, Any] = {}
    got_cmd = threading.Event()
    got_odom = threading.Event()
    try:

        def on_cmd(message: dict[str, Any]) -> None:
            seen["cmd_at"] = time.time()
            seen["cmd"] = message
            got_cmd.set()

        def on_odom(message: dict[str, Any]) -> None:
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
        time.sleep(0.5)  # the subscriptions reach the server

        odom = roslibpy.Topic(rover, "/odom", "nav_msgs/Odometry")
        seen["odom_sent"] = time.time()
        odom.publish(roslibpy.Message({"pose": {"pose": {"position": {"x": 1.5}}}}))

        cmd = roslibpy.Topic(student, "/cmd_vel", "geometry_msgs/Twist")
        seen["cmd_sent"] = time.time()
        cmd.publish(
            roslibpy.Message(
                {
                    "linear": {"x": 0.3, "y": 0.0, "z": 0.0},
                    "angular": {"x": 0.0, "y": 0.0, "z": 0.0},
                }
            )
        )
        assert got_odom.wait(30) and got_cmd.wait(30)

        seen["call_sent"] = time.time()
        service = roslibpy.Service(student, "/rover/ping", "std_srvs/Trigger")
        seen["reply"] = dict(service.call(roslibpy.ServiceRequest({"n": 7}), timeout=30))
        seen["reply_at"] = time.time()
    finally:
        rover.close()
        student.close()
    return seen


async def test_roslibpy_rover_and_student_through_the_delay(world: World) -> None:
    seen = await asyncio.to_thread(_scenario, world)
    assert seen["odom"] == {"pose": {"pose": {"position": {"x": 1.5}}}}
    assert seen["odom_at"] - seen["odom_sent"] >= DELAY_S - 0.02
    assert seen["cmd"]["linear"]["x"] == 0.3
    assert seen["cmd_at"] - seen["cmd_sent"] >= DELAY_S - 0.02
    # a service call crosses up and its reply crosses down
    assert seen["reply"] == {"success": True, "message": "pong 7"}
    assert seen["reply_at"] - seen["call_sent"] >= 2 * DELAY_S - 0.05
