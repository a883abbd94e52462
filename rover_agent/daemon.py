"""The rover daemon: the brain between the link, the drive backend and the camera.

Three watched loops: control at `odom_hz` (brain tick, drive, /odom, /sim/ground_truth), the
camera at its frame rate (grab, localize, JPEG, /camera/NAME/image/compressed and
/localization/pose; pictures that scripts `capture`), status at `status_hz`
(/marsyard/status). The localizer gets the encoders' readings and the camera's frames only,
never the simulator's truth; it runs in a worker thread, one frame at a time, so the control
loop never waits for it. State (executed ids, unfinished commands, unacknowledged events, the
localizer, a simulated body) is saved to disk as it changes and restored on start. A signal
stops it in order: refuse new commands, stop the motors, flush, save, close.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import secrets
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from localization.geometry import wrap_angle
from localization.localizer import Localizer
from localization.odometry import WheelOdometry, body_motion, integrate_pose
from localization.yard import Yard
from rover_agent.backends import DriveBackend, DriveReading
from rover_agent.brain import Brain, CaptureRequest, SeenIds
from rover_agent.cameras import Camera, CameraError
from rover_agent.config import RoverConfig
from rover_agent.link import Inbound, LinkClient
from rover_agent.msgs import Event, Script, camera_topic
from rover_agent.state import StateStore
from rover_agent.supervise import Supervisor
from rover_agent.telemetry import (
    battery_percentage,
    compressed_image,
    ground_truth,
    odometry,
    pose_with_covariance,
    rover_status,
)

log = logging.getLogger(__name__)

SAVE_EVERY_S = 2.0  # the localizer and the body; commands and events are saved at once
CAMERA_RETRY_S = 1.0


@dataclass
class Frame:
    """What one camera cycle produced (in the worker thread)."""

    jpeg: bytes
    estimate: tuple[np.ndarray, np.ndarray, str] | None  # pose, covariance, verdict
    capture: bytes | None
    localizer_state: dict[str, Any] | None
    taken: float  # wall clock [s] when the picture was taken: the stamp of all it gives


class Daemon:
    def __init__(
        self,
        config: RoverConfig,
        yard: Yard,
        backend: DriveBackend,
        camera: Camera | None,
        localizer: Localizer | None,
        client_factory: Callable[..., LinkClient],
        state: StateStore | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.config, self.yard, self.backend, self.camera = config, yard, backend, camera
        self.localizer, self.store, self.clock = localizer, state, clock
        self.brain = Brain(config, yard, can_drive=backend.name != "none")
        down = ["/odom", "/marsyard/events", "/marsyard/status"]
        if camera is not None:
            down.append(camera_topic(camera.name))
        if localizer is not None:
            down.append("/localization/pose")
        if backend.true_pose() is not None:
            down.append("/sim/ground_truth")
        self.client = client_factory(self._on_inbound, down, self._mark_dirty)
        self.supervisor = Supervisor(self._fatal)
        start = config.start or (yard.start.x, yard.start.y, yard.start.heading_deg)
        self.odom_pose = np.array([start[0], start[1], math.radians(start[2])])
        # the localizer's last estimate and the odometry pose at the picture it came from
        self.estimate: tuple[np.ndarray, np.ndarray, str] | None = None
        self.readings: list[WheelOdometry] = []
        self.velocity = (0.0, 0.0)
        self.battery_v: float | None = None
        self.health: dict[str, str] = {}  # part -> problem, for /marsyard/status
        self.drive_health = "ok"  # the backend's own level: a lost cable is an error
        self.frames_sent = 0
        self.exit_code = 0
        self._boot = secrets.token_hex(4)
        self._events = 0
        self._seq = 0
        self._dirty = False
        self._localizer_state: dict[str, Any] | None = None
        self._stopping = asyncio.Event()

    # ---- state ----

    def restore(self) -> None:
        """Load the saved state; report what a restart interrupted."""
        document = self.store.load() if self.store is not None else None
        if document is None:
            return
        self.brain.seen_scripts = SeenIds(ids=document.get("executed", []))
        for event_id, frame in document.get("events", []):
            self.client.outbox.put("event", frame, event_id)
        if document.get("odom_pose"):
            self.odom_pose = np.array(document["odom_pose"], dtype=float)
        backend_state = document.get("backend")
        if backend_state is not None:
            self.backend.load_dict(backend_state)
        if self.localizer is not None and document.get("localizer"):
            try:
                state = Localizer.from_dict(document["localizer"], "state: localizer")
                self.localizer.memory, self.localizer.filter = state.memory, state.filter
            except (KeyError, TypeError, ValueError) as error:
                # a state saved by another version: the rover localizes again from scratch
                log.warning("the saved localizer state is not usable (%s): starting afresh", error)
        for event in self.brain.interrupted(document.get("unfinished", [])):
            self._publish_event(event)
        self.save()

    def snapshot(self) -> dict[str, Any]:
        return {
            "executed": self.brain.seen_scripts.to_list(),
            "unfinished": self.brain.unfinished(),
            "events": self.client.outbox.pending_events(),
            "odom_pose": [float(v) for v in self.odom_pose],
            "backend": self.backend.to_dict(),
            "localizer": self._localizer_state,
        }

    def save(self) -> None:
        self._dirty = False
        if self.store is not None:
            self.store.save(self.snapshot())

    def _mark_dirty(self) -> None:
        self._dirty = True

    # ---- inbound ----

    def _on_inbound(self, item: Inbound) -> None:
        events = self.brain.on_inbound(item, self.clock())
        if isinstance(item.message, Script):
            self.save()  # its id is on disk before it can move anything
        for event in events:  # (a stop zeroes the brain's velocity: the next tick stops)
            self._publish_event(event)

    def _publish_event(self, event: Event) -> None:
        self._events += 1
        log.info("event %s %s step %d %s", event.kind, event.command_id, event.step, event.message)
        key = f"ev-{self._boot}-{self._events}"
        self.client.publish("/marsyard/events", event.to_ros(), "event", key)
        self._dirty = True

    # ---- life ----

    def request_stop(self) -> None:
        self._stopping.set()

    def _fatal(self, why: str) -> None:
        self.exit_code = 1
        self.request_stop()

    async def run(self) -> int:
        """Until a stop is requested (or a vital part fails: exit status 1)."""
        await self.backend.start()
        self.restore()
        watch = self.supervisor.watch
        watch("link", self.client.run, restart=True)
        watch("control", self._control_loop, restart=False)
        watch("status", self._status_loop, restart=True)
        watch("saver", self._save_loop, restart=True)
        if self.camera is not None:
            watch("camera", self._camera_loop, restart=True)
        try:
            await self._stopping.wait()
            await self._shutdown()
        finally:
            await self.supervisor.cancel()
        return self.exit_code

    @property
    def best(self) -> tuple[np.ndarray, str]:
        """The rover's best pose and the localizer's verdict: the last estimate moved on by
        the odometry since its picture when localized, else the odometry alone."""
        if self.estimate is None or self.estimate[2] != "localized":
            return self.odom_pose.copy(), "scan"
        pose, odom_then, verdict = self.estimate
        return compose(pose, relative(odom_then, self.odom_pose)), verdict

    async def _sleep_until(self, deadline: float) -> None:
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(self._stopping.wait(), max(0.0, deadline - self.clock()))

    async def _control_loop(self) -> None:
        period = 1.0 / self.config.odom_hz
        collided = False
        next_tick = self.clock()
        while not self._stopping.is_set():
            best_pose, verdict = self.best
            v, omega, events = self.brain.tick(
                self.clock(), self.odom_pose, best_pose, collided, verdict == "localized"
            )
            for event in events:
                self._publish_event(event)
            reading = await self.backend.drive(v, omega, period)
            collided = reading.collided
            self._take_reading(reading)
            stamp = time.time()
            self._seq += 1
            if reading.odometry is not None:  # a fixed camera has no wheels to tell of
                message = odometry(self.odom_pose, self.velocity, stamp, self._seq)
                self.client.publish("/odom", message, "telemetry")
            truth = self.backend.true_pose()
            if truth is not None:  # where the body is from now until its next step
                message = ground_truth(truth, stamp, self._seq)
                self.client.publish("/sim/ground_truth", message, "telemetry")
            next_tick += period
            if next_tick < self.clock() - 1.0:
                next_tick = self.clock()  # far behind (a stall): do not race to catch up
            await self._sleep_until(next_tick)

    def _take_reading(self, reading: DriveReading) -> None:
        self.battery_v = reading.battery_voltage
        if reading.health != "ok":
            self.health["drive"] = reading.health_message or reading.health
            self.drive_health = reading.health
        else:
            self.health.pop("drive", None)
            self.drive_health = "ok"
        if reading.odometry is None:
            return
        odo = reading.odometry
        distance, turn = body_motion(odo.left, odo.right, self.backend.geometry)
        self.odom_pose = integrate_pose(self.odom_pose, distance, turn)
        self.velocity = (distance / odo.dt, turn / odo.dt) if odo.dt > 0 else (0.0, 0.0)
        if self.localizer is not None:
            self.readings.append(odo)
            if self.camera is None or "camera" in self.health:
                self._feed_odometry()  # no frames coming: keep the filter's prediction current

    def _feed_odometry(self) -> None:
        readings, self.readings = self.readings, []
        assert self.localizer is not None
        for odo in readings:
            self.localizer.on_odometry(odo)
        if self.localizer.validation() != "localized":
            self.estimate = None

    async def _camera_loop(self) -> None:
        assert self.camera is not None
        camera, settings = self.camera, self.config.camera
        topic = camera_topic(camera.name)
        period = 1.0 / settings.fps
        next_frame = self.clock()
        last_saved = -math.inf
        while not self._stopping.is_set():
            request = self._next_capture(camera.name)
            readings, self.readings = self.readings, []
            odom_then = self.odom_pose.copy()
            camera.trigger()
            keep_state = self.clock() - last_saved >= SAVE_EVERY_S
            try:
                frame = await asyncio.to_thread(self._frame_work, readings, request, keep_state)
            except CameraError as error:
                self.health["camera"] = f"camera {camera.name}: {error}"
                if request is not None:
                    for event in self.brain.capture_done(request, str(error)):
                        self._publish_event(event)
                log.warning("%s", self.health["camera"])
                await self._sleep_until(self.clock() + CAMERA_RETRY_S)
                next_frame = self.clock()
                continue
            self.health.pop("camera", None)
            stamp = frame.taken
            self.client.publish(topic, compressed_image(frame.jpeg, stamp, camera.name), "frame")
            self.frames_sent += 1
            if frame.capture is not None and request is not None:
                message = compressed_image(frame.capture, stamp, f"capture:{request.key}")
                self.client.publish(topic, message, "frame", f"{topic}#capture")
                for event in self.brain.capture_done(request):
                    self._publish_event(event)
            if frame.estimate is not None:
                pose, cov, verdict = frame.estimate
                self.estimate = (pose, odom_then, verdict)
                self.client.publish(
                    "/localization/pose", pose_with_covariance(pose, cov, stamp), "telemetry"
                )
            if frame.localizer_state is not None:
                self._localizer_state, last_saved = frame.localizer_state, self.clock()
            next_frame += period
            if next_frame < self.clock():
                next_frame = self.clock()  # slower than the rate: never queue frames up
            await self._sleep_until(next_frame)

    def _next_capture(self, camera_name: str) -> CaptureRequest | None:
        requests = self.brain.capture_requests
        while requests:
            request = requests.popleft()
            if request.camera == camera_name:
                return request
            for event in self.brain.capture_done(
                request, f"this rover has no camera {request.camera!r}"
            ):
                self._publish_event(event)
        return None

    def _frame_work(
        self, readings: list[WheelOdometry], request: CaptureRequest | None, keep_state: bool
    ) -> Frame:
        """In the worker thread: odometry, one picture, the localizer, the JPEGs."""
        assert self.camera is not None
        localizer = self.localizer if self.camera.fixed_pose is None else None
        if localizer is not None:
            for odo in readings:
                localizer.on_odometry(odo)
        image = self.camera.grab()
        estimate = None
        if localizer is not None:
            result = localizer.on_image(image)
            estimate = (result.pose, result.cov, result.status)
        quality = self.config.camera.jpeg_quality
        jpeg = _encode(image, quality)
        capture = _encode(image, self.config.camera.capture_quality) if request else None
        state = localizer.to_dict() if localizer is not None and keep_state else None
        return Frame(jpeg, estimate, capture, state, self.camera.taken)

    async def _status_loop(self) -> None:
        period = 1.0 / self.config.status_hz
        while not self._stopping.is_set():
            _best_pose, verdict = self.best
            health = "error" if self.drive_health == "error" else "warning" if self.health else "ok"
            active = self.brain.pool.active
            message = rover_status(
                battery_voltage=self.battery_v,
                percentage=battery_percentage(self.battery_v),
                health=health,
                health_message="; ".join(self.health.values()),
                localized=verdict == "localized",
                active_command_id=active.id if active else "",
                pool=self.brain.pool.entries(),
                stamp=time.time(),
            )
            self.client.publish("/marsyard/status", message, "telemetry")
            await self._sleep_until(self.clock() + period)

    async def _save_loop(self) -> None:
        """Events and acknowledgements within 0.2 s; the rest every SAVE_EVERY_S."""
        last = self.clock()
        while not self._stopping.is_set():
            await self._sleep_until(self.clock() + 0.2)
            if self._dirty or self.clock() - last >= SAVE_EVERY_S:
                self.save()
                last = self.clock()

    async def _shutdown(self) -> None:
        """Refuse new commands, stop the motors, flush what waits to be sent, save, close."""
        self.brain.refusing = True
        for event in self.brain.stop("the rover daemon is stopping"):
            self._publish_event(event)
        with contextlib.suppress(Exception):
            await self.backend.stop_motors()
        if self.client.connected.is_set() and not await self.client.flush(2.0):
            log.warning("%d message(s) not sent before closing", self.client.outbox.events_waiting)
        self.save()
        await self.client.close()
        if self.camera is not None:
            self.camera.close()
        await self.backend.close()


def relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pose b (3,) in the frame of pose a: the motion from a to b."""
    c, s = math.cos(a[2]), math.sin(a[2])
    dx, dy = b[0] - a[0], b[1] - a[1]
    return np.array([c * dx + s * dy, -s * dx + c * dy, wrap_angle(b[2] - a[2])])


def compose(a: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Pose a (3,) moved on by the motion d (3,) in its own frame."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array(
        [a[0] + c * d[0] - s * d[1], a[1] + s * d[0] + c * d[1], wrap_angle(a[2] + d[2])]
    )


def _encode(image: np.ndarray, quality: int) -> bytes:
    ok, data = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise CameraError("JPEG encoding failed")
    return data.tobytes()
