"""Pieces of the console's browser tests: rovers (the real sim daemon, and a test rover that
publishes what the daemon does not yet), runs set up through the API, axe-core, screenshots
kept as CI artifacts, and a way to cut a page's live link."""

from __future__ import annotations

import base64
import json
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import httpx
import numpy as np
import pytest
from playwright.sync_api import Page, WebSocketRoute
from websockets.sync.client import ClientConnection, connect

from tests.web.axe import ARTIFACTS as SCREENSHOTS
from tests.web.live import REPO, LiveServer
from tests.web.support import Person

# one folder of screenshots for every browser test (`artifacts/screenshots`, kept by CI)
ARTIFACTS = SCREENSHOTS
AXE = next(iter(sorted((REPO / "tests" / "web" / "vendor").glob("axe-core-*/axe.min.js"))), None)
SCREENS = {"phone": (390, 844), "tablet": (820, 1180), "laptop": (1366, 768)}


def artifact(page: Page, name: str) -> Path:
    """A screenshot of the view where CI keeps artifacts (artifacts/screenshots/NAME.png)."""
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    path = ARTIFACTS / f"{name}.png"
    page.screenshot(path=path, full_page=True)
    return path


def axe_problems(page: Page) -> list[str]:
    """Critical and serious axe-core violations of the page as it is now, one line each."""
    if AXE is None:
        pytest.skip("axe-core is missing: `make test` fetches it (tests/web/vendor/)")
    # evaluated as the test's own script: the page's CSP forbids inline scripts, rightly
    page.evaluate(f"{AXE.read_text(encoding='utf-8')};\n0")
    result = page.evaluate("async () => (await axe.run(document)).violations")
    return [
        f"{v['id']} ({v['impact']}): {v['help']} — "
        f"{[(n['target'], n['html'][:120]) for n in v['nodes']][:3]}"
        for v in result
        if v["impact"] in ("critical", "serious")
    ]


def in_view(page: Page, selector: str) -> bool:
    """Whether the element's whole box is inside the viewport (no scrolling needed)."""
    return bool(
        page.locator(selector).first.evaluate(
            "el => { const r = el.getBoundingClientRect();"
            " return r.width > 0 && r.top >= 0 && r.left >= 0"
            " && r.bottom <= innerHeight && r.right <= innerWidth; }"
        )
    )


