"""A run opened as Foxglove and Lichtblick open it: their own libraries against a live server.

`tests/node/player.mjs` does what Lichtblick's RosbridgePlayer does, with the pinned npm
packages (@lichtblick/roslibjs, @lichtblick/rosmsg, @lichtblick/rosmsg-serialization): list
the topics with their full definitions, parse every one, read `cbor-raw` with the ROS 1
MessageReader, and publish teleop on `/cmd_vel`. A rover over the real `/ws/rover` socket
publishes /odom, a camera's JPEG, /localization/pose and capture events (with the contract's
new camera and pose fields) through the run's delay lines; each decoded message must equal
the JSON the same message carries, and arrive a delay after it left.
"""

from __future__ import annotations

import asyncio
import base64
import contextlib
import json
import shutil
import time
from collections.abc import AsyncIterator, Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from tests.server.link.conftest import Peer, World, until_advertised

# runs on PostgreSQL and the Redis bus too: `pytest --backend=postgres-redis`
pytestmark = pytest.mark.backends

NODE_DIR = Path(__file__).resolve().parents[2] / "node"
PACKAGES = ("@lichtblick/roslibjs", "@lichtblick/rosmsg", "@lichtblick/rosmsg-serialization")
DELAY_S = 1.0
CAMERA = "/camera/front/image/compressed"
EVENTS = "/marsyard/events"
TWIST = {"linear": {"x": 0.25, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": 0.5}}


def node_missing() -> str | None:
    if shutil.which("node") is None:
        return "node is not installed (apt-get install nodejs)"
    for package in PACKAGES:
        if not (NODE_DIR / "node_modules" / package / "package.json").exists():
            return f"{package} is not installed (npm ci in tests/node, as make test does)"
    return None


NODE_TESTS = pytest.mark.skipif(node_missing() is not None, reason=str(node_missing()))


def jpeg(seq: int) -> str:
    rng = np.random.default_rng(seq)
    picture = rng.integers(0, 255, (120, 160, 3), dtype=np.uint8)
    ok, encoded = cv2.imencode(".jpg", picture)
    assert ok
    return base64.b64encode(encoded.tobytes()).decode()


def stamp(now: float) -> dict[str, int]:
    return {"secs": int(now), "nsecs": int((now % 1) * 1e9)}


def rover_messages(seq: int, now: float) -> dict[str, dict[str, Any]]:
    header = {"seq": seq, "stamp": stamp(now), "frame_id": "odom"}
    covariance = [0.0] * 36
    covariance[0], covariance[7], covariance[35] = 0.01 * seq, 0.02, 0.003
    pose = {
        "position": {"x": 0.1 * seq, "y": 1.5, "z": 0.0},
        "orientation": {"x": 0.0, "y": 0.0, "z": 0.38268343, "w": 0.92387953},
    }
    return {
        "/odom": {
            "header": header,
            "child_frame_id": "base_link",
            "pose": {"pose": pose, "covariance": covariance},
            "twist": {"twist": TWIST, "covariance": [0.0] * 36},
        },
        "/localization/pose": {
            "header": {**header, "frame_id": "map"},
            "pose": {"pose": pose, "covariance": covariance},
        },
        CAMERA: {"header": {**header, "frame_id": "front"}, "format": "jpeg", "data": jpeg(seq)},
        EVENTS: {
            "kind": "capture",
            "command_id": "c1",
            "step": seq,
            "line": seq,
            "message": f"picture {seq} taken",
            "status": "",
            "priority": 50,
            "stamp": stamp(now),
            "camera": "front",
            "pose": {"x": 0.1 * seq, "y": 1.5, "theta": 0.785},
        },
    }


def seq_of(message: dict[str, Any]) -> int:
    """The rover's sequence number in a message: its header's, or an event's line."""
    return int(message["header"]["seq"] if "header" in message else message["line"])


class FakeRover:
    """A rover on the real /ws/rover socket: advertises, publishes at 5 Hz, hears /cmd_vel."""

    def __init__(self, peer: Peer) -> None:
        self.peer = peer
        self.sent: list[tuple[float, str, dict[str, Any]]] = []
        self.commands: list[tuple[float, dict[str, Any]]] = []
        self.commanded = asyncio.Event()

    async def start(self) -> None:
        for topic, kind in [
            ("/odom", "nav_msgs/Odometry"),
            ("/localization/pose", "geometry_msgs/PoseWithCovarianceStamped"),
            (CAMERA, "sensor_msgs/CompressedImage"),
            (EVENTS, "marsyard_msgs/Event"),
        ]:
            await self.peer.send({"op": "advertise", "topic": topic, "type": kind})
        await self.peer.send(
            {"op": "subscribe", "topic": "/cmd_vel", "type": "geometry_msgs/Twist"}
        )

    async def publish_forever(self) -> None:
        seq = 0
        while True:
            seq += 1
            now = time.time()
            for topic, msg in rover_messages(seq, now).items():
                await self.peer.send({"op": "publish", "topic": topic, "msg": msg})
                self.sent.append((now, topic, msg))
            await asyncio.sleep(0.2)

    async def listen(self) -> None:
        while True:
            frame = await self.peer.recv(within=3600)
            if frame.get("topic") == "/cmd_vel":
                self.commands.append((time.time(), frame["msg"]))
                self.commanded.set()


@contextlib.asynccontextmanager
async def fake_rover(world: World) -> AsyncIterator[FakeRover]:
    rover = FakeRover(await Peer.connect(world.rover_url()))
    await rover.start()
    tasks = [asyncio.create_task(rover.publish_forever()), asyncio.create_task(rover.listen())]
    try:
        yield rover
    finally:
        for task in tasks:
            task.cancel()
        for task in tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task
        await rover.peer.close()


async def run_player(options: dict[str, Any], within_s: float = 180) -> dict[str, Any]:
    process = await asyncio.create_subprocess_exec(
        "node",
        str(NODE_DIR / "player.mjs"),
        json.dumps(options),
        cwd=NODE_DIR,
        stdout=asyncio.subprocess.PIPE,
        stderr=asyncio.subprocess.PIPE,
    )
    try:
        out, err = await asyncio.wait_for(process.communicate(), within_s)
    except TimeoutError:
        process.kill()
        await process.wait()
        raise
    assert process.returncode == 0, err.decode()
    result: dict[str, Any] = json.loads(out.decode().strip().splitlines()[-1])
    return result


def as_json(decoded: Any) -> Any:
    """A decoded ROS 1 message in rosbridge's JSON form (bytes as base64)."""
    if isinstance(decoded, dict):
        if set(decoded) == {"base64"}:
            return decoded["base64"]
        return {key: as_json(value) for key, value in decoded.items()}
    if isinstance(decoded, list):
        return [as_json(value) for value in decoded]
    return decoded


def same_numbers(a: Any, b: Any) -> bool:
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(same_numbers(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(same_numbers(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, int | float) and isinstance(b, int | float):
        return bool(abs(a - b) <= 1e-9 * max(1.0, abs(a)))
    return bool(a == b)


def find(carried: list[dict[str, Any]], key: Callable[[dict[str, Any]], Any], value: Any) -> Any:
    return next((item for item in carried if key(item["message"]) == value), None)


@NODE_TESTS
@pytest.mark.slow
async def test_lichtblick_opens_a_delayed_run_and_decodes_cbor_raw(
    world_factory: Callable[..., Any],
) -> None:
    world: World = await world_factory(uplink_delay_s=DELAY_S, downlink_delay_s=DELAY_S)
    topics = ["/odom", CAMERA, "/localization/pose", EVENTS]
    async with fake_rover(world) as rover:
        await until_advertised(world, *topics, "/cmd_vel")
        options = {
            "url": world.run_url(world.student),
            "topics": topics,
            "count": 4,
            "within_ms": 90_000,
            "publish": {"topic": "/cmd_vel", "type": "geometry_msgs/Twist", "msg": TWIST},
        }
        player = await run_player(options)
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(rover.commanded.wait(), 30)

    assert player["outcome"] == "done", player["decoded"]
    listing = player["listing"]
    listed = dict(zip(listing["topics"], listing["types"], strict=True))
    assert listed["/rosout"] == "rosgraph_msgs/Log"  # how the player knows it is ROS 1
    assert listed["/odom"] == "nav_msgs/Odometry"
    assert listed[CAMERA] == "sensor_msgs/CompressedImage"
    assert listed["/localization/pose"] == "geometry_msgs/PoseWithCovarianceStamped"
    assert listed["/marsyard/link"] == "marsyard_msgs/LinkState"
    assert listed[EVENTS] == "marsyard_msgs/Event"
    assert listed["/cmd_vel"] == "geometry_msgs/Twist"  # the rover subscribed to it
    assert player["parseErrors"] == []
    assert all(listing["typedefs_full_text"]), "every listed type has its definition"
    odom_text = listing["typedefs_full_text"][listing["topics"].index("/odom")]
    assert "MSG: geometry_msgs/PoseWithCovariance" in odom_text
    assert set(player["nodes"]) == {"/marsyard_server", "/rover"}
    assert CAMERA in player["details"]["/rover"]["publishing"]
    assert "/cmd_vel" in player["details"]["/rover"]["subscribing"]

    sent_at = {(topic, seq_of(msg)): at for at, topic, msg in rover.sent}
    for topic in topics:
        decoded = player["decoded"][topic]
        assert len(decoded) == 4, decoded
        for item in decoded:
            message = as_json(item["message"])
            seq = seq_of(message)
            # through the delay, like every other client
            assert item["at"] / 1000 >= sent_at[(topic, seq)] + DELAY_S - 0.05
            carried = find(player["carried"][topic], seq_of, seq)
            assert carried is not None, f"{topic} #{seq} did not come as JSON too"
            assert same_numbers(message, carried["message"]), topic
    picture = base64.b64decode(as_json(player["decoded"][CAMERA][0]["message"])["data"])
    assert cv2.imdecode(np.frombuffer(picture, np.uint8), cv2.IMREAD_COLOR).shape == (120, 160, 3)

    # the teleop panel's /cmd_vel went up the delay line with the same checks
    assert rover.commands, "the rover never got the teleop command"
    arrived, command = rover.commands[0]
    assert command == TWIST
    assert arrived >= player["publishedAt"] / 1000 + DELAY_S - 0.05


async def test_a_bad_compression_is_a_status_error_and_the_socket_lives(world: World) -> None:
    student = await Peer.connect(world.run_url(world.student))
    await student.send({"op": "set_level", "level": "error"})
    await student.send({"op": "subscribe", "id": "s1", "topic": "/odom", "compression": "png"})
    status = await student.recv()
    assert status["op"] == "status" and status["level"] == "error" and status["id"] == "s1"
    assert "compression" in status["msg"] and "cbor-raw" in status["msg"]
    await student.send({"op": "call_service", "id": "t", "service": "/rosapi/get_time"})
    assert (await student.recv())["values"]["time"]["secs"] > 0
    await student.close()


async def test_rosapi_answers_with_what_the_rover_advertised(world: World) -> None:
    rover = await Peer.connect(world.rover_url())
    await rover.send({"op": "advertise", "topic": "/odom", "type": "nav_msgs/Odometry"})
    await rover.send({"op": "advertise", "topic": "/camera/arm/image/compressed",
                      "type": "acme_msgs/Picture"})  # fmt: skip
    await rover.send({"op": "advertise_service", "service": "/dock", "type": "std_srvs/Trigger"})
    await rover.send({"op": "subscribe", "topic": "/cmd_vel", "type": "geometry_msgs/Twist"})
    # the rover's frames are taken in order: with its last one in, the service is in too
    await until_advertised(world, "/odom", "/camera/arm/image/compressed", "/cmd_vel")
    student = await Peer.connect(world.run_url(world.student))

    async def ask(name: str, **args: Any) -> dict[str, Any]:
        await student.send({"op": "call_service", "id": name, "service": name, "args": args})
        reply = await student.recv_until(lambda f: f.get("id") == name)
        assert reply["result"] is True, reply
        values: dict[str, Any] = reply["values"]
        return values

    listing = await ask("/rosapi/topics_and_raw_types")
    listed = dict(zip(listing["topics"], listing["typedefs_full_text"], strict=True))
    assert set(listed) == {
        "/camera/arm/image/compressed", "/cmd_vel", "/marsyard/link", "/odom", "/rosout"
    }  # fmt: skip
    assert listed["/camera/arm/image/compressed"] == ""  # no definition: none invented
    assert listed["/odom"].startswith("# An estimate of a pose")
    assert (await ask("/rosapi/topic_type", topic="/odom"))["type"] == "nav_msgs/Odometry"
    details = (await ask("/rosapi/message_details", type="geometry_msgs/Twist"))["typedefs"]
    assert [d["type"] for d in details] == ["geometry_msgs/Twist", "geometry_msgs/Vector3"]
    assert details[0]["fieldnames"] == ["linear", "angular"]
    assert (await ask("/rosapi/service_type", service="/dock"))["type"] == "std_srvs/Trigger"
    rover_node = await ask("/rosapi/node_details", node="/rover")
    assert rover_node["subscribing"] == ["/cmd_vel"] and rover_node["services"] == ["/dock"]
    assert "/rosapi/topics_and_raw_types" in (await ask("/rosapi/services"))["services"]

    # cbor-raw of a type without definition comes as JSON, with one warning saying why
    await student.send({"op": "set_level", "level": "warning"})
    arm = "/camera/arm/image/compressed"
    await student.send({"op": "subscribe", "id": "arm", "topic": arm, "compression": "cbor-raw"})
    await rover.send({"op": "publish", "topic": arm, "msg": {"format": "jpeg", "data": ""}})
    warning = await student.recv_until(lambda f: f.get("op") == "status")
    assert warning["id"] == "arm" and "acme_msgs/Picture" in warning["msg"]
    frame = await student.recv_until(lambda f: f.get("op") == "publish")
    assert frame["msg"]["format"] == "jpeg"
    await student.close()
    await rover.close()
