"""The rover agent sees and localizes: real server, real daemons, roslibpy as the student.

Through a run with 2 s each way, the student receives JPEG frames of the configured size and
the on-board localizer's poses; against the simulator's truth (which only the teacher may
subscribe to), the estimate stays within 10 cm over a lap of the mini yard. A fixed yard camera
(`--backend none --camera sim`) is seen by the run's viewers too.
"""

from __future__ import annotations

import asyncio
import base64
import bisect
import itertools
import math
import threading
import time
from collections.abc import Callable
from typing import Any

import cv2
import httpx
import numpy as np
import pytest
import roslibpy

from tests.rover_agent.conftest import RoverProcess, add_fixed_camera
from tests.rover_agent.link_daemon import stamped
from tests.server.link.conftest import Peer, World

DELAY_S = 2.0
LAP = "speed 0.4\ngoto 5 1\ngoto 5 7\ngoto 1 7\ngoto 1 1\n"
CONFIG = {
    "yard": "mini",
    "camera": {"source": "sim", "width": 480, "height": 360, "fov_deg": 60, "fps": 10},
}


def stamp(message: dict[str, Any]) -> float:
    t = message["header"]["stamp"]
    return float(t["secs"]) + float(t["nsecs"]) * 1e-9


def yaw(message: dict[str, Any]) -> float:
    q = message["orientation"]
    return math.atan2(2 * (q["w"] * q["z"] + q["x"] * q["y"]), 1 - 2 * (q["y"] ** 2 + q["z"] ** 2))


def decode(message: dict[str, Any]) -> np.ndarray:
    data = np.frombuffer(base64.b64decode(message["data"]), np.uint8)
    image = cv2.imdecode(data, cv2.IMREAD_COLOR)
    assert image is not None, "the frame is not a JPEG"
    return image


class Student:
    """roslibpy, unchanged, subscribed to the camera and the localizer's pose."""

    def __init__(self, url: str) -> None:
        self.ros = roslibpy.Ros(url, transport="asyncio")
        self.ros.run(timeout=10)
        self.frames: list[tuple[float, dict[str, Any]]] = []
        self.poses: list[dict[str, Any]] = []
        self.events: list[dict[str, Any]] = []
        self.statuses: list[dict[str, Any]] = []
        self.lock = threading.Lock()
        for topic, kind, sink in [
            ("/camera/front/image/compressed", "sensor_msgs/CompressedImage", self.frames),
            ("/localization/pose", "geometry_msgs/PoseWithCovarianceStamped", self.poses),
            ("/marsyard/events", "marsyard_msgs/Event", self.events),
            ("/marsyard/status", "marsyard_msgs/RoverStatus", self.statuses),
        ]:
            roslibpy.Topic(self.ros, topic, kind).subscribe(self._sink(sink, topic))

    def _sink(self, sink: list[Any], topic: str) -> Callable[[dict[str, Any]], None]:
        def put(message: dict[str, Any]) -> None:
            with self.lock:
                sink.append((time.time(), message) if topic.startswith("/camera") else message)

        return put

    def close(self) -> None:
        self.ros.close()


async def wait_for(condition: Callable[[], bool], within: float, what: str) -> None:
    deadline = time.monotonic() + within
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        await asyncio.sleep(0.1)


