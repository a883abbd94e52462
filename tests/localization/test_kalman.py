"""Kalman filter: motion, Jacobians, wrap, per-landmark updates, gating, kidnap recovery."""

from __future__ import annotations

import math

import numpy as np
import pytest

from localization.geometry import wrap_angle
from localization.kalman import (
    STATE,
    TURN_BIAS,
    FilterParams,
    PoseFilter,
    landmark_model,
    predict,
    update,
)
from localization.odometry import (
    OdometryNoise,
    WheelGeometry,
    body_motion,
    integrate_pose,
    pose_jacobians,
)

GEOMETRY = WheelGeometry(wheel_radius=0.05, half_track=0.1)
CAMERA_XY = np.array([0.05, 0.0])


def _numerical(fn, at: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    columns = []
    for i in range(len(at)):
        step = np.zeros(len(at))
        step[i] = eps
        columns.append((fn(at + step) - fn(at - step)) / (2 * eps))
    return np.column_stack(columns)


def test_turn_rate_uses_the_half_track():
    # right wheel faster turns left: omega = r (w_r - w_l) / (2 d)
    distance, turn = body_motion(-1.0, 1.0, GEOMETRY)
    assert (distance, turn) == pytest.approx((0.0, 0.05 * 2.0 / (2 * 0.1)))


def test_heading_wraps():
    moved = integrate_pose(np.array([0.0, 0.0, 3.1]), 0.0, 1.0)
    assert -math.pi <= moved[2] < math.pi
    assert moved[2] == pytest.approx(3.1 + 1.0 - 2 * math.pi)


def test_analytic_motion_jacobians_match_numerical_ones():
    rng = np.random.default_rng(0)
    for _ in range(10):
        x = np.array([*rng.uniform(-5, 5, 2), rng.uniform(-3, 3)])
        u = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.4, 0.4)])
        f, g = pose_jacobians(x, u[0], u[1])
        f_num = _numerical(lambda s, u=u: integrate_pose(s, u[0], u[1]), x)
        g_num = _numerical(lambda w, x=x: integrate_pose(x, w[0], w[1]), u)
        assert np.allclose(f, f_num, atol=1e-6)
        assert np.allclose(g, g_num, atol=1e-6)


def test_analytic_landmark_jacobian_matches_the_numerical_one():
    rng = np.random.default_rng(1)
    for _ in range(10):
        s = np.array(
            [
                *rng.uniform(-5, 5, 2),
                rng.uniform(-3, 3),
                *rng.normal(0, 0.02, 4),
                rng.normal(),
                rng.normal(0, 0.02),
                rng.normal(0, 0.01),  # the lens's k1 error
            ]
        )
        landmark = rng.uniform(-5, 5, 2)
        lens = (float(rng.normal(0, 0.3)), float(rng.normal(0, 0.2)))  # as at the image's side
        for size_px in (0.0, rng.uniform(3, 40)):
            _, jac = landmark_model(s, landmark, CAMERA_XY, size_px, None, lens)
            numerical = _numerical(
                lambda v, m=landmark, r=size_px, g=lens: landmark_model(
                    v, m, CAMERA_XY, r, None, g
                )[0],
                s,
            )
            assert np.allclose(jac, numerical, atol=1e-6)


def test_landmark_model_without_mount_error_is_the_rover_frame_point():
    s = np.zeros(STATE)
    s[:3] = [1.0, 2.0, math.radians(90)]
    h, _ = landmark_model(s, np.array([1.0, 5.0]), CAMERA_XY, 20.0)
    assert h == pytest.approx([3.0, 0.0])  # 3 m straight ahead


def test_range_errors_scale_the_distance_from_the_camera():
    s = np.zeros(STATE)
    s[6:8] = [0.01, 0.2]  # ranges 1 % long, and sizes 0.2 px short: 2 % more at 10 px
    h, _ = landmark_model(s, np.array([3.05, 0.0]), CAMERA_XY, 10.0)
    assert h == pytest.approx([0.05 + 3.0 * 1.03, 0.0])


def _driven(noise: OdometryNoise, steps: int, seconds: float) -> np.ndarray:
    """The pose covariance after 2 m and 0.5 rad in `steps` equal steps over `seconds`."""
    s, cov = np.zeros(STATE), np.diag([1e-6] * STATE)
    for _ in range(steps):
        s, cov = predict(s, cov, 2.0 / steps, 0.5 / steps, noise, dt=seconds / steps)
    return cov[:3, :3]


def test_process_noise_depends_on_the_path_not_on_the_encoder_rate():
    noise = OdometryNoise()
    assert np.allclose(_driven(noise, 10, 5.0), _driven(noise, 50, 5.0), rtol=0.03, atol=1e-7)


