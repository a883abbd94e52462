"""The rover daemon: commands in, bounded motion and telemetry out, on the simulated backend.

`Brain` is the decision core and does no I/O: `on_inbound(command, now)` takes a command from
the link (at most once per id), `tick(now, pose, collided)` gives the velocity to drive for the
next control period [m/s, rad/s] and the events to publish. Teleop `/cmd_vel` drives only while
fresh (the deadman: `deadman_s` on the rover's own receipt clock); a `/marsyard/script` runs
step by step as bounded moves (distance, angle, duration), measured on the rover's odometry.
`SimBackend` is `localization`'s differential-drive body with its encoder odometry. `Daemon`
wires them to a `LinkClient` at `odom_hz` and stops in order on request.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import time
from collections import OrderedDict, deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from localization.odometry import body_motion, integrate_pose, wheel_speeds_for
from localization.sim import BodyParams, DiffDriveBody
from localization.yard import Yard
from rover_agent.link import Inbound, LinkClient
from rover_agent.msgs import (
    EmergencyStop,
    Event,
    EventKind,
    Odometry,
    Quaternion,
    Script,
    ScriptStep,
    Time,
    Twist,
)
from rover_agent.script import LimitsError, Program, ScriptError, ScriptLimits

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class DaemonConfig:
    """What a person sets in rover.json: yard, start pose, limits and timing."""

    yard: str = "mini"
    start: tuple[float, float, float] | None = None  # x [m], y [m], heading [deg]; None: yard's
    max_speed_mps: float = 0.5
    default_speed_mps: float = 0.2
    turn_rate_dps: float = 45.0
    deadman_s: float = 0.5
    odom_hz: float = 10.0
    seed: int = 1


def wrap(angle: float) -> float:
    """An angle [rad] in -pi..pi."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


class SeenIds:
    """The command ids already taken, newest `capacity` remembered (at-most-once execution)."""

    def __init__(self, capacity: int = 10_000) -> None:
        self.capacity = capacity
        self._ids: OrderedDict[str, None] = OrderedDict()

    def first_time(self, command_id: str) -> bool:
        """True the first time an id is seen (and remembers it), False ever after."""
        if command_id in self._ids:
            return False
        self._ids[command_id] = None
        if len(self._ids) > self.capacity:
            self._ids.popitem(last=False)
        return True


@dataclass(frozen=True)
class Segment:
    """One bounded move: `measure` "distance" [m], "turn" [rad, signed] or "time" [s]."""

    measure: str
    amount: float


@dataclass
class Progress:
    segment: Segment
    start_pose: np.ndarray
    started: float
    turned: float = 0.0
    last_heading: float = 0.0


class ScriptRun:
    """A script being executed: its steps, the current step's segments and progress."""

    def __init__(self, script: Script, speed: float) -> None:
        self.script = script
        self.speed = speed
        self.index = -1
        self.segments: deque[Segment] = deque()
        self.progress: Progress | None = None
        self.unsupported = 0
        self.failed_current = False

    @property
    def step(self) -> ScriptStep:
        return self.script.steps[self.index]


