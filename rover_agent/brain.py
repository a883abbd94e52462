"""The rover's decisions: commands in, velocities and events out; no I/O, no clock of its own.

`on_inbound(command, now)` takes a command from the link (at most once per id: the ids are
saved with the daemon's state); scripts go into the `CommandPool`. `tick(now, odom_pose,
best_pose, collided, localized)` gives the velocity for the next control period [m/s, rad/s]
and the events to publish. Moves are measured on the encoders' odometry (relative motion);
where to go (`goto`, `face`) and whether a script stays in the yard are judged on the rover's
best pose, the localizer's estimate when it has one. Teleop `/cmd_vel` drives only while fresh
(the deadman, on the rover's own receipt clock) and never past the yard's boundary or into a
known obstacle. `capture` asks the daemon for a picture (`capture_requests`) and waits for
`capture_done`; `scan` turns until the localizer says "localized".
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict, deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from localization.geometry import wrap_angle
from rover_agent.msgs import (
    EmergencyStop,
    Event,
    EventKind,
    Pose2D,
    Script,
    ScriptStep,
    Time,
    Twist,
)
from rover_agent.pool import Change, CommandPool
from rover_agent.script import LimitsError, Program, ScriptError, ScriptLimits
from rover_agent.script.preview import FootprintChecker, PreviewParams, first_problem, preview

if TYPE_CHECKING:
    from localization.yard import Yard
    from rover_agent.config import RoverConfig
    from rover_agent.link import Inbound

GOTO_TOLERANCE_M = 0.03  # a goto is done this close to its point (on the best pose)
GOTO_STEER_GAIN = 2.0  # turn rate per heading error [1/s]
TELEOP_LOOKAHEAD_S = 0.4  # teleop stops this far (in time) before the boundary
CAPTURE_TIMEOUT_S = 10.0
SCAN_TURN_RAD = 2.0 * math.pi


class SeenIds:
    """The command ids already taken, newest `capacity` remembered (at-most-once execution)."""

    def __init__(self, capacity: int = 10_000, ids: list[str] | None = None) -> None:
        self.capacity = capacity
        self._ids: OrderedDict[str, None] = OrderedDict.fromkeys(ids or [])

    def first_time(self, command_id: str) -> bool:
        """True the first time an id is seen (and remembers it), False ever after."""
        if command_id in self._ids:
            return False
        self._ids[command_id] = None
        if len(self._ids) > self.capacity:
            self._ids.popitem(last=False)
        return True

    def to_list(self) -> list[str]:
        return list(self._ids)


@dataclass(frozen=True)
class Segment:
    """One bounded move: "distance" [m], "turn" [rad, signed], "time" [s], "approach" (drive
    to `target` steering on the best pose; amount: the planned distance [m]), or "capture" /
    "scan" (amount unused), which end when the daemon's picture or the localizer says so."""

    measure: str
    amount: float = 0.0
    target: tuple[float, float] = (0.0, 0.0)


@dataclass
class Progress:
    segment: Segment
    start_pose: np.ndarray
    started: float
    turned: float = 0.0
    last_heading: float = 0.0


def capture_key(command_id: str, step: int) -> str:
    return f"{command_id}:{step}"


@dataclass(frozen=True)
class CaptureRequest:
    """A picture the running script waits for; `key` is "<command id>:<step index>"."""

    key: str
    command_id: str
    step: int
    line: int
    camera: str


@dataclass
class ScriptRun:
    """A script being executed: its steps, the current step's segments and progress."""

    script: Script
    speed: float
    index: int = -1
    segments: deque[Segment] = field(default_factory=deque)
    progress: Progress | None = None
    unsupported: int = 0
    failed_current: bool = False
    suspended: bool = False

    @property
    def step(self) -> ScriptStep:
        return self.script.steps[self.index]

    def suspend(self, pose: np.ndarray) -> None:
        """Preempted: what is left of the current move is done when the script resumes."""
        self.suspended = True
        progress, self.progress = self.progress, None
        if progress is None:
            return
        segment = progress.segment
        if segment.measure == "distance":
            done = float(np.hypot(*(pose[:2] - progress.start_pose[:2])))
            left = max(0.0, abs(segment.amount) - done)
            self.segments.appendleft(Segment("distance", math.copysign(left, segment.amount)))
        elif segment.measure == "turn":
            left = max(0.0, abs(segment.amount) - abs(progress.turned))
            self.segments.appendleft(Segment("turn", math.copysign(left, segment.amount)))
        else:  # a wait, capture or scan starts again
            self.segments.appendleft(segment)
        if self.step.op in ("goto", "face"):
            self.segments.clear()  # aimed at a place: planned again from where the rover is
            self.index -= 1
            self.failed_current = True  # (its step_done is not due yet)