def test_the_ground_slips_over_fewer_metres_when_driven_slower():
    # the slip is held for a time: at the reference speed the figures per metre hold, at two
    # thirds of it the along-track variance per metre is two thirds (the calibration drive's
    # 0.0045 against 0.0055 m / sqrt(m), docs/localization.md)
    noise = OdometryNoise()
    fast = predict(np.zeros(STATE), np.zeros((STATE, STATE)), 0.06, 0.0, noise, dt=0.1)[1]
    slow = predict(np.zeros(STATE), np.zeros((STATE, STATE)), 0.04, 0.0, noise, dt=0.1)[1]
    assert fast[0, 0] == pytest.approx(noise.distance_noise**2 * 0.06)
    assert slow[0, 0] / 0.04 == pytest.approx(fast[0, 0] / 0.06 * 2.0 / 3.0)
    # a turn on the spot is noise per angle, whatever the speed
    spin = noise.covariance(0.0, 0.3, dt=0.1)
    assert spin[1, 1] == pytest.approx(noise.turn_noise**2 * 0.3)
    with pytest.raises(ValueError, match="reference_speed"):
        OdometryNoise(reference_speed=0.0)


def test_update_wraps_the_heading_innovation():
    pose_filter = PoseFilter(FilterParams())
    pose_filter.x, pose_filter.p = np.array([0.0, 0.0, 3.1]), np.eye(3) * 0.1
    assert pose_filter.pose_nis(np.array([0.0, 0.0, -3.1]), np.eye(3) * 0.1) < 1.0
    assert pose_filter.correct(np.array([0.0, 0.0, -3.1]), np.eye(3) * 0.1)
    assert abs(abs(pose_filter.x[2]) - math.pi) < 0.05


def test_one_landmark_corrects_the_pose_along_its_line_of_sight():
    pose_filter = PoseFilter(FilterParams())
    pose_filter.x, pose_filter.p = np.array([0.0, 0.0, 0.0]), np.diag([0.04, 0.04, 0.01])
    landmark = np.array([3.0, 0.0])
    # seen 2.8 m ahead: the rover is 0.2 m further along x than it thinks
    z, r = np.array([2.8, 0.0]), np.diag([1e-4, 1e-4])
    assert pose_filter.correct_landmark(z, r, landmark, np.zeros(2))
    assert pose_filter.x[0] == pytest.approx(0.2, abs=0.01)
    assert pose_filter.p[0, 0] < 0.01 < pose_filter.p[1, 1] + 0.03


def test_landmark_gate_uses_the_innovation_covariance():
    pose_filter = PoseFilter(FilterParams())
    pose_filter.x, pose_filter.p = np.zeros(3), np.diag([1e-6, 1e-6, 1e-8])
    landmark = np.array([3.0, 0.0])
    # 0.15 m off: far outside P alone (1 mm) but inside P + R with R of 10 cm
    z = np.array([2.85, 0.0])
    assert pose_filter.correct_landmark(z, np.diag([0.01, 0.01]), landmark, np.zeros(2))
    assert not pose_filter.correct_landmark(z, np.diag([1e-4, 1e-4]), landmark, np.zeros(2))


def test_joseph_update_keeps_the_covariance_symmetric_positive():
    rng = np.random.default_rng(2)
    s, cov = np.zeros(STATE), np.diag([0.1, 0.1, 0.05, 3e-4, 1e-4, 1e-4, 1e-4, 0.25, 6e-4, 1e-4])
    for _ in range(50):
        landmark = rng.uniform(-4, 4, 2)
        _, jac = landmark_model(s, landmark, CAMERA_XY)
        s, cov, _ = update(s, cov, rng.normal(0, 0.01, 2), jac, np.eye(2) * 1e-4)
    assert np.allclose(cov, cov.T)
    assert np.linalg.eigvalsh(cov).min() > 0


def test_the_calibration_bounds_how_sure_the_heading_gets():
    pose_filter = PoseFilter(FilterParams(mount_yaw_std_deg=1.0))
    pose_filter.x, pose_filter.p = np.zeros(3), np.diag([0.01, 0.01, 0.01])
    rng = np.random.default_rng(3)
    for _ in range(200):
        landmark = rng.uniform(-4, 4, 2)
        h, _ = landmark_model(pose_filter.state, landmark, CAMERA_XY)
        pose_filter.correct_landmark(h, np.eye(2) * 1e-4, landmark, CAMERA_XY)
    # a rover's yaw and its camera's yaw look alike to every bearing
    assert math.degrees(pose_filter.heading_std()) > 0.9


