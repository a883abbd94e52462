"""What the camera's calibration errors do to a map fit, and when a landmark is fused again."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from localization.detection import Observation
from localization.kalman import LENS, STATE, landmark_model
from localization.localizer import Localizer, LocalizerConfig
from localization.matching import Match


def _seen_through(localizer: Localizer, truth: np.ndarray, names: list[str]) -> list[Observation]:
    """Noise-free sightings of the named landmarks from the calibration errors in `truth`."""
    camera_xy = np.array([localizer.config.camera.x, localizer.config.camera.y])
    sightings = []
    for name in names:
        own = localizer._bias_index.get(name)
        point, _ = landmark_model(truth, localizer._mapped[name], camera_xy, 20.0, own)
        sightings.append(
            Observation(
                float(point[0]),
                float(point[1]),
                ((1e-4, 0.0), (0.0, 1e-4)),
                ((name, 1.0),),
                radius_px=20.0,
            )
        )
    return sightings


def _fit(localizer: Localizer, truth: np.ndarray, names: list[str]) -> Match:
    match = localizer.matcher.match(_seen_through(localizer, truth, names))
    assert match is not None and sorted(match.identities) == sorted(names)
    return match


def _rover_in_view(localizer: Localizer) -> tuple[np.ndarray, list[str]]:
    """A pose in the middle of the yard facing the landmarks ahead, and those landmarks."""
    points = np.array(list(localizer._mapped.values()))
    centre = points.mean(axis=0)
    names = sorted(localizer._mapped)
    ahead = [n for n in names if localizer._mapped[n][0] > centre[0]][:4]
    return np.array([centre[0] - 0.5, centre[1], 0.0]), ahead


def test_a_fit_through_a_turned_camera_turns_the_heading_as_much(mini):
    localizer = Localizer.for_yard(mini, LocalizerConfig())
    pose, names = _rover_in_view(localizer)
    truth = np.zeros(localizer.filter.size)
    truth[:3] = pose
    truth[3] = math.radians(1.0)  # the camera turned left by a degree
    match = _fit(localizer, truth, names)
    # the fit takes the turn for the rover's: its heading is off by the degree ...
    assert match.pose[2] - pose[2] == pytest.approx(math.radians(1.0), abs=1e-3)
    # ... and the localizer's Jacobian of the fit says so, one for one
    jac, _ = localizer._fit_jacobian(match)
    assert jac.shape == (3, 5)
    assert jac[2, 0] == pytest.approx(1.0, abs=0.02)
    # the offset of the mount moves the fitted rover by as much (heading 0: the frames agree)
    assert jac[:2, 1:3] == pytest.approx(np.eye(2), abs=0.02)


def test_a_fit_knows_how_each_balls_own_size_bias_moves_it(mini):
    # one ball's edge put 0.1 px inside its outline makes that ball alone look 0.5 % farther
    # (20 px): the fit moves, and the localizer's Jacobian says by how much and through which
    # ball, so the filter it starts knows the fit and that ball's later sightings share it
    localizer = Localizer.for_yard(mini, LocalizerConfig())
    pose, names = _rover_in_view(localizer)
    truth = np.zeros(localizer.filter.size)
    truth[:3] = pose
    exact = _fit(localizer, truth, names)
    biased_ball = names[0]
    index = localizer._bias_index[biased_ball]
    truth[index] = 0.1  # [px]
    biased = _fit(localizer, truth, names)
    _, own = localizer._fit_jacobian(biased)
    assert sorted(own) == sorted([LENS] + [localizer._bias_index[n] for n in names])
    moved = biased.pose - exact.pose
    assert np.linalg.norm(moved[:2]) > 0.001  # the ball's 0.5 % moved the fit by millimetres
    assert moved == pytest.approx(0.1 * own[index], abs=0.01 * np.linalg.norm(own[index]))
    # a first fix from it leaves the pose tied to that ball's bias
    assert localizer._correct(biased, [])
    cov = localizer.filter.cov
    assert np.linalg.norm(cov[:3, index]) > 1e-4
    sigma = math.sqrt(cov[index, index])
    assert sigma < localizer.config.filter.landmark_bias_std_px  # the fit told it something


def test_each_tag_has_its_own_corner_bias_and_a_fit_knows_which(mini):
    # a tag's corners sit where its own pattern and light put them: with the tag detector,
    # every tag has a size bias of its own at the tags' prior, and a fit through a tag whose
    # corners read 0.1 px inside is tied to that tag's bias, as a ball's fit is to the ball's
    config = LocalizerConfig(detector="apriltag")
    localizer = Localizer.for_yard(mini, config)
    assert sorted(localizer._bias_index) == sorted(t.id for t in mini.tags())
    prior = np.diag(localizer.filter.cov)[STATE:]
    assert prior == pytest.approx([config.filter.tag_bias_std_px**2] * len(mini.tags()))
    pose, names = _rover_in_view(localizer)
    truth = np.zeros(localizer.filter.size)
    truth[:3] = pose
    exact = _fit(localizer, truth, names)
    index = localizer._bias_index[names[0]]
    truth[index] = 0.1  # [px]
    biased = _fit(localizer, truth, names)
    _, own = localizer._fit_jacobian(biased)
    moved = biased.pose - exact.pose
    assert moved == pytest.approx(0.1 * own[index], abs=0.01 * np.linalg.norm(own[index]))
    assert localizer._correct(biased, [])
    assert np.linalg.norm(localizer.filter.cov[:3, index]) > 1e-5


def test_a_first_fix_leaves_the_heading_as_uncertain_as_the_mount(mini):
    # a fit measures the heading plus the mount's yaw: the filter it starts cannot know the
    # heading better than the calibration knows the yaw, and it knows the two are tied
    config = LocalizerConfig()
    localizer = Localizer.for_yard(mini, config)
    pose, names = _rover_in_view(localizer)
    truth = np.zeros(localizer.filter.size)
    truth[:3] = pose
    match = _fit(localizer, truth, names)
    assert localizer._correct(match, [])
    yaw_std = math.radians(config.filter.mount_yaw_std_deg)
    assert localizer.filter.heading_std() >= 0.9 * yaw_std
    cov = localizer.filter.cov
    correlation = cov[2, 3] / math.sqrt(cov[2, 2] * cov[3, 3])
    assert correlation < -0.8


def test_a_far_landmark_is_fused_again_only_after_a_share_of_its_range(mini):
    config = LocalizerConfig()
    localizer = Localizer.for_yard(mini, config)
    name = sorted(localizer._mapped)[0]
    near = Observation(2.0, 0.0, ((1e-4, 0.0), (0.0, 1e-4)), ((name, 1.0),))
    far = Observation(10.0, 0.0, ((1e-4, 0.0), (0.0, 1e-4)), ((name, 1.0),))
    localizer.last_fused[name] = [0.0, 0.0]
    localizer.odometer = [0.2, 0.0]  # driven 0.2 m since its last update, not turned
    assert localizer._view_changed(name, near)
    assert not localizer._view_changed(name, far)  # 10 m away: 0.5 m before it looks new
    localizer.odometer = [0.6, 0.0]
    assert localizer._view_changed(name, far)


def test_the_lens_sensitivity_of_a_sighting_is_what_a_lens_off_by_that_much_does(mini):
    # a lens whose k1 is 0.01 higher than the calibration's draws a landmark at the image's
    # side edge elsewhere than the localizer's camera expects: the sighting's bearing and
    # size are off by 0.01 times the sensitivity the localizer takes from its pixel
    localizer = Localizer.for_yard(mini, LocalizerConfig())
    camera = localizer.config.camera
    truer = replace(camera, k1=camera.k1 + 0.01)
    point = np.array([[3.0, -1.5, camera.z]])  # 27 degrees right of ahead, at the camera's height
    pixel, _ = truer.rover_to_pixel(point)
    true_bearing = math.atan2(point[0, 1] - camera.y, point[0, 0] - camera.x)
    ray = camera.pixel_to_ray(pixel)[0]
    radius = 20.0
    obs = Observation(
        0.0, 0.0, ((1e-4, 0.0), (0.0, 1e-4)), (), pixel=tuple(pixel[0]), radius_px=radius
    )
    range_per_k1, bearing_per_k1 = localizer._lens(obs)
    seen_bearing = math.atan2(ray[1], ray[0])
    assert abs(seen_bearing - true_bearing) > 1e-3  # a visible error: a pixel or more
    assert seen_bearing - true_bearing == pytest.approx(0.01 * bearing_per_k1, rel=0.1)
    size_ratio = truer.undistorted_radius_px(pixel[0], radius) / camera.undistorted_radius_px(
        pixel[0], radius
    )
    assert 0.01 * range_per_k1 == pytest.approx(size_ratio - 1.0, rel=0.1)
    # a milder barrel than calibrated: the localizer undoes more than there is, so sizes at the
    # edge read large and ranges short
    assert range_per_k1 < 0
