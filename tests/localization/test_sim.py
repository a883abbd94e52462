"""The simulator: motion, collisions, odometry, rendering."""

from __future__ import annotations

import math

import numpy as np
import pytest

from localization.camera import CameraModel
from localization.odometry import body_motion, wheel_speeds_for
from localization.sim import (
    BodyParams,
    CameraRenderer,
    DiffDriveBody,
    RenderParams,
    yard_camera_model,
)

EXACT = BodyParams(left_radius_scale=1.0, right_radius_scale=1.0, slip_std=0.0)


def test_wheel_speeds_drive_the_body_as_commanded(mini):
    body = DiffDriveBody(mini, EXACT, np.array([1.0, 1.0, 0.0]), seed=0)
    left, right = wheel_speeds_for(0.5, 0.0, EXACT.geometry)
    for _ in range(20):
        body.step(left, right, 0.1)
    assert body.pose == pytest.approx([2.0, 1.0, 0.0])
    left, right = wheel_speeds_for(0.0, math.pi / 2, EXACT.geometry)
    for _ in range(10):
        body.step(left, right, 0.1)
    assert body.pose == pytest.approx([2.0, 1.0, math.pi / 2])


def test_encoders_report_the_wheels_and_odometry_drifts_from_the_truth(mini):
    body = DiffDriveBody(mini, BodyParams(), np.array([1.0, 1.0, 0.0]), seed=1)
    travelled = 0.0
    for _ in range(50):
        step = body.step(8.0, 8.0, 0.1)
        travelled += body_motion(step.odometry.left, step.odometry.right, EXACT.geometry)[0]
        assert step.odometry.dt == 0.1
        assert step.odometry.speeds[0] == pytest.approx(8.0, abs=0.05)  # ticks
    assert travelled == pytest.approx(8.0 * 0.05 * 5.0, abs=0.01)
    assert body.pose[0] - 1.0 != pytest.approx(travelled, abs=1e-4)  # the ground slipped


def test_a_wall_stops_the_body_and_is_reported(mini):
    body = DiffDriveBody(mini, EXACT, np.array([5.5, 1.0, 0.0]), seed=2)
    hits = [body.step(10.0, 10.0, 0.1).collided for _ in range(30)]
    assert any(hits)
    assert body.pose[0] < mini.size[0] - EXACT.footprint_radius + 1e-9


def test_an_obstacle_stops_the_body(mini):
    desk = mini.obstacles[0]
    x0 = min(p[0] for p in desk.polygon)
    y_mid = sum(p[1] for p in desk.polygon) / len(desk.polygon)
    body = DiffDriveBody(mini, EXACT, np.array([x0 - 0.8, y_mid, 0.0]), seed=2)
    hits = [body.step(10.0, 10.0, 0.1).collided for _ in range(30)]
    assert any(hits) and body.pose[0] < x0


def test_the_renderer_gives_noisy_bgr_images_with_the_landmarks(mini):
    camera = CameraModel()
    renderer = CameraRenderer(mini, camera, RenderParams(), seed=3)
    pose = np.array([1.0, 1.0, 0.0])
    first, second = renderer.render(pose), renderer.render(pose)
    assert first.shape == (480, 640, 3) and first.dtype == np.uint8
    assert not np.array_equal(first, second)  # fresh noise each frame
    assert np.median(np.abs(first.astype(int) - second.astype(int))) < 20  # same scene
    hsv_saturation = first.max(axis=2).astype(int) - first.min(axis=2)
    assert (hsv_saturation > 80).sum() > 50  # coloured balls are in view


def test_a_fixed_yard_camera_renders(mini):
    model, pose = yard_camera_model(mini.cameras[0])
    image = CameraRenderer(mini, model, RenderParams(), seed=4).render(pose)
    assert image.shape == (model.height, model.width, 3)
