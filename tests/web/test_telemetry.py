"""The run page shows what a rover sends: a fake rover on /ws/rover publishes its odometry,
a JPEG from its camera and an event, and the student's page draws them."""

from __future__ import annotations

import base64
import json
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import cv2
import httpx
import numpy as np
import pytest
from playwright.sync_api import Browser, Page, expect
from websockets.sync.client import ClientConnection, connect

from tests.web.conftest import Person
from tests.web.live import LiveServer, missing_routes
from tests.web.support import BROWSER_TESTS, hold_until_sent, save_login_state, shot

pytestmark = [*BROWSER_TESTS, missing_routes("web", "/ws/rover", "/ws/runs/{run_id}")]

ROVER_TOPICS = {
    "/odom": "nav_msgs/Odometry",
    "/camera/front/image/compressed": "sensor_msgs/CompressedImage",
    "/marsyard/events": "marsyard_msgs/Event",
}


def sample_jpeg(width: int = 160, height: int = 120) -> str:
    """A small picture (a red disc on grey) as base64 JPEG, as rosbridge carries uint8[]."""
    image = np.full((height, width, 3), 90, np.uint8)
    cv2.circle(image, (width // 2, height // 2), height // 3, (0, 0, 230), -1)
    ok, encoded = cv2.imencode(".jpg", image)
    assert ok
    return base64.b64encode(encoded.tobytes()).decode("ascii")


def odometry(x: float, y: float, heading_quarter_turns: int) -> dict[str, object]:
    # quarter turns keep the quaternion exact: 1 -> 90 degrees, (0, 0, sin 45°, cos 45°)
    half = heading_quarter_turns * np.pi / 4
    return {
        "header": {"frame_id": "map"},
        "pose": {
            "pose": {
                "position": {"x": x, "y": y, "z": 0.0},
                "orientation": {
                    "x": 0.0,
                    "y": 0.0,
                    "z": float(np.sin(half)),
                    "w": float(np.cos(half)),
                },
            }
        },
    }


class FakeRover:
    """Publishes the same telemetry every 0.2 s until stopped: a viewer that subscribes late
    still sees it (telemetry is newest-wins, not replayed)."""

    def __init__(self, socket: ClientConnection, jpeg: str) -> None:
        self.socket = socket
        self.jpeg = jpeg
        self.done = threading.Event()
        self.received: list[dict[str, Any]] = []  # what reached the rover, in order
        self.thread = threading.Thread(target=self.run, daemon=True)
        for topic, kind in ROVER_TOPICS.items():
            self.send({"op": "advertise", "topic": topic, "type": kind})
        self.send({"op": "subscribe", "topic": "/cmd_vel", "type": "geometry_msgs/Twist"})
        self.thread.start()

    def send(self, frame: dict[str, object]) -> None:
        self.socket.send(json.dumps(frame))

    def run(self) -> None:
        step = 0
        while not self.done.is_set():
            self.receive_for(0.2)
            self.send({"op": "publish", "topic": "/odom", "msg": odometry(2.5, 3.0, 1)})
            self.send({
                "op": "publish",
                "topic": "/camera/front/image/compressed",
                "msg": {"header": {"frame_id": "front"}, "format": "jpeg", "data": self.jpeg},
            })  # fmt: skip
            if step % 10 == 0:
                event = {"kind": "step_done", "step": 0, "line": 1, "message": "reached the rim"}
                self.send({"op": "publish", "topic": "/marsyard/events", "msg": event})
            step += 1

    def receive_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while (left := deadline - time.monotonic()) > 0:
            try:
                self.received.append(json.loads(self.socket.recv(timeout=left)))
            except TimeoutError:
                return

    def velocities(self) -> list[tuple[float, float]]:
        """(linear.x, angular.z) of each /cmd_vel that reached the rover."""
        return [
            (frame["msg"]["linear"]["x"], frame["msg"]["angular"]["z"])
            for frame in list(self.received)
            if frame.get("op") == "publish" and frame.get("topic") == "/cmd_vel"
        ]

    def stop(self) -> None:
        self.done.set()
        self.thread.join(timeout=5)


@pytest.fixture
def driving_student(
    browser: Browser,
    server: LiveServer,
    teacher_api: httpx.Client,
    make_student: Callable[..., Person],
    unique: Callable[[str], str],
    tmp_path: Path,
) -> Iterator[tuple[Path, int, FakeRover]]:
    """A student with an active run whose rover is connected: (login state, run id, rover)."""
    student = make_student()
    klass = teacher_api.post("/api/classes", json={"name": unique("Telemetry")}).json()
    teacher_api.post(f"/api/classes/{klass['id']}/members", json={"user_id": student.id})
    yard_id = next(
        y["id"] for y in teacher_api.get("/api/yards").json()["items"] if y["name"] == "mini"
    )
    rover = teacher_api.post(
        "/api/rovers", json={"name": unique("sojourner"), "yard_id": yard_id}
    ).json()
    mission = teacher_api.post("/api/missions", json={
        "title": unique("Telemetry check"), "kind": "teleop", "yard_id": yard_id,
        "rover_id": rover["id"], "uplink_delay_s": 0, "downlink_delay_s": 0.5,
        "class_ids": [klass["id"]],
    }).json()  # fmt: skip
    run = server.api(student.username, student.password).post(
        f"/api/missions/{mission['id']}/runs", json={}
    )
    assert run.status_code == 201, run.text
    state = save_login_state(
        browser, server.url, student.username, student.password, tmp_path / "s.json"
    )
    with connect(
        f"{server.url.replace('http', 'ws', 1)}/ws/rover",
        additional_headers={"Authorization": f"Bearer {rover['token']}"},
    ) as socket:
        fake = FakeRover(socket, sample_jpeg())
        try:
            yield state, run.json()["id"], fake
        finally:
            fake.stop()


def test_the_run_page_shows_the_rovers_pose_picture_and_events(
    open_page: Callable[..., Page], driving_student: tuple[Path, int, FakeRover], tmp_path: Path
) -> None:
    state, run_id, fake = driving_student
    page = open_page(state)
    page.goto(f"/#/runs/{run_id}")
    expect(page.get_by_role("region", name="Link").get_by_role("status")).to_have_text(
        "Live link: connected."
    )

    expect(page.locator("#pose-readout")).to_contain_text(
        "Odometry: x 2.50 m, y 3.00 m, heading 90°."
    )
    expect(
        page.get_by_role(
            "img", name="Map of Mini Mars Yard; rover at x 2.50 m, y 3.00 m, heading 90°"
        )
    ).to_be_visible()

    picture = page.get_by_role("img", name="Latest picture from camera front")
    expect(picture).to_be_visible()
    assert picture.get_attribute("src") == f"data:image/jpeg;base64,{fake.jpeg}"
    # the browser decoded it: a real picture of the size the rover sent
    assert picture.evaluate("img => [img.complete, img.naturalWidth, img.naturalHeight]") == [
        True,
        160,
        120,
    ]

    events = page.get_by_role("log", name="Events")
    expect(events).to_contain_text("step done · step 1 · line 1 · reached the rim")
    shot(page, tmp_path, "run-telemetry")


def test_holding_a_drive_button_drives_the_rover_and_letting_go_stops_it(
    open_page: Callable[..., Page], driving_student: tuple[Path, int, FakeRover]
) -> None:
    state, run_id, fake = driving_student
    page = open_page(state)
    page.goto(f"/#/runs/{run_id}")
    expect(page.get_by_role("region", name="Link").get_by_role("status")).to_have_text(
        "Live link: connected."
    )
    page.get_by_label("Speed (m/s)").fill("0.3")
    page.get_by_role("button", name="Forward").hover()
    page.mouse.down()
    hold_until_sent(page, "Forward", 3)  # held: a stream at 5 Hz
    page.mouse.up()
    expect(page.get_by_role("region", name="Drive").get_by_role("status")).to_contain_text(
        "Forward:"
    )
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and (0.0, 0.0) not in fake.velocities():
        time.sleep(0.1)
    velocities = fake.velocities()
    assert (0.3, 0.0) in velocities, velocities
    assert velocities.index((0.3, 0.0)) < velocities.index((0.0, 0.0)), "stop came last"
    assert velocities.count((0.3, 0.0)) >= 2, "holding the button sends a stream"