def test_a_range_error_every_sighting_shares_is_learned_not_averaged_away():
    # every range 2 % long: fused as independent noise the pose would settle, sure of itself,
    # where the long ranges put it; with the scale in the state the pose stays honest
    truth = np.zeros(STATE)
    truth[6] = 0.02
    rng = np.random.default_rng(4)
    pose_filter = PoseFilter(FilterParams(range_scale_std=0.02))
    pose_filter.x, pose_filter.p = np.zeros(3), np.diag([0.01, 0.01, 0.001])
    fused = 0
    for _ in range(300):
        landmark = rng.uniform(-6, 6, 2)
        size_px = float(rng.uniform(5, 40))
        seen, _ = landmark_model(truth, landmark, CAMERA_XY, size_px)
        z = seen + rng.normal(0, 0.01, 2)
        fused += pose_filter.correct_landmark(z, np.eye(2) * 1e-4, landmark, CAMERA_XY, size_px)
    assert fused > 290  # the gate passes all but the rare outlier of the noise
    assert pose_filter.state[6] == pytest.approx(0.02, abs=3 * math.sqrt(pose_filter.cov[6, 6]))
    error = pose_filter.x - truth[:3]
    assert error @ np.linalg.solve(pose_filter.p, error) < 11.34  # inside its 99 % bound


def test_covariance_grows_without_landmarks_and_validation_says_scan():
    pose_filter = PoseFilter(FilterParams())
    pose_filter.x, pose_filter.p = np.zeros(3), np.diag([1e-4, 1e-4, 1e-4])
    assert pose_filter.validation() == "localized"
    before = np.trace(pose_filter.p)
    for _ in range(400):
        pose_filter.predict(0.04, 0.002)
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


def test_the_filter_is_consistent_when_its_models_hold():
    # Monte Carlo: motion with the odometry noise the filter assumes, calibration errors (the
    # mount's, the ranges') drawn from their priors, sightings with the noise they claim: mean
    # NEES about 3 (3 dof)
    noise, params = OdometryNoise(), FilterParams()
    rng = np.random.default_rng(8)
    landmarks = rng.uniform(-4, 4, (6, 2))
    values = []
    for _ in range(30):
        pose_filter = PoseFilter(params, noise)
        pose_filter.x, pose_filter.p = np.zeros(3), np.diag([0.01, 0.01, 0.003])
        truth = np.zeros(STATE)
        truth[:3] = rng.multivariate_normal(np.zeros(3), pose_filter.p)
        truth[3:] = rng.normal(0, np.sqrt(np.diag(pose_filter.cov)[3:]))
        r = np.diag([0.02**2, 0.02**2])
        for step in range(120):
            distance, turn = 0.04, 0.03 * math.sin(step / 10)
            true_d, true_a = rng.multivariate_normal(
                [distance, turn], noise.covariance(distance, turn)
            )
            truth[:3] = integrate_pose(truth[:3], true_d, true_a)
            truth += rng.normal(0, np.sqrt(pose_filter.drift * distance))  # the range errors
            pose_filter.predict(distance, turn)
            if step % 3 == 0:
                landmark = landmarks[step % len(landmarks)]
                size_px = float(rng.uniform(5, 40))
                seen, _ = landmark_model(truth, landmark, CAMERA_XY, size_px)
                z = seen + rng.multivariate_normal(np.zeros(2), r)
                pose_filter.correct_landmark(z, r, landmark, CAMERA_XY, size_px)
            if step > 30:
                error = pose_filter.x - truth[:3]
                error[2] = (error[2] + math.pi) % (2 * math.pi) - math.pi
                values.append(float(error @ np.linalg.solve(pose_filter.p, error)))
    assert 2.4 < np.mean(values) < 3.6
    assert np.mean(np.array(values) <= 11.345) > 0.97


def test_a_first_fix_claims_no_more_than_its_ranges_support():
    # a map fit that moves 3 m per unit of range scale: its pose is uncertain by 3 m times the
    # scale's prior beside its own covariance, and the pose and the scale become correlated
    params = FilterParams(range_scale_std=0.01)
    pose_filter = PoseFilter(params)
    range_jac = np.array([[3.0, 0.1], [0.0, 0.0], [0.0, 0.0]])
    fit_cov = np.diag([1e-4, 1e-4, 1e-5])
    assert pose_filter.correct(np.array([2.0, 1.0, 0.3]), fit_cov, True, range_jac)
    assert pose_filter.x == pytest.approx([2.0, 1.0, 0.3])
    expected = 1e-4 + 9.0 * 0.01**2 + 0.01 * params.size_bias_std_px**2
    assert pose_filter.p[0, 0] == pytest.approx(expected, rel=1e-3)
    # z = x + J k: were the ranges long (k > 0), the rover is short of where the fit says
    assert pose_filter.cov[0, 6] == pytest.approx(-3.0 * 0.01**2, rel=1e-3)