@pytest.mark.slow
async def test_student_drives_by_the_camera_and_the_estimate_follows_the_truth(
    world_factory: Callable[..., Any], rover_daemon: Callable[..., RoverProcess]
) -> None:
    world: World = await world_factory(uplink_delay_s=DELAY_S, downlink_delay_s=DELAY_S)
    camera_token = await add_fixed_camera(world, "link-yard-cam")
    rover = rover_daemon(world, "link-rover", CONFIG, "--backend", "sim")
    fixed = rover_daemon(
        world, "link-yard-cam", {"yard": "mini", "fixed_camera": "north-east"},
        "--backend", "none", "--camera", "sim", token=camera_token,
    )  # fmt: skip
    student = await asyncio.to_thread(Student, world.run_url(world.student))
    teacher = await Peer.connect(world.run_url(world.teacher))
    refused = await Peer.connect(world.run_url(world.student))
    truth: list[dict[str, Any]] = []
    fixed_frames: list[dict[str, Any]] = []
    try:
        await refused.send({"op": "set_level", "level": "error"})
        await refused.send({"op": "subscribe", "id": "t", "topic": "/sim/ground_truth"})
        status = await refused.recv_until(lambda f: f.get("op") == "status")
        assert status["level"] == "error" and "teachers only" in status["msg"]

        for topic in ("/sim/ground_truth", "/camera/north_east/image/compressed"):
            await teacher.send({"op": "subscribe", "id": topic, "topic": topic})

        async def read_teacher() -> None:
            while True:
                frame = await teacher.recv(within=60)
                if frame.get("topic") == "/sim/ground_truth":
                    truth.append(frame["msg"])
                elif frame.get("topic", "").startswith("/camera/north_east"):
                    fixed_frames.append(frame["msg"])

        reader = asyncio.create_task(read_teacher())
        await wait_for(lambda: len(student.frames) >= 5, 120, "camera frames at the student")
        first_at, first = student.frames[0]
        # a frame crossed the 2 s downlink: it arrived no sooner than its stamp + the delay
        assert first_at - stamp(first) >= DELAY_S - 0.05
        assert decode(first).shape == (360, 480, 3)
        assert first["format"] == "jpeg"

        async with httpx.AsyncClient(
            base_url=world.http, headers=world.student.headers, timeout=60
        ) as http:
            reply = await http.post(f"/api/runs/{world.run_id}/script", json={"text": LAP})
        assert reply.status_code == 202, reply.text
        await wait_for(
            lambda: any(e["kind"] in ("script_done", "script_failed") for e in student.events),
            300,
            "the lap to end",
        )
        # the poses and the truth of the lap's end are on their way down behind the event (the
        # rover sent them no later): wait until both have come, stamped at its end or after
        done = next(e for e in student.events if e["kind"] in ("script_done", "script_failed"))
        lap_end = stamped(done)
        await wait_for(
            lambda: (
                bool(student.poses and truth)
                and stamp(student.poses[-1]) >= lap_end
                and stamp(truth[-1]) >= lap_end
            ),
            60,
            "the poses and the truth of the lap's end",
        )
        reader.cancel()
        kinds = [e["kind"] for e in student.events]
        assert "script_done" in kinds, [
            (e["kind"], e["message"]) for e in student.events if e["message"]
        ]
        assert fixed_frames, fixed.log()[-3000:]
        assert decode(fixed_frames[-1]).shape == (480, 640, 3)
        assert all(f["header"]["frame_id"] == "north-east" for f in fixed_frames)
    finally:
        await teacher.close()
        await refused.close()
        await asyncio.to_thread(student.close)
        assert rover.terminate() == 0, rover.log()
        assert fixed.terminate() == 0, fixed.log()

    # the estimate against the truth at the same instant, once the rover says it is localized
    fixed_at = min(
        (
            s["stamp"]["secs"] + s["stamp"]["nsecs"] * 1e-9
            for s in student.statuses
            if s["localized"]
        ),
        default=math.inf,
    )
    truth_times = [stamp(m) for m in truth]
    errors, heading_errors, along = [], [], []
    for message in student.poses:
        if stamp(message) < fixed_at:
            continue
        # the simulated body moves in steps: at time t it is where its last step left it
        i = bisect.bisect_right(truth_times, stamp(message)) - 1
        if i < 0:
            continue
        true_pose = truth[i]["pose"]
        true_xy = np.array([true_pose["position"]["x"], true_pose["position"]["y"]])
        along.append(true_xy)
        p = message["pose"]["pose"]
        errors.append(
            float(np.hypot(p["position"]["x"] - true_xy[0], p["position"]["y"] - true_xy[1]))
        )
        heading_errors.append(abs(math.remainder(yaw(p) - yaw(true_pose), math.tau)))
    # compared all along the 20 m lap: how many poses that makes is the camera's frame rate,
    # which a loaded machine lowers (192 at load 20 on 2 cores, ~500 idle), so the test asks
    # for coverage instead: no stretch of more than 1.5 m without a compared pose, over at
    # least half the lap (the first fix may take a few metres)
    steps = [float(np.hypot(*(b - a))) for a, b in itertools.pairwise(along)]
    assert len(errors) >= 40, f"only {len(errors)} localized poses over the lap"
    assert max(steps) <= 1.5, f"{max(steps):.2f} m of the lap without a compared pose"
    assert sum(steps) >= 10.0, f"poses compared over only {sum(steps):.1f} m of the lap"
    assert max(errors) < 0.10, f"max error {max(errors):.3f} m"
    assert math.degrees(max(heading_errors)) < 10.0
