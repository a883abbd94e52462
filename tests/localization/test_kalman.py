"""Kalman filter: motion equations, Jacobians, wrap, gating, kidnap recovery, validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from localization.kalman import (
    FilterParams,
    PoseFilter,
    motion_jacobians,
    motion_model,
    update,
)
from localization.odometry import WheelGeometry, body_motion, wheel_speeds_for

GEOMETRY = WheelGeometry(wheel_radius=0.05, half_track=0.1)


def _numerical(fn, at: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    columns = []
    for i in range(len(at)):
        step = np.zeros(len(at))
        step[i] = eps
        columns.append((fn(at + step) - fn(at - step)) / (2 * eps))
    return np.column_stack(columns)


def test_straight_drive_moves_along_the_heading():
    x = np.array([1.0, 2.0, math.radians(30)])
    u = np.array(wheel_speeds_for(0.5, 0.0, GEOMETRY))
    moved = motion_model(x, u, 2.0, GEOMETRY)
    assert np.allclose(moved, [1.0 + math.cos(x[2]), 2.0 + math.sin(x[2]), x[2]])


def test_turn_rate_uses_the_half_track():
    # right wheel faster turns left: omega = r (w_r - w_l) / (2 d)
    moved = motion_model(np.zeros(3), np.array([-2.0, 2.0]), 0.5, GEOMETRY)
    assert moved[:2] == pytest.approx([0.0, 0.0])
    assert moved[2] == pytest.approx(0.05 * 4.0 / (2 * 0.1) * 0.5)
    distance, turn = body_motion(-1.0, 1.0, GEOMETRY)
    assert (distance, turn) == pytest.approx((0.0, 0.05 * 2.0 / (2 * 0.1)))


def test_heading_wraps():
    moved = motion_model(np.array([0.0, 0.0, 3.1]), np.array([-4.0, 4.0]), 0.5, GEOMETRY)
    assert -math.pi <= moved[2] < math.pi
    assert moved[2] == pytest.approx(3.1 + 1.0 - 2 * math.pi)


def test_analytic_jacobians_match_numerical_ones():
    rng = np.random.default_rng(0)
    for _ in range(10):
        x = np.array([*rng.uniform(-5, 5, 2), rng.uniform(-3, 3)])
        u = rng.uniform(-8, 8, 2)
        f, g = motion_jacobians(x, u, 0.1, GEOMETRY)
        f_num = _numerical(lambda s, u=u: motion_model(s, u, 0.1, GEOMETRY), x)
        g_num = _numerical(lambda w, x=x: motion_model(x, w, 0.1, GEOMETRY), u)
        assert np.allclose(f, f_num, atol=1e-6)
        assert np.allclose(g, g_num, atol=1e-6)


def test_update_wraps_the_heading_innovation():
    x, p = np.array([0.0, 0.0, 3.1]), np.eye(3) * 0.1
    z = np.array([0.0, 0.0, -3.1])  # 0.083 rad away across the wrap, not 6.2
    new, _, nis = update(x, p, z, np.eye(3) * 0.1)
    assert nis < 1.0
    assert abs(abs(new[2]) - math.pi) < 0.05


def test_covariance_grows_without_landmarks_and_validation_says_scan():
    pose_filter = PoseFilter(FilterParams())
    pose_filter.x, pose_filter.p = np.zeros(3), np.diag([1e-4, 1e-4, 1e-4])
    assert pose_filter.validation() == "localized"
    before = np.trace(pose_filter.p)
    for _ in range(400):
        pose_filter.predict(8.0, 8.5, 0.1)
    assert np.trace(pose_filter.p) > before
    assert pose_filter.validation() == "scan"


def test_a_far_measurement_is_rejected_when_localized():
    pose_filter = PoseFilter(FilterParams())
    pose_filter.x, pose_filter.p = np.array([1.0, 1.0, 0.0]), np.diag([1e-3, 1e-3, 1e-3])
    assert not pose_filter.correct(np.array([4.0, 5.0, 1.0]), np.eye(3) * 1e-3)
    assert np.allclose(pose_filter.x, [1.0, 1.0, 0.0])


def test_a_kidnapped_rover_recovers_after_consistent_measurements():
    params = FilterParams(reset_after=4)
    pose_filter = PoseFilter(params)
    pose_filter.x, pose_filter.p = np.array([1.0, 1.0, 0.0]), np.diag([1e-3, 1e-3, 1e-3])
    elsewhere = np.array([4.0, 5.0, 1.0])
    results = [pose_filter.correct(elsewhere, np.eye(3) * 1e-3) for _ in range(4)]
    assert results == [False, False, False, True]
    assert np.allclose(pose_filter.x, elsewhere)


def test_inconsistent_outliers_do_not_reset_the_filter():
    pose_filter = PoseFilter(FilterParams(reset_after=3))
    pose_filter.x, pose_filter.p = np.array([1.0, 1.0, 0.0]), np.diag([1e-3, 1e-3, 1e-3])
    for z in ([4.0, 5.0, 1.0], [0.0, 6.0, -2.0], [5.0, 1.0, 2.0], [2.0, 7.0, 0.5]):
        assert not pose_filter.correct(np.array(z), np.eye(3) * 1e-3)
    assert np.allclose(pose_filter.x, [1.0, 1.0, 0.0])
