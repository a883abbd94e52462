"""`serial:PORT`: the Arduino firmware of rover_agent/firmware over USB serial.

Each control period `drive` turns (v, omega) into a signed PWM per wheel (feed-forward from
the wheel speed at full PWM, `serial.max_wheel_rad_s` in rover.json) and returns what the
encoders counted since the last call, from the firmware's reports, as wheel angles for the
localizer. Trouble shows in the reading's health: the cable pulled (error, reconnecting; the
firmware stopped the motors within its 500 ms watchdog), a firmware reset or corrupted lines
(warning, for NOTICE_S), a wrong firmware (error, naming the versions that fit).
"""

from __future__ import annotations

import logging
import math
import time
from typing import Any

import numpy as np

from localization.odometry import WheelGeometry, WheelOdometry, wheel_speeds_for
from rover_agent.backends.base import BackendContext, BackendError, DriveReading, Health
from rover_agent.backends.serial_link import LinkError, SerialLink
from rover_agent.backends.serial_protocol import (
    Acked,
    Booted,
    Event,
    FirmwareRefusedLine,
    LineRefused,
    LinesLost,
    Report,
    ResetDetected,
    State,
    WatchdogStopped,
    tick_delta,
)
from rover_agent.config import SerialSettings

log = logging.getLogger(__name__)

NOTICE_S = 10.0  # how long a reset or corrupted lines keep the health at "warning"
BOOT_CAUSES = {1: "power on", 2: "reset button or USB", 4: "brown-out", 8: "its watchdog"}


def pwm_for(wheel_rad_s: float, max_wheel_rad_s: float) -> int:
    """Signed PWM -255..255 for a wheel speed [rad/s], saturating at full power."""
    duty = round(255.0 * wheel_rad_s / max_wheel_rad_s)
    return max(-255, min(255, duty))


class SerialBackend:
    name = "serial"

    def __init__(self, port: str, settings: SerialSettings, clock: Any = time.monotonic) -> None:
        self.settings, self.clock = settings, clock
        self.geometry = WheelGeometry(settings.wheel_radius_m, settings.half_track_m)
        self.link = SerialLink(
            port, settings.baud, self._on_event, self._on_state,
            handshake_timeout_s=settings.handshake_timeout_s,
        )  # fmt: skip
        self.rad_per_tick = 2.0 * math.pi / settings.encoder_ticks_per_rev
        self.latest: Report | None = None
        self._last_used: Report | None = None
        self._ticks = [0, 0]  # counted since the last drive(), from reports
        self._ms = 0  # firmware milliseconds those ticks span
        self._state_message = ""
        self._notice, self._notice_until = "", 0.0
        self.stops_by_watchdog = 0
        self.watchdog_silent_ms: int | None = None  # the last stop's, by the firmware's clock

    async def start(self) -> None:
        try:
            await self.link.open()
        except LinkError as error:
            await self.link.close()
            raise BackendError(str(error)) from None

    def _on_state(self, state: str, message: str) -> None:
        log.warning("%s", message) if state != "connected" else log.info("%s", message)
        self._state_message = "" if state == "connected" else message
        if state == "connected":
            self._last_used = None  # counters may have restarted with the board
            self.link.send(self.link.protocol.report_rate(self.settings.report_hz))

    def _warn(self, message: str) -> None:
        log.warning("%s", message)
        self._notice, self._notice_until = message, self.clock() + NOTICE_S

    def _on_event(self, event: Event) -> None:
        if isinstance(event, Report):
            self._take_report(event)
        elif isinstance(event, Booted) and event.was_ready:
            cause = BOOT_CAUSES.get(event.cause, f"cause {event.cause}")
            self._warn(f"the firmware restarted ({cause}); shaking hands again")
        elif isinstance(event, ResetDetected):
            self._warn(f"the firmware restarted ({event.reason}); shaking hands again")
        elif isinstance(event, WatchdogStopped):
            self.stops_by_watchdog += 1
            self.watchdog_silent_ms = event.silent_ms
            self._warn(f"the firmware's watchdog stopped the motors ({event.silent_ms} ms silent)")
        elif isinstance(event, LineRefused | FirmwareRefusedLine | LinesLost):
            counts = self.link.protocol.counts
            refused = sum(n for key, n in counts.items() if "refused_" in key)
            self._warn(
                f"serial line trouble: {refused} corrupted line(s) refused, "
                f"{counts['lines_lost']} lost, so far"
            )

    def _take_report(self, report: Report) -> None:
        previous, self.latest = self._last_used, report
        self._last_used = report
        if previous is None:
            return
        self._ticks[0] += tick_delta(previous.left_ticks, report.left_ticks)
        self._ticks[1] += tick_delta(previous.right_ticks, report.right_ticks)
        self._ms += (report.ms - previous.ms) % 2**32

    async def drive(self, v: float, omega: float, dt: float) -> DriveReading:
        left, right = wheel_speeds_for(v, omega, self.geometry)
        top = self.settings.max_wheel_rad_s
        self.link.send(self.link.protocol.motors(pwm_for(left, top), pwm_for(right, top)))
        return self._reading(dt)

    def _reading(self, dt: float) -> DriveReading:
        # over the firmware's own clock; no report since the last call is no motion in no time
        odometry = WheelOdometry(
            self._ms / 1000.0, self._ticks[0] * self.rad_per_tick,
            self._ticks[1] * self.rad_per_tick,
        )  # fmt: skip
        self._ticks, self._ms = [0, 0], 0
        health: Health = "ok"
        message = ""
        if self.link.protocol.state is State.INCOMPATIBLE or self._state_message:
            health, message = "error", self._state_message
        elif self.clock() < self._notice_until:
            health, message = "warning", self._notice
        report = self.latest if self.link.connected else None
        return DriveReading(
            odometry=odometry,
            collided=bool(report and report.obstacle_stopped),
            battery_voltage=report.battery_mv / 1000.0 if report else None,
            range_m=report.range_mm / 1000.0 if report and report.range_mm else None,
            health=health,
            health_message=message,
        )

    async def set_gripper(self, degrees: int) -> None:
        """Turn the gripper servo to `degrees` (0..180); BackendError when it is not done."""
        try:
            answer = await self.link.request(self.link.protocol.gripper(degrees))
        except (LinkError, ValueError) as error:
            raise BackendError(f"gripper: {error}") from None
        if not isinstance(answer, Acked):
            raise BackendError(f"gripper: the firmware refused {degrees} degrees ({answer})")

    async def stop_motors(self) -> None:
        self.link.send(self.link.protocol.stop())

    async def close(self) -> None:
        if self.link.connected:
            self.link.send(self.link.protocol.stop())
        await self.link.close()

    def true_pose(self) -> np.ndarray | None:
        return None

    def to_dict(self) -> dict[str, Any] | None:
        return None

    def load_dict(self, data: dict[str, Any]) -> None:
        return None


def make_serial(arg: str, context: BackendContext) -> SerialBackend:
    if not arg:
        raise BackendError("backend 'serial' needs a port: serial:/dev/ttyACM0")
    return SerialBackend(arg, context.config.serial)