def test_the_wheels_steady_drift_is_learned_and_predicted_through_a_dark_stretch():
    # wheels 0.4 % apart turn the rover by 0.02 rad per metre that the encoders do not see
    drift_per_metre = 0.02
    truth = np.zeros(STATE)
    # odometry otherwise good (a steady drift hides in a large random walk of the heading)
    pose_filter = PoseFilter(FilterParams(), OdometryNoise(turn_noise_per_metre=0.01))
    pose_filter.x, pose_filter.p = np.zeros(3), np.diag([1e-4, 1e-4, 1e-4])
    rng = np.random.default_rng(6)
    step = 0.04  # [m] per odometry reading
    for i in range(500):  # 20 m along a gentle circle, a landmark every fourth reading
        truth[:3] = integrate_pose(truth[:3], step, 0.01 + drift_per_metre * step)
        pose_filter.predict(step, 0.01)
        if i < 250 and i % 4 == 0:  # then 10 m without a landmark
            bearing = truth[2] + rng.uniform(-0.4, 0.4)
            landmark = truth[:2] + rng.uniform(1.0, 4.0) * np.array(
                [math.cos(bearing), math.sin(bearing)]
            )
            seen, _ = landmark_model(truth, landmark, CAMERA_XY)
            z = seen + rng.normal(0, 0.005, 2)
            pose_filter.correct_landmark(z, np.eye(2) * 0.005**2, landmark, CAMERA_XY)
    learned, std = pose_filter.state[TURN_BIAS], math.sqrt(pose_filter.cov[TURN_BIAS, TURN_BIAS])
    assert learned == pytest.approx(drift_per_metre, abs=max(3 * std, 0.004))
    # 10 m of the unseen drift would be 0.2 rad of heading off
    assert abs(wrap_angle(pose_filter.x[2] - truth[2])) < 0.04
    error = pose_filter.x - truth[:3]
    error[2] = wrap_angle(error[2])
    assert error @ np.linalg.solve(pose_filter.p, error) < 11.34


def _biased_sightings(pose_filter: PoseFilter, truth: np.ndarray, seed: int) -> int:
    """400 sightings of eight landmarks from a rover standing still; the first one's edge is
    placed 1 px off in every sighting (its light), the others' are right. How many of the
    first one's the filter fused."""
    rng = np.random.default_rng(seed)
    fused = 0
    landmarks = np.array(
        [
            [4.0, 0.5],
            [3.0, -1.5],
            [5.0, 2.0],
            [2.5, 1.0],
            [6.0, -2.5],
            [3.5, 2.5],
            [5.5, -0.5],
            [2.0, -0.8],
        ]
    )
    for i in range(400):
        k = i % len(landmarks)
        seen, _ = landmark_model(truth, landmarks[k], CAMERA_XY, 12.0, STATE + k)
        z = seen + rng.normal(0, 0.002, 2)
        ok = pose_filter.correct_landmark(
            z, np.eye(2) * 0.002**2, landmarks[k], CAMERA_XY, 12.0, STATE + k
        )
        fused += ok and k == 0
    return fused


def test_a_landmarks_own_edge_bias_is_learned_as_its_own():
    # one landmark's apparent size 1 px off in every sighting (8 % of its range), the others'
    # right: the filter puts the error on that landmark's own bias, keeps fusing it and stays
    # honest about its pose
    params = FilterParams(landmark_bias_std_px=1.0)
    truth = np.zeros(STATE + 8)
    truth[STATE] = 1.0
    pose_filter = PoseFilter(params, landmarks=8)
    pose_filter.x, pose_filter.p = np.zeros(3), np.diag([0.01, 0.01, 0.001])
    assert _biased_sightings(pose_filter, truth, seed=3) >= 48  # of 50
    own = pose_filter.state[STATE:]
    assert own[0] == pytest.approx(1.0, abs=3 * math.sqrt(pose_filter.cov[STATE, STATE]))
    assert own[0] > 3 * max(abs(own[1:]))
    error = pose_filter.x - truth[:3]
    assert error @ np.linalg.solve(pose_filter.p, error) < 11.34  # inside its 99 % bound