class Brain:
    """Commands in, velocities and events out; no I/O, no clock of its own."""

    def __init__(self, config: DaemonConfig, wall: Callable[[], float] = time.time) -> None:
        self.config = config
        self.wall = wall
        self.seen_frames = SeenIds()  # the link's message ids (teleop fills this one fast)
        self.seen_scripts = SeenIds()  # scripts' own ids, kept apart so they are not crowded out
        self.refusing = False
        self.teleop: tuple[float, float] = (0.0, 0.0)
        self.teleop_at = -math.inf
        self.queue: deque[Script] = deque()
        self.run: ScriptRun | None = None
        self.speed = config.default_speed_mps
        self._teleop_refused = False

    def event(self, kind: EventKind, command_id: str = "", **fields: Any) -> Event:
        return Event(
            kind=kind, command_id=command_id, stamp=Time.from_seconds(self.wall()), **fields
        )

    # ---- commands ----

    def on_inbound(self, item: Inbound, now: float) -> list[Event]:
        """Take a command received at `now` [s, rover clock]; events to publish."""
        if item.frame_id and not self.seen_frames.first_time(item.frame_id):
            return []  # the link delivered this frame again: already done
        message = item.message
        if isinstance(message, EmergencyStop):
            return self.stop(f"emergency stop: {message.reason or 'no reason given'}", "estop")
        if self.refusing:
            return [self.event("refused", message="the rover is shutting down")]
        if isinstance(message, Twist):
            return self._teleop(message, now)
        if isinstance(message, Script):
            if not self.seen_scripts.first_time(message.id):
                return [self.event("refused", message.id, message="already executed")]
            # checked again on board, against this rover's own limits, before anything moves
            limits = ScriptLimits(max_speed_mps=self.config.max_speed_mps)
            try:
                Program.from_message(message.to_ros(), limits)
            except (ScriptError, LimitsError) as error:
                return [self.event("refused", message.id, message=f"script refused: {error}")]
            self.queue.append(message)
        return []

    def _teleop(self, twist: Twist, now: float) -> list[Event]:
        if self.run is not None:
            if self._teleop_refused:
                return []
            self._teleop_refused = True
            return [self.event("refused", message="a script is running: /cmd_vel ignored")]
        limit = self.config.max_speed_mps
        v = max(-limit, min(limit, twist.linear.x))
        rate = math.radians(self.config.turn_rate_dps)
        self.teleop = (v, max(-rate, min(rate, twist.angular.z)))
        self.teleop_at = now
        return []

    def stop(self, why: str, kind: str = "stop") -> list[Event]:
        """Stop the motors and cancel the script and the queue; events saying so."""
        events = []
        if kind == "estop":
            events.append(self.event("emergency_stop", message=why))
        self.teleop, self.teleop_at = (0.0, 0.0), -math.inf
        if self.run is not None:
            events.append(self._step_event("step_failed", why))
            events.append(self.event("script_failed", self.run.script.id, message=why))
            self.run = None
        for script in self.queue:
            events.append(self.event("script_failed", script.id, message=why))
        self.queue.clear()
        return events

    # ---- control ----

    def tick(
        self, now: float, pose: np.ndarray, collided: bool
    ) -> tuple[float, float, list[Event]]:
        """The velocity (v [m/s], omega [rad/s]) for the next period, and events."""
        events: list[Event] = []
        if self.run is None and self.queue:
            script = self.queue.popleft()
            self.run = ScriptRun(script, self.speed)
            self._teleop_refused = False
            events.append(self.event("script_started", script.id))
        if self.run is not None:
            v, w = self._script_tick(now, pose, collided, events)
            return v, w, events
        if now - self.teleop_at > self.config.deadman_s:
            return 0.0, 0.0, events
        return self.teleop[0], self.teleop[1], events

    def _step_event(self, kind: EventKind, message: str = "") -> Event:
        assert self.run is not None
        step = self.run.step if 0 <= self.run.index < len(self.run.script.steps) else None
        return self.event(
            kind,
            self.run.script.id,
            step=step.index if step else -1,
            line=step.line if step else 0,
            message=message,
        )

    def _script_tick(
        self, now: float, pose: np.ndarray, collided: bool, events: list[Event]
    ) -> tuple[float, float]:
        run = self.run
        assert run is not None
        while True:
            if run.progress is not None:
                velocity, failure = self._advance(run.progress, run, now, pose, collided)
                if failure:
                    events.append(self._step_event("step_failed", failure))
                    events.append(self.event("script_failed", run.script.id, message=failure))
                    self.run = None
                    return 0.0, 0.0
                if velocity is not None:
                    return velocity
                run.progress = None
            if run.segments:
                segment = run.segments.popleft()
                run.progress = Progress(segment, pose.copy(), now, last_heading=float(pose[2]))
                continue
            if run.index >= 0 and not run.failed_current:
                events.append(self._step_event("step_done"))
            run.index += 1
            if run.index >= len(run.script.steps):
                skipped = f" ({run.unsupported} step(s) not supported)" if run.unsupported else ""
                events.append(self.event("script_done", run.script.id, message="done" + skipped))
                self.run = None
                return 0.0, 0.0
            events.append(self._step_event("step_started"))
            problem = self._plan(run, pose)
            run.failed_current = bool(problem)
            if problem:
                events.append(self._step_event("step_failed", problem))
                if not problem.startswith("not supported"):
                    events.append(self.event("script_failed", run.script.id, message=problem))
                    self.run = None
                    return 0.0, 0.0
                run.unsupported += 1  # harmless to skip: go on with the next step

    def _plan(self, run: ScriptRun, pose: np.ndarray) -> str:
        """Segments of the current step from `pose`; a refusal's reason, or ""."""
        step, heading = run.step, float(pose[2])
        op, args = step.op, step.args
        if op == "forward":
            run.segments.append(Segment("distance", args[0]))
        elif op == "back":
            run.segments.append(Segment("distance", -args[0]))
        elif op == "turn":
            run.segments.append(Segment("turn", math.radians(args[0])))
        elif op == "face":
            run.segments.append(Segment("turn", wrap(math.radians(args[0]) - heading)))
        elif op == "goto":
            dx, dy = args[0] - float(pose[0]), args[1] - float(pose[1])
            run.segments.append(Segment("turn", wrap(math.atan2(dy, dx) - heading)))
            run.segments.append(Segment("distance", math.hypot(dx, dy)))
        elif op == "wait":
            run.segments.append(Segment("time", args[0]))
        elif op == "speed":
            if args[0] > self.config.max_speed_mps:
                limit = self.config.max_speed_mps
                return f"speed {args[0]:g} m/s is above this rover's limit {limit:g} m/s"
            run.speed = self.speed = args[0]
        else:
            return f"not supported by the sim backend yet: {op}"
        return ""

    def _advance(
        self, progress: Progress, run: ScriptRun, now: float, pose: np.ndarray, collided: bool
    ) -> tuple[tuple[float, float] | None, str]:
        """(velocity, "") while moving, (None, "") when done, (None, reason) on failure."""
        segment, dt = progress.segment, 1.0 / self.config.odom_hz
        progress.turned += wrap(float(pose[2]) - progress.last_heading)
        progress.last_heading = float(pose[2])
        elapsed = now - progress.started
        rate = math.radians(self.config.turn_rate_dps)
        if segment.measure == "time":
            return (None if elapsed >= segment.amount else (0.0, 0.0)), ""
        if segment.measure == "distance":
            done = float(np.hypot(*(pose[:2] - progress.start_pose[:2])))
            remaining, expected = abs(segment.amount) - done, abs(segment.amount) / run.speed
        else:
            remaining = abs(segment.amount) - abs(progress.turned)
            expected = abs(segment.amount) / rate
        if remaining <= 1e-3:
            return None, ""
        if collided and segment.measure == "distance":
            return None, "blocked: the rover hit an obstacle"
        if elapsed > 2.0 * expected + 2.0:
            return None, "timed out before the move was done"
        sign = 1.0 if segment.amount >= 0 else -1.0
        if segment.measure == "distance":
            return (sign * min(run.speed, remaining / dt), 0.0), ""
        return (0.0, sign * min(rate, remaining / dt)), ""


