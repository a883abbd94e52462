"""The simulator: motion, collisions, odometry, rendering."""

from __future__ import annotations

import dataclasses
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


def test_the_encoder_rate_does_not_change_the_drive(mini):
    """Same seed, same commands: 10, 30 and 50 Hz readings describe one and the same drive."""
    commands = [(8.0, 8.0)] * 10 + [(4.0, 9.0)] * 10 + [(-3.0, 3.0)] * 5
    bodies = {
        hz: DiffDriveBody(mini, BodyParams(), np.array([1.0, 1.0, 0.0]), seed=4)
        for hz in (10, 30, 50)
    }
    counted = {hz: np.zeros(2) for hz in bodies}
    for left, right in commands:  # a command per 0.1 s, as the camera's frames
        for hz, body in bodies.items():
            for _ in range(hz // 10):
                reading = body.step(left, right, 1.0 / hz).odometry
                counted[hz] += [reading.left, reading.right]
        for hz in (30, 50):
            assert bodies[hz].pose == pytest.approx(bodies[10].pose, abs=1e-9)
            # the ticks counted so far differ by at most the one in flight
            tick = 2.0 * math.pi / BodyParams().ticks_per_turn
            assert np.abs(counted[hz] - counted[10]).max() <= tick + 1e-9
    assert bodies[10].pose[0] != pytest.approx(1.0 + 10 * 8.0 * 0.05 * 0.1, abs=1e-4)  # slipped


def test_the_slip_holds_for_its_interval_whatever_the_step(mini):
    # a 0.1 s interval read as 0.07 + 0.03 s: the second step continues the first's slip, the
    # third (a new interval) draws anew, exactly as one 0.1 s step and another would
    split = DiffDriveBody(mini, BodyParams(), np.array([1.0, 1.0, 0.0]), seed=9)
    whole = DiffDriveBody(mini, BodyParams(), np.array([1.0, 1.0, 0.0]), seed=9)
    for dt in (0.07, 0.03, 0.1):
        split.step(8.0, 7.0, dt)
    for _ in range(2):
        whole.step(8.0, 7.0, 0.1)
    assert split.pose == pytest.approx(whole.pose, abs=1e-12)
    with pytest.raises(ValueError, match="slip_interval"):
        BodyParams(slip_interval=0.0)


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


def test_the_realistic_camera_is_not_the_model_and_its_draw_is_seeded(mini):
    model = CameraModel()
    realistic = RenderParams(realistic=True)
    one = CameraRenderer(mini, model, realistic, seed=5)
    again = CameraRenderer(mini, model, realistic, seed=5)
    true = one.true_camera
    assert true == again.true_camera
    # off by a degree and a centimetre, the lens and the intrinsics a little off too
    assert abs(true.yaw_deg - model.yaw_deg) == pytest.approx(1.0)
    assert math.hypot(true.x - model.x, true.y - model.y) == pytest.approx(0.01)
    assert true.k1 != model.k1 and true.focal_px != model.focal_px
    assert CameraRenderer(mini, model, RenderParams(), seed=5).true_camera == model
    pose = np.array([1.0, 1.0, 0.3])
    assert np.array_equal(one.render(pose), again.render(pose))


@pytest.mark.slow
def test_the_light_drifts_over_time_in_the_realistic_render(mini):
    renderer = CameraRenderer(mini, CameraModel(), RenderParams(realistic=True), seed=6)
    pose = np.array([1.0, 1.0, 0.0])
    first = renderer.render(pose).astype(float)
    for _ in range(200):  # 20 s later
        renderer.render(pose)
    later = renderer.render(pose).astype(float)
    assert abs(first.mean() - later.mean()) > 1.0


def test_turning_blurs_the_realistic_render(mini):
    params = RenderParams(realistic=True, noise_std=0.0)
    still = CameraRenderer(mini, CameraModel(), params, seed=7)
    turning = CameraRenderer(mini, CameraModel(), params, seed=7)
    pose = np.array([1.0, 1.0, 0.3])
    still.render(pose)
    turning.render(pose - np.array([0.0, 0.0, 0.15]))
    sharp, smeared = still.render(pose), turning.render(pose)

    def edges(image: np.ndarray) -> float:
        return float(np.abs(np.diff(image.astype(float), axis=1)).mean())

    assert edges(smeared) < 0.8 * edges(sharp)


def test_a_wall_hides_the_landmarks_behind_it(mini):
    pose = np.array([1.0, 1.5, 0.0])  # looking east along y = 1.5 at red-1 (5.75, 1.5)
    wall = ((3.0, 0.2), (3.0, 3.6))
    walled = dataclasses.replace(mini, walls=(*mini.walls, wall))
    params = RenderParams(noise_std=0.0)
    open_view = CameraRenderer(mini, CameraModel(), params, seed=8).render(pose)
    hidden = CameraRenderer(walled, CameraModel(), params, seed=8).render(pose)

    def coloured(image: np.ndarray) -> int:
        return int(((image.max(axis=2).astype(int) - image.min(axis=2)) > 80).sum())

    assert coloured(open_view) > 20 and coloured(hidden) == 0


def test_slip_per_metre_does_not_depend_on_the_encoder_rate(mini):
    spreads = []
    for dt in (0.1, 0.02):
        ends = []
        for seed in range(40):
            body = DiffDriveBody(mini, BodyParams(), np.array([1.0, 4.0, 0.0]), seed)
            for _ in range(round(2.0 / dt)):
                body.step(6.0, 6.0, dt)
            ends.append(body.pose[0])
        spreads.append(float(np.std(ends)))
    assert spreads[1] == pytest.approx(spreads[0], rel=0.35)