def test_landmark_biases_are_forgotten_by_distance_not_by_reading():
    # a Gauss-Markov process over the distance driven: after one correlation length the
    # bias is 1 / e of what it was and its variance back near the prior, at any encoder rate
    params = FilterParams(landmark_bias_std_px=0.3, landmark_bias_length=2.0)
    results = []
    for readings in (10, 50):
        pose_filter = PoseFilter(params, landmarks=2)
        pose_filter.state[STATE:] = [0.5, -0.2]
        pose_filter.cov[STATE:, STATE:] = np.diag([0.01, 0.02])
        for _ in range(readings):
            pose_filter.predict(2.0 / readings, 0.0)
        results.append((pose_filter.state[STATE:].copy(), np.diag(pose_filter.cov)[STATE:]))
    (mean_10, var_10), (mean_50, var_50) = results
    assert mean_10 == pytest.approx(mean_50)
    assert mean_10 == pytest.approx(np.array([0.5, -0.2]) / math.e)
    assert var_10 == pytest.approx(var_50)
    expected = np.array([0.01, 0.02]) / math.e**2 + 0.3**2 * (1 - 1 / math.e**2)
    assert var_10 == pytest.approx(expected)


def test_a_saved_filter_without_landmark_biases_loads_with_them_at_their_prior():
    params = FilterParams()
    older = PoseFilter(params)
    older.x = np.array([1.0, 2.0, 0.3])
    loaded = PoseFilter.from_dict(older.to_dict(), landmarks=3)
    assert loaded.state.shape == (STATE + 3,)
    assert loaded.x == pytest.approx([1.0, 2.0, 0.3])
    assert np.diag(loaded.cov)[STATE:] == pytest.approx([params.landmark_bias_std_px**2] * 3)
    with pytest.raises(ValueError, match="filter state"):
        PoseFilter.from_dict({**older.to_dict(), "state": [0.0] * 5}, landmarks=3)


def _approach(own_bias_std: float) -> tuple[np.ndarray, np.ndarray]:
    """Drive straight at one tag from 9.5 m to 3 m, fusing it every 5 % of its range (the
    re-fusing rule), its corners put 0.15 px inside their edges in every sighting of it and
    no other error (its half side 138 / range px, as on the main yard: the range reads 1 %
    short at 9 m, 0.5 % at 3 m). The filter already knows what every sighting shares (the
    range scale, the shared size bias: learned from other tags before). With `own_bias_std`
    0 the tag has no bias state of its own. The along-track error and standard deviation
    after each sighting [m]."""
    params = FilterParams(
        range_scale_std=0.0005,
        size_bias_std_px=0.02,
        size_bias_walk_px=0.0,
        landmark_bias_std_px=own_bias_std,
    )
    landmarks = 1 if own_bias_std > 0 else 0
    pose_filter = PoseFilter(params, OdometryNoise(), landmarks)
    pose_filter.x, pose_filter.p = np.zeros(3), np.diag([0.05**2, 0.05**2, 1e-5])
    truth = np.zeros(STATE + 1)
    truth[STATE] = -0.15  # the tag's own size bias [px]
    tag = np.array([9.55, 0.0])
    errors, stds = [], []
    while (gap := float(tag[0] - truth[0])) > 3.0:
        size = 138.0 / gap
        seen, _ = landmark_model(truth, tag, CAMERA_XY, size, STATE)
        sigma = np.diag([(gap * 0.25 / size) ** 2, (gap * 0.0009) ** 2])  # the detector's
        own = STATE if landmarks else None
        pose_filter.correct_landmark(seen, sigma, tag, CAMERA_XY, size, own)
        errors.append(pose_filter.x[0] - truth[0])
        stds.append(math.sqrt(pose_filter.p[0, 0]))
        step = 0.05 * gap
        truth[:3] = integrate_pose(truth[:3], step, 0.0)
        pose_filter.predict(step, 0.0, step / 0.6)
    return np.array(errors), np.array(stds)


def test_a_tags_own_corner_bias_repeats_in_every_sighting_of_it():
    # the corners of one tag sit where its own pattern beside them, its light and the blur
    # put them, the same in every sighting from about the same place: taken as fresh noise
    # each time, every sighting makes the filter surer of the shortened range, and it ends
    # claiming the position along the track far better than it is; with the tag's own bias
    # in the state (its prior 0.1 px, the spread measured from tag to tag) its sightings
    # cannot make it surer than that bias allows
    errors, stds = _approach(0.0)
    assert np.max(np.abs(errors)) > 0.03  # 3 to 4 cm ahead, as on main traverse
    assert np.max(np.abs(errors) / stds) > 1.5
    errors, stds = _approach(0.1)
    assert np.max(np.abs(errors)) < 0.03  # part of the short range is put on the tag
    assert np.all(np.abs(errors) / stds < 1.1)  # a 1.5-sigma bias: about one sigma off