class Brain:
    """Commands in, velocities and events out (see the module docstring)."""

    def __init__(
        self,
        config: RoverConfig,
        yard: Yard | None,
        can_drive: bool = True,
        wall: Callable[[], float] = time.time,
    ) -> None:
        self.config, self.yard, self.can_drive, self.wall = config, yard, can_drive, wall
        self.seen_frames = SeenIds()  # the link's message ids (teleop fills this one fast)
        self.seen_scripts = SeenIds()  # scripts' own ids, kept apart so they are not crowded out
        self.pool = CommandPool()
        self.runs: dict[str, ScriptRun] = {}
        self.running: str | None = None
        self.refusing = False
        self.teleop: tuple[float, float] = (0.0, 0.0)
        self.teleop_at = -math.inf
        self.speed = config.default_speed_mps
        self.pose = Pose2D()  # the best pose at the last tick, stamped on events
        self.capture_requests: deque[CaptureRequest] = deque()
        self.captured: dict[str, str] = {}  # key -> "" (taken) or why not
        self.checker = (
            FootprintChecker.for_yard(yard, config.rover_radius_m) if yard is not None else None
        )
        self._teleop_refused = False
        self._teleop_clamped = False

    def event(self, kind: EventKind, command_id: str = "", **fields: Any) -> Event:
        return Event(
            kind=kind,
            command_id=command_id,
            stamp=Time.from_seconds(self.wall()),
            pose=self.pose,
            **fields,
        )

    def _pool_events(self, changes: list[Change], reported: str = "") -> list[Event]:
        """pool_changed for each change; script_failed for a command cancelled from outside
        (not `reported`, whose failure its own run has reported already)."""
        events = []
        for change in changes:
            command = change.command
            events.append(
                self.event(
                    "pool_changed",
                    command.id,
                    status=change.status,
                    priority=command.priority,
                    message=change.reason,
                )
            )
            run = self.runs.get(command.id)
            if change.status == "cancelled" and run is not None and change.reason:
                if command.id == self.running and run.progress is not None:
                    events.append(self._step_event(run, "step_failed", change.reason))
                events.append(self.event("script_failed", command.id, message=change.reason))
                del self.runs[command.id]
            elif change.status == "cancelled" and command.id != reported and run is None:
                events.append(self.event("script_failed", command.id, message=change.reason))
        return events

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
            return self._script(message)
        return []

    def _script(self, script: Script) -> list[Event]:
        if not self.seen_scripts.first_time(script.id):
            return [self.event("refused", script.id, message="already executed")]
        if not self.can_drive and any(s.op != "capture" for s in script.steps):
            return [self.event("refused", script.id, message="this rover has no wheels")]
        # checked again on board, against this rover's own limits, before anything moves
        limits = ScriptLimits(max_speed_mps=self.config.max_speed_mps)
        try:
            Program.from_message(script.to_ros(), limits)
        except (ScriptError, LimitsError) as error:
            return [self.event("refused", script.id, message=f"script refused: {error}")]
        return self._pool_events(self.pool.submit(script))

    def _teleop(self, twist: Twist, now: float) -> list[Event]:
        if self.pool.active is not None:
            if self._teleop_refused:
                return []
            self._teleop_refused = True
            return [self.event("refused", message="a script is running: /cmd_vel ignored")]
        if not self.can_drive:
            return []
        limit = self.config.max_speed_mps
        v = max(-limit, min(limit, twist.linear.x))
        rate = math.radians(self.config.turn_rate_dps)
        self.teleop = (v, max(-rate, min(rate, twist.angular.z)))
        self.teleop_at = now
        return []

    def stop(self, why: str, kind: str = "stop") -> list[Event]:
        """Stop the motors and cancel every command; events saying so."""
        events = [self.event("emergency_stop", message=why)] if kind == "estop" else []
        self.teleop, self.teleop_at = (0.0, 0.0), -math.inf
        events.extend(self._pool_events(self.pool.cancel_all(why)))
        self.runs.clear()
        self.running = None
        return events

    def interrupted(self, command_ids: list[str]) -> list[Event]:
        """After a restart: the commands that were unfinished are reported as failed."""
        why = "interrupted: the rover daemon restarted before it finished"
        events = []
        for command_id in command_ids:
            events.append(self.event("pool_changed", command_id, status="cancelled", message=why))
            events.append(self.event("script_failed", command_id, message=why))
        return events

    def unfinished(self) -> list[str]:
        """The ids of the commands not finished (saved, to report them after a restart)."""
        return [
            c.id
            for c in self.pool.commands.values()
            if c.status in ("active", "pending", "preempted")
        ]

    def capture_done(self, request: CaptureRequest, problem: str = "") -> list[Event]:
        """The daemon took (problem "") or could not take the picture a script asked for."""
        self.captured[request.key] = problem
        if problem:
            return []
        return [
            self.event(
                "capture",
                request.command_id,
                step=request.step,
                line=request.line,
                camera=request.camera,
                message=f"picture taken by camera {request.camera}",
            )
        ]

    # ---- control ----

    def tick(
        self,
        now: float,
        odom_pose: np.ndarray,
        best_pose: np.ndarray,
        collided: bool,
        localized: bool,
    ) -> tuple[float, float, list[Event]]:
        """The velocity (v [m/s], omega [rad/s]) for the next period, and events."""
        self.pose = Pose2D(x=float(best_pose[0]), y=float(best_pose[1]), theta=float(best_pose[2]))
        events: list[Event] = []
        while True:
            active = self.pool.active
            if self.running is not None and (active is None or active.id != self.running):
                previous = self.runs.get(self.running)
                if previous is not None:
                    previous.suspend(odom_pose)
                self.running = None
            if active is None:
                break
            run = self.runs.get(active.id)
            if run is None:
                problem = self._refusal(active.script, best_pose)
                if problem:
                    events.append(self.event("refused", active.id, message=problem))
                    events.extend(self._pool_events(self.pool.finish(active.id, False, problem)))
                    continue
                run = self.runs[active.id] = ScriptRun(active.script, self.speed)
                self._teleop_refused = False
                events.append(self.event("script_started", active.id))
            run.suspended = False
            self.running = active.id
            v, w, finished = self._script_tick(
                run, now, odom_pose, best_pose, collided, localized, events
            )
            if finished is None:
                return v, w, events
            del self.runs[active.id]
            self.running = None
            changes = self.pool.finish(active.id, finished)
            events.extend(self._pool_events(changes, reported=active.id))
            return 0.0, 0.0, events
        if now - self.teleop_at > self.config.deadman_s:
            return 0.0, 0.0, events
        v, w = self.teleop
        return self._clamp_teleop(v, best_pose), w, events

    def _refusal(self, script: Script, pose: np.ndarray) -> str:
        """Why a script may not start from `pose` (it would leave the yard or hit an
        obstacle), naming the step; "" if it may."""
        if self.yard is None or not self.can_drive:
            return ""
        program = Program.from_message(script.to_ros())
        start = (float(pose[0]), float(pose[1]), math.degrees(float(pose[2])))
        params = PreviewParams(
            speed_mps=self.speed,
            turn_rate_dps=self.config.turn_rate_dps,
            rover_radius_m=self.config.rover_radius_m,
        )
        problem = first_problem(preview(program, self.yard, start, params))
        if problem is None:
            return ""
        what = "leave the yard" if problem.outside else "hit an obstacle"
        return (
            f"refused before moving: step {problem.step + 1} (line {problem.line}) would {what} "
            f"at ({problem.x:.2f}, {problem.y:.2f})"
        )

    def _clamp_teleop(self, v: float, pose: np.ndarray) -> float:
        """No teleop past the boundary: the forward (or backward) speed stops short of it."""
        if self.checker is None or v == 0.0:
            return v
        ahead = v * TELEOP_LOOKAHEAD_S + math.copysign(0.02, v)
        a = (float(pose[0]), float(pose[1]))
        b = (a[0] + ahead * math.cos(pose[2]), a[1] + ahead * math.sin(pose[2]))
        outside, hit = self.checker.along(b, b)
        if outside or hit:
            return 0.0
        return v

    def _step_event(self, run: ScriptRun, kind: EventKind, message: str = "") -> Event:
        step = run.step if 0 <= run.index < len(run.script.steps) else None
        return self.event(
            kind,
            run.script.id,
            step=step.index if step else -1,
            line=step.line if step else 0,
            message=message,
        )

    def _script_tick(
        self,
        run: ScriptRun,
        now: float,
        pose: np.ndarray,
        best_pose: np.ndarray,
        collided: bool,
        localized: bool,
        events: list[Event],
    ) -> tuple[float, float, bool | None]:
        """(v, omega, None) while running; (0, 0, True) when done, (0, 0, False) failed."""
        while True:
            if run.progress is not None:
                velocity, failure = self._advance(
                    run.progress, run, now, pose, collided, localized, best_pose
                )
                if failure:
                    events.append(self._step_event(run, "step_failed", failure))
                    events.append(self.event("script_failed", run.script.id, message=failure))
                    return 0.0, 0.0, False
                if velocity is not None:
                    return velocity[0], velocity[1], None
                run.progress = None
            if run.segments:
                segment = run.segments.popleft()
                run.progress = Progress(segment, pose.copy(), now, last_heading=float(pose[2]))
                if segment.measure == "capture":
                    step = run.step
                    camera = step.camera or self.config.camera.name
                    key = capture_key(run.script.id, step.index)
                    self.captured.pop(key, None)
                    request = CaptureRequest(key, run.script.id, step.index, step.line, camera)
                    self.capture_requests.append(request)
                continue
            if run.index >= 0 and not run.failed_current:
                events.append(self._step_event(run, "step_done"))
            run.index += 1
            if run.index >= len(run.script.steps):
                skipped = f" ({run.unsupported} step(s) not supported)" if run.unsupported else ""
                events.append(self.event("script_done", run.script.id, message="done" + skipped))
                return 0.0, 0.0, True
            events.append(self._step_event(run, "step_started"))
            problem = self._plan(run, best_pose)
            run.failed_current = bool(problem)
            if problem:
                events.append(self._step_event(run, "step_failed", problem))
                events.append(self.event("script_failed", run.script.id, message=problem))
                return 0.0, 0.0, False

    def _plan(self, run: ScriptRun, pose: np.ndarray) -> str:
        """Segments of the current step from the best `pose`; a refusal's reason, or ""."""
        step, heading = run.step, float(pose[2])
        op, args = step.op, step.args
        if op == "forward":
            run.segments.append(Segment("distance", args[0]))
        elif op == "back":
            run.segments.append(Segment("distance", -args[0]))
        elif op == "turn":
            run.segments.append(Segment("turn", math.radians(args[0])))
        elif op == "face":
            run.segments.append(Segment("turn", wrap_angle(math.radians(args[0]) - heading)))
        elif op == "goto":
            dx, dy = args[0] - float(pose[0]), args[1] - float(pose[1])
            run.segments.append(Segment("turn", wrap_angle(math.atan2(dy, dx) - heading)))
            run.segments.append(Segment("approach", math.hypot(dx, dy), (args[0], args[1])))
        elif op == "wait":
            run.segments.append(Segment("time", args[0]))
        elif op == "capture":
            run.segments.append(Segment("capture"))
        elif op == "scan":
            run.segments.append(Segment("scan"))
        elif op == "speed":
            if args[0] > self.config.max_speed_mps:
                limit = self.config.max_speed_mps
                return f"speed {args[0]:g} m/s is above this rover's limit {limit:g} m/s"
            run.speed = self.speed = args[0]
        return ""

    def _advance(
        self,
        progress: Progress,
        run: ScriptRun,
        now: float,
        pose: np.ndarray,
        collided: bool,
        localized: bool,
        best_pose: np.ndarray | None = None,
    ) -> tuple[tuple[float, float] | None, str]:
        """(velocity, "") while moving, (None, "") when done, (None, reason) on failure."""
        segment, dt = progress.segment, 1.0 / self.config.odom_hz
        progress.turned += wrap_angle(float(pose[2]) - progress.last_heading)
        progress.last_heading = float(pose[2])
        elapsed = now - progress.started
        rate = math.radians(self.config.turn_rate_dps)
        if segment.measure == "time":
            return (None if elapsed >= segment.amount else (0.0, 0.0)), ""
        if segment.measure == "capture":
            key = capture_key(run.script.id, run.step.index)
            if key in self.captured:
                problem = self.captured.pop(key)
                return None, (f"capture failed: {problem}" if problem else "")
            if elapsed > CAPTURE_TIMEOUT_S:
                return None, "capture failed: no picture within 10 s"
            return (0.0, 0.0), ""
        if segment.measure == "scan":
            if localized and elapsed > 0:
                return None, ""
            if abs(progress.turned) >= SCAN_TURN_RAD:
                return None, "not localized after a full turn"
            return (0.0, rate / 2.0), ""
        if segment.measure == "approach":
            return self._approach(
                segment, run, elapsed, best_pose if best_pose is not None else pose, collided
            )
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

    def _approach(
        self, segment: Segment, run: ScriptRun, elapsed: float, pose: np.ndarray, collided: bool
    ) -> tuple[tuple[float, float] | None, str]:
        """Towards `segment.target`, steering on the best pose: a goto ends where the rover
        believes the point is, not where dead reckoning alone would put it."""
        dx, dy = segment.target[0] - float(pose[0]), segment.target[1] - float(pose[1])
        distance = math.hypot(dx, dy)
        if distance <= GOTO_TOLERANCE_M:
            return None, ""
        if collided:
            return None, "blocked: the rover hit an obstacle"
        if elapsed > 2.0 * segment.amount / run.speed + 5.0:
            return None, "timed out before reaching the point"
        error = wrap_angle(math.atan2(dy, dx) - float(pose[2]))
        rate = math.radians(self.config.turn_rate_dps)
        omega = max(-rate, min(rate, GOTO_STEER_GAIN * error))
        dt = 1.0 / self.config.odom_hz
        v = min(run.speed, distance / dt) * max(0.0, math.cos(error)) ** 2
        return (v, omega), ""
