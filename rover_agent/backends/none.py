"""`none`: no wheels at all, as on a fixed yard camera; every drive command is a no-op."""

from __future__ import annotations

from typing import Any

import numpy as np

from localization.odometry import WheelGeometry
from rover_agent.backends.base import BackendContext, BackendError, DriveReading


class NoBackend:
    name = "none"

    def __init__(self) -> None:
        self.geometry = WheelGeometry()

    async def start(self) -> None:
        return None

    async def drive(self, v: float, omega: float, dt: float) -> DriveReading:
        return DriveReading(odometry=None)

    async def stop_motors(self) -> None:
        return None

    async def close(self) -> None:
        return None

    def true_pose(self) -> np.ndarray | None:
        return None

    def to_dict(self) -> dict[str, Any] | None:
        return None

    def load_dict(self, data: dict[str, Any]) -> None:
        return None


def make_none(arg: str, context: BackendContext) -> NoBackend:
    if arg:
        raise BackendError(f"backend 'none' takes no argument, got 'none:{arg}'")
    return NoBackend()
