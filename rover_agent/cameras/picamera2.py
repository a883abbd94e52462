"""`picamera2`: the Raspberry Pi camera module through libcamera's Picamera2 library.

Picamera2 ships with Raspberry Pi OS (`sudo apt install python3-picamera2`; make the
daemon's virtualenv with --system-site-packages to see it). Where it is missing the camera
refuses to start with a message that says so.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from localization.camera import CameraModel
from rover_agent.cameras.base import CameraContext, CameraError
from rover_agent.cameras.v4l2 import taken_at


class Picamera2Camera:
    fixed_pose: np.ndarray | None = None
    taken = 0.0

    def __init__(self, name: str, model: CameraModel, fps: float, camera: Any = None) -> None:
        self.name, self.model = name, model
        if camera is None:
            try:
                from picamera2 import Picamera2
            except ImportError:
                raise CameraError(
                    "camera picamera2: the picamera2 library is not installed (on Raspberry "
                    "Pi OS: sudo apt install python3-picamera2, and a virtualenv made with "
                    "--system-site-packages)"
                ) from None
            try:
                camera = Picamera2()
                config = camera.create_video_configuration(
                    main={"size": (model.width, model.height), "format": "RGB888"},
                    controls={"FrameRate": fps},
                )
                camera.configure(config)
                camera.start()
            except Exception as error:  # libcamera raises many kinds: no camera, busy
                raise CameraError(f"camera picamera2: cannot start it ({error})") from error
        self._camera = camera

    def trigger(self) -> None:
        return None  # libcamera streams at the configured rate; grab() takes the next frame

    def grab(self) -> np.ndarray:
        try:
            request = self._camera.capture_request()
            try:
                # "RGB888" is libcamera's name for B, G, R bytes in memory: OpenCV's order
                frame = request.make_array("main")
                stamp_ns = request.get_metadata().get("SensorTimestamp")
            finally:
                request.release()
        except Exception as error:
            raise CameraError(f"camera picamera2: no picture ({error})") from error
        # libcamera stamps the sensor's exposure on CLOCK_MONOTONIC [ns]
        self.taken = taken_at(stamp_ns / 1e9) if stamp_ns else time.time()
        frame = np.asarray(frame)
        if frame.ndim != 3 or frame.shape[2] < 3:
            raise CameraError(f"camera picamera2: unexpected picture shape {frame.shape}")
        return np.ascontiguousarray(frame[:, :, :3], dtype=np.uint8)

    def close(self) -> None:
        self._camera.stop()
        self._camera.close()


def make_picamera2_camera(arg: str, context: CameraContext) -> Picamera2Camera:
    if arg:
        raise CameraError(f"camera 'picamera2' takes no argument, got 'picamera2:{arg}'")
    settings = context.config.camera
    return Picamera2Camera(settings.name, settings.model(), settings.fps)
