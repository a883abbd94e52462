"""`sim`: `localization`'s differential-drive body in the yard, with noisy encoders.

The body keeps the true pose (for the simulated camera and `/sim/ground_truth`); the daemon
only ever sees the encoder readings, exactly as from real wheels.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from localization.odometry import wheel_speeds_for
from localization.sim import BodyParams, DiffDriveBody
from rover_agent.backends.base import (
    BATTERY_EMPTY_V,
    BATTERY_FULL_V,
    BackendContext,
    BackendError,
    DriveReading,
)

# a simulated battery: full at start, empty after 100 m driven
BATTERY_SHARE_PER_M = 0.01


class SimBackend:
    name = "sim"

    def __init__(self, context: BackendContext, params: BodyParams | None = None) -> None:
        config = context.config
        self.params = params or BodyParams()
        self.geometry = self.params.geometry
        self.yard = context.yard
        if config.start is None:
            self.body = DiffDriveBody.at_start(context.yard, self.params, seed=config.seed)
        else:
            x, y, heading_deg = config.start
            pose = np.array([x, y, math.radians(heading_deg)])
            self.body = DiffDriveBody(context.yard, self.params, pose, seed=config.seed)
        self.driven_m = 0.0

    async def start(self) -> None:
        return None

    async def drive(self, v: float, omega: float, dt: float) -> DriveReading:
        left, right = wheel_speeds_for(v, omega, self.geometry)
        before = self.body.pose[:2].copy()
        step = self.body.step(left, right, dt)
        self.driven_m += float(np.hypot(*(self.body.pose[:2] - before)))
        return DriveReading(
            odometry=step.odometry, collided=step.collided, battery_voltage=self.battery_voltage
        )

    @property
    def battery_voltage(self) -> float:
        used = min(1.0, self.driven_m * BATTERY_SHARE_PER_M)
        return BATTERY_FULL_V - used * (BATTERY_FULL_V - BATTERY_EMPTY_V)

    async def stop_motors(self) -> None:
        return None  # the body stops when it is driven at zero; nothing keeps it rolling

    async def close(self) -> None:
        return None

    def true_pose(self) -> np.ndarray | None:
        return self.body.pose.copy()

    def to_dict(self) -> dict[str, Any] | None:
        return {"body": self.body.to_dict(), "driven_m": self.driven_m}

    def load_dict(self, data: dict[str, Any]) -> None:
        self.body = DiffDriveBody.from_dict(self.yard, data["body"], "state: backend.body")
        self.driven_m = float(data.get("driven_m", 0.0))


def make_sim(arg: str, context: BackendContext) -> SimBackend:
    if arg:
        raise BackendError(f"backend 'sim' takes no argument, got 'sim:{arg}'")
    return SimBackend(context)
