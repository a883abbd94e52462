"""The Pi's cameras: `v4l2:N` through a real OpenCV capture (of a video file, as this machine
has no camera), and `picamera2`'s refusal where the library is missing."""

from __future__ import annotations

import importlib.util
import time

import cv2
import numpy as np
import pytest

from localization.camera import CameraModel
from rover_agent.cameras.base import CameraError
from rover_agent.cameras.picamera2 import Picamera2Camera
from rover_agent.cameras.v4l2 import V4l2Camera, taken_at


def test_v4l2_gives_bgr_pictures_of_the_configured_size(tmp_path):
    path = str(tmp_path / "clip.avi")
    writer = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*"MJPG"), 10, (320, 240))
    for _ in range(3):
        frame = np.zeros((240, 320, 3), np.uint8)
        frame[:, :, 2] = 200  # red, in BGR
        writer.write(frame)
    writer.release()
    model = CameraModel(width=640, height=480)
    camera = V4l2Camera(0, "front", model, 10, capture=cv2.VideoCapture(path))
    before = time.time()
    picture = camera.grab()
    assert before <= camera.taken <= time.time()  # a file has no driver stamp: when read
    assert picture.shape == (480, 640, 3) and picture.dtype == np.uint8
    assert picture[..., 2].mean() > 150 and picture[..., 0].mean() < 50
    camera.grab(), camera.grab()
    with pytest.raises(CameraError, match="no picture"):
        camera.grab()  # the clip is over, as if the camera were unplugged
    camera.close()


def test_v4l2_device_that_is_not_there_is_a_clear_error():
    with pytest.raises(CameraError, match=r"v4l2:/dev/video-none: cannot open it"):
        V4l2Camera("/dev/video-none", "front", CameraModel(), 10)


@pytest.mark.skipif(
    importlib.util.find_spec("picamera2") is not None, reason="picamera2 is installed here"
)
def test_picamera2_missing_says_how_to_install_it():
    with pytest.raises(CameraError, match="apt install python3-picamera2"):
        Picamera2Camera("front", CameraModel(), 10)


def test_a_driver_stamp_dates_the_frame_and_a_bad_one_is_ignored():
    assert taken_at(99.9, now_wall=1000.0, now_mono=100.0) == pytest.approx(999.9)
    assert taken_at(0.0, now_wall=1000.0, now_mono=100.0) == 1000.0  # no stamp
    assert taken_at(101.0, now_wall=1000.0, now_mono=100.0) == 1000.0  # from the future