class SimBackend:
    """`localization`'s body in a yard, driven by (v, omega); odometry from its encoders."""

    def __init__(self, yard: Yard, config: DaemonConfig, params: BodyParams = BodyParams()):
        self.params = params
        if config.start is None:
            self.body = DiffDriveBody.at_start(yard, params, seed=config.seed)
        else:
            x, y, heading_deg = config.start
            pose = np.array([x, y, math.radians(heading_deg)])
            self.body = DiffDriveBody(yard, params, pose, seed=config.seed)
        self.odom_pose = self.body.pose.copy()  # what the encoders say, not the truth
        self.velocity = (0.0, 0.0)
        self.seq = 0

    def drive(self, v: float, omega: float, dt: float) -> bool:
        """Drive at (v [m/s], omega [rad/s]) for dt [s]; True if the body hit something."""
        left, right = wheel_speeds_for(v, omega, self.params.geometry)
        step = self.body.step(left, right, dt)
        distance, turn = body_motion(step.odometry.left, step.odometry.right, self.params.geometry)
        self.odom_pose = integrate_pose(self.odom_pose, distance, turn)
        self.velocity = (distance / dt, turn / dt) if dt > 0 else (0.0, 0.0)
        return step.collided

    def odometry(self, stamp: float) -> dict[str, Any]:
        """The odometry estimate as a nav_msgs/Odometry message (rosbridge JSON)."""
        self.seq += 1
        x, y, heading = (float(v) for v in self.odom_pose)
        message = Odometry.model_validate(
            {
                "header": {"seq": self.seq, "stamp": Time.from_seconds(stamp), "frame_id": "odom"},
                "child_frame_id": "base_link",
                "pose": {
                    "pose": {
                        "position": {"x": x, "y": y, "z": 0.0},
                        "orientation": Quaternion.from_yaw(heading),
                    }
                },
                "twist": {
                    "twist": {
                        "linear": {"x": self.velocity[0]},
                        "angular": {"z": self.velocity[1]},
                    }
                },
            },
            strict=False,
        )
        return message.to_ros()


