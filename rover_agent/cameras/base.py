"""What the daemon needs of a camera: a BGR picture on demand and the model to read it by.

A camera is chosen by name (`sim`, `v4l2:N`, `picamera2`) from the registry in
`rover_agent.cameras`. `grab()` may block (a USB camera waits for its next frame), so the
daemon calls it in a worker thread; it raises CameraError when there is no picture, and the
daemon reports that in its status and goes on driving.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

from localization.camera import CameraModel

if TYPE_CHECKING:
    from localization.yard import Yard
    from rover_agent.backends.base import DriveBackend
    from rover_agent.config import RoverConfig


class CameraError(Exception):
    """No picture: a camera that will not open, was unplugged, or failed to render."""


class Camera(Protocol):
    name: str  # the part of /camera/NAME/image/compressed
    model: CameraModel  # intrinsics and mounting, for the localizer
    fixed_pose: np.ndarray | None  # (3,) world pose of a fixed yard camera; None on a rover
    taken: float  # wall clock [s] when the last picture grab() returned was taken

    def trigger(self) -> None:
        """Called on the daemon's loop at the instant the next picture is due, with the
        odometry read so far (a camera that streams on its own may ignore it)."""

    def grab(self) -> np.ndarray:
        """A BGR picture (H, W, 3) uint8, and `taken` set; CameraError when there is none."""

    def close(self) -> None: ...


@dataclass(frozen=True)
class CameraContext:
    """What a camera may need: the yard, the configuration, the backend (a simulated camera
    renders from the simulated body's true pose)."""

    yard: Yard
    config: RoverConfig
    backend: DriveBackend


CameraFactory = Callable[[str, CameraContext], Camera]