def sample_jpeg(width: int = 160, height: int = 120, shade: int = 90) -> str:
    image = np.full((height, width, 3), shade, np.uint8)
    cv2.circle(image, (width // 2, height // 2), height // 3, (0, 0, 230), -1)
    ok, encoded = cv2.imencode(".jpg", image)
    assert ok
    return base64.b64encode(encoded.tobytes()).decode("ascii")


@dataclass
class World:
    student: Person
    class_id: int
    yard_id: int


def make_world(teacher_api: httpx.Client, student: Person, unique: Callable[[str], str]) -> World:
    klass = teacher_api.post("/api/classes", json={"name": unique("Console")}).json()
    added = teacher_api.post(f"/api/classes/{klass['id']}/members", json={"user_id": student.id})
    assert added.status_code == 201, added.text
    yards = teacher_api.get("/api/yards").json()["items"]
    return World(student, klass["id"], next(y["id"] for y in yards if y["name"] == "mini"))


def make_mission(
    api: httpx.Client, world: World, unique: Callable[[str], str], **fields: Any
) -> tuple[dict[str, Any], dict[str, Any]]:
    """A mission with a rover of its own: (mission, rover with its token)."""
    rover = api.post("/api/rovers", json={"name": unique("rover"), "yard_id": world.yard_id})
    assert rover.status_code == 201, rover.text
    body = {
        "title": unique("Crater"),
        "kind": "teleop",
        "yard_id": world.yard_id,
        "rover_id": rover.json()["id"],
        "uplink_delay_s": 0,
        "downlink_delay_s": 0.3,
        "class_ids": [world.class_id],
        **fields,
    }
    mission = api.post("/api/missions", json=body)
    assert mission.status_code == 201, mission.text
    return dict(mission.json()), dict(rover.json())


class TestRover:
    """A rover on /ws/rover that publishes, every `period_s`, what `frames()` returns, and keeps
    what reaches it. For what the sim daemon does not publish yet (pictures, poses)."""

    __test__ = False

    def __init__(
        self,
        socket: ClientConnection,
        frames: Callable[[int], list[tuple[str, Any]]],
        topics: dict[str, str],
        period_s: float = 0.2,
    ) -> None:
        self.socket, self.frames, self.period_s = socket, frames, period_s
        self.received: list[dict[str, Any]] = []
        self.published = 0  # frames sent, all topics
        self.done = threading.Event()
        self.lock = threading.Lock()
        for topic, kind in topics.items():
            self.send({"op": "advertise", "topic": topic, "type": kind})
        self.send({"op": "subscribe", "topic": "/cmd_vel", "type": "geometry_msgs/Twist"})
        self.thread = threading.Thread(target=self.run, daemon=True)
        self.thread.start()

    def send(self, frame: dict[str, Any]) -> None:
        with self.lock:
            self.socket.send(json.dumps(frame))

    def publish(self, topic: str, msg: Any) -> None:
        self.send({"op": "publish", "topic": topic, "msg": msg})
        self.published += 1

    def run(self) -> None:
        tick = 0
        # on a fixed schedule, so that the rate is 1 / period_s however long a tick takes
        deadline = time.monotonic()
        while not self.done.is_set():
            deadline = max(deadline + self.period_s, time.monotonic() - self.period_s)
            while (left := deadline - time.monotonic()) > 0:
                try:
                    self.received.append(json.loads(self.socket.recv(timeout=left)))
                except TimeoutError:
                    break
                except Exception:
                    return
            for topic, msg in self.frames(tick):
                self.publish(topic, msg)
            tick += 1

    def velocities(self) -> list[tuple[float, float]]:
        return [
            (f["msg"]["linear"]["x"], f["msg"]["angular"]["z"])
            for f in list(self.received)
            if f.get("op") == "publish" and f.get("topic") == "/cmd_vel"
        ]

    def stop(self) -> None:
        self.done.set()
        self.thread.join(timeout=5)


@contextmanager
def publishing_rover(
    server: LiveServer,
    token: str,
    frames: Callable[[int], list[tuple[str, Any]]],
    topics: dict[str, str],
    period_s: float = 0.2,
) -> Iterator[TestRover]:
    url = f"{server.url.replace('http', 'ws', 1)}/ws/rover"
    with connect(url, additional_headers={"Authorization": f"Bearer {token}"}) as socket:
        rover = TestRover(socket, frames, topics, period_s)
        try:
            yield rover
        finally:
            rover.stop()


@contextmanager
def sim_rover(server: LiveServer, rover: dict[str, Any], folder: Path) -> Iterator[Path]:
    """`marsyard-rover --backend sim` for this rover, stopped (SIGTERM) at the end; its log."""
    token = folder / f"{rover['name']}.token"
    token.write_text(rover["token"])
    log = folder / f"{rover['name']}.log"
    argv = [
        sys.executable,
        "-m",
        "rover_agent.cli",
        "--server",
        server.url,
        "--rover",
        rover["name"],
        "--token-file",
        str(token),
        "--backend",
        "sim",
        "--state-file",
        str(folder / f"{rover['name']}.state.json"),
    ]
    with log.open("wb") as out:
        process = subprocess.Popen(argv, cwd=REPO, stdout=out, stderr=subprocess.STDOUT)
    try:
        yield log
    finally:
        process.terminate()
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


class LinkCutter:
    """Routes a page's run websocket through the test, so the test can cut it (the server
    sees a close, the page a lost link) and let it come back."""

    def __init__(self, page: Page) -> None:
        self.down = False
        self.routes: list[WebSocketRoute] = []
        page.route_web_socket("**/ws/runs/*", self._route)

    def _route(self, ws: WebSocketRoute) -> None:
        if self.down:
            ws.close(code=1011, reason="test: link cut")
            return
        ws.connect_to_server()
        self.routes.append(ws)

    def cut(self) -> None:
        self.down = True
        for ws in self.routes:
            ws.close(code=1011, reason="test: link cut")
        self.routes.clear()

    def restore(self) -> None:
        self.down = False