class Daemon:
    """The control loop at `odom_hz` between the link and the backend; stops in order."""

    def __init__(
        self,
        config: DaemonConfig,
        backend: SimBackend,
        client_factory: Callable[[Callable[[Inbound], None]], LinkClient],
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.config, self.backend, self.clock = config, backend, clock
        self.brain = Brain(config)
        self.client = client_factory(self._on_inbound)
        self._stopping = asyncio.Event()

    def _on_inbound(self, item: Inbound) -> None:
        for event in self.brain.on_inbound(item, self.clock()):
            self._publish_event(event)

    def _publish_event(self, event: Event) -> None:
        log.info("event %s %s step %d %s", event.kind, event.command_id, event.step, event.message)
        self.client.publish("/marsyard/events", event.to_ros(), durable=True)

    def request_stop(self) -> None:
        self._stopping.set()

    async def run(self) -> None:
        link = asyncio.create_task(self.client.run())
        period = 1.0 / self.config.odom_hz
        collided = False
        next_tick = self.clock()
        try:
            while not self._stopping.is_set():
                v, omega, events = self.brain.tick(self.clock(), self.backend.odom_pose, collided)
                for event in events:
                    self._publish_event(event)
                collided = self.backend.drive(v, omega, period)
                self.client.publish("/odom", self.backend.odometry(time.time()), durable=False)
                next_tick += period
                delay = max(0.0, next_tick - self.clock())
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(self._stopping.wait(), delay)
            await self._shutdown()
        finally:
            link.cancel()

    async def _shutdown(self) -> None:
        """Refuse new commands, stop the motors, flush what waits to be sent, close."""
        self.brain.refusing = True
        for event in self.brain.stop("the rover daemon is stopping"):
            self._publish_event(event)
        self.backend.drive(0.0, 0.0, 1.0 / self.config.odom_hz)
        self.client.publish("/odom", self.backend.odometry(time.time()), durable=False)
        if self.client.connected.is_set() and not await self.client.flush(2.0):
            log.warning("%d message(s) not sent before closing", len(self.client.outbox))
        await self.client.close()
