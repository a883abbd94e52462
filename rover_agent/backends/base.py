"""What the daemon needs of a drive backend: velocities in, what the wheels did out.

A backend is chosen by name (`sim`, `none`, `serial:PORT`) from the registry in
`rover_agent.backends`; the daemon's own logic is the same whichever it is.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal, Protocol

import numpy as np

from localization.odometry import WheelGeometry, WheelOdometry

if TYPE_CHECKING:
    from localization.yard import Yard
    from rover_agent.config import RoverConfig

Health = Literal["ok", "warning", "error"]
# the rover's battery: two lithium-ion cells, full to empty
BATTERY_FULL_V, BATTERY_EMPTY_V = 8.4, 6.6


class BackendError(Exception):
    """A backend that cannot start or go on (a port that will not open, a wrong firmware)."""


@dataclass(frozen=True)
class DriveReading:
    """What the wheels and sensors did over one control period.

    odometry: wheel angle increments [rad] over dt from the encoders (None: no wheels);
    collided: the body hit something (sim) or a sensor stopped it (serial).
    """

    odometry: WheelOdometry | None
    collided: bool = False
    battery_voltage: float | None = None
    range_m: float | None = None
    health: Health = "ok"
    health_message: str = ""


class DriveBackend(Protocol):
    name: str
    geometry: WheelGeometry

    async def start(self) -> None:
        """Open ports and shake hands; raise BackendError with a clear message."""

    async def drive(self, v: float, omega: float, dt: float) -> DriveReading:
        """Command (v [m/s], omega [rad/s]) for the next dt [s]; what happened since the
        last call. Called once per control period."""

    async def stop_motors(self) -> None:
        """Zero the motors at once (shutdown, emergency stop)."""

    async def close(self) -> None: ...

    def true_pose(self) -> np.ndarray | None:
        """The simulator's true pose (3,) [m, m, rad]; None on anything but a simulator."""

    def to_dict(self) -> dict[str, Any] | None:
        """State to save with the daemon's (a simulated body's pose), or None."""

    def load_dict(self, data: dict[str, Any]) -> None:
        """Restore what `to_dict` saved."""


@dataclass(frozen=True)
class BackendContext:
    """What a backend may need to build itself: the yard and the rover's configuration."""

    yard: Yard
    config: RoverConfig


BackendFactory = Callable[[str, BackendContext], DriveBackend]
