"""`v4l2:N`: a USB (or any V4L2) camera through OpenCV, e.g. /dev/video0 for `v4l2:0`.

The resolution and frame rate come from rover.json's "camera"; the driver may pick the
nearest it supports, so a picture of another size is resized to what the camera model (and
the localizer) expects. `grab` blocks until the next frame, in the daemon's worker thread.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from localization.camera import CameraModel
from rover_agent.cameras.base import CameraContext, CameraError


class V4l2Camera:
    fixed_pose: np.ndarray | None = None
    taken = 0.0

    def __init__(self, device: int | str, name: str, model: CameraModel, fps: float,
                 capture: Any = None) -> None:  # fmt: skip
        import cv2

        self.device, self.name, self.model = device, name, model
        self._cv2 = cv2
        self._capture = capture if capture is not None else cv2.VideoCapture(device, cv2.CAP_V4L2)
        if not self._capture.isOpened():
            raise CameraError(f"camera v4l2:{device}: cannot open it (is it plugged in?)")
        self._capture.set(cv2.CAP_PROP_FRAME_WIDTH, model.width)
        self._capture.set(cv2.CAP_PROP_FRAME_HEIGHT, model.height)
        self._capture.set(cv2.CAP_PROP_FPS, fps)
        self._capture.set(cv2.CAP_PROP_BUFFERSIZE, 1)  # the newest frame, not a stale one

    def trigger(self) -> None:
        return None  # the camera streams at its own rate; grab() takes the newest frame

    def grab(self) -> np.ndarray:
        ok, frame = self._capture.read()
        if not ok or frame is None:
            raise CameraError(f"camera v4l2:{self.device}: no picture (unplugged?)")
        self.taken = taken_at(self._capture.get(self._cv2.CAP_PROP_POS_MSEC) / 1000.0)
        return fit(frame, self.model, self._cv2)

    def close(self) -> None:
        self._capture.release()


def taken_at(stamp_s: float, now_wall: float | None = None, now_mono: float | None = None) -> float:
    """Wall-clock time of a frame from the driver's buffer stamp (V4L2: CLOCK_MONOTONIC [s]);
    the moment of reading where the stamp is missing or implausible (a file, a bad driver)."""
    wall = time.time() if now_wall is None else now_wall
    mono = time.monotonic() if now_mono is None else now_mono
    age = mono - stamp_s
    return wall - age if 0.0 <= age < 2.0 else wall


def fit(frame: np.ndarray, model: CameraModel, cv2: Any) -> np.ndarray:
    """A BGR uint8 picture of the model's size, whatever the driver gave."""
    if frame.ndim == 2:
        frame = cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR)
    if frame.shape[:2] != (model.height, model.width):
        frame = cv2.resize(frame, (model.width, model.height), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(frame, dtype=np.uint8)


def make_v4l2_camera(arg: str, context: CameraContext) -> V4l2Camera:
    if not arg:
        raise CameraError("camera 'v4l2' needs a device: v4l2:0 (or v4l2:/dev/video0)")
    device: int | str = int(arg) if arg.isdigit() else arg
    settings = context.config.camera
    return V4l2Camera(device, settings.name, settings.model(), settings.fps)
