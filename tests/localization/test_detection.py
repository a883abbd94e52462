"""Detectors on rendered frames: the balls and the tags are found where they are."""

from __future__ import annotations

import math

import numpy as np
import pytest

from localization.apriltags import AprilTagDetector, TagDetectorParams
from localization.camera import CameraModel
from localization.geometry import world_to_rover
from localization.sim.render import CameraRenderer, RenderParams
from localization.spheres import SphereDetector, SphereDetectorParams, merge_rects


def _frames(yard, count: int, seed: int):
    rng = np.random.default_rng(seed)
    renderer = CameraRenderer(yard, CameraModel(), RenderParams(), seed)
    for _ in range(count):
        pose = np.array(
            [
                rng.uniform(1, yard.size[0] - 1),
                rng.uniform(1, yard.size[1] - 1),
                rng.uniform(-math.pi, math.pi),
            ]
        )
        yield pose, renderer.render(pose)


def _nearest(yard, pose, obs, landmarks):
    rover = world_to_rover(pose, np.array([[lm.x, lm.y] for lm in landmarks]))
    gaps = np.linalg.norm(rover - obs.position, axis=1)
    i = int(np.argmin(gaps))
    return landmarks[i], gaps[i], float(np.linalg.norm(rover[i]))


def test_balls_are_found_with_their_colour_and_range(mini):
    detector = SphereDetector(CameraModel(), mini.spheres(), SphereDetectorParams())
    good = []
    for pose, image in _frames(mini, 12, seed=1):
        for obs in detector.detect(image, None):
            landmark, gap, distance = _nearest(mini, pose, obs, mini.spheres())
            assert landmark.id in [name for name, _ in obs.candidates]
            assert sum(p for _, p in obs.candidates) == pytest.approx(1.0)
            # a ball cut by an obstacle looks smaller, hence farther: most are not
            good.append(gap < 0.03 * distance + 0.03)
    assert len(good) >= 10 and np.mean(good) >= 0.85


def test_projected_landmarks_add_regions(mini):
    detector = SphereDetector(CameraModel(), mini.spheres(), SphereDetectorParams())
    regions = detector.projected_regions(np.array([1.0, 1.0, 0.0]))
    assert regions and all(x0 < x1 and y0 < y1 for x0, y0, x1, y1 in regions)


def test_overlapping_regions_merge():
    merged = merge_rects([(0, 0, 10, 10), (5, 5, 20, 20), (30, 30, 40, 40)])
    assert sorted(merged) == [(0, 0, 20, 20), (30, 30, 40, 40)]


def test_tags_are_found_with_their_identity_and_range(mini):
    detector = AprilTagDetector(CameraModel(), mini.tags(), TagDetectorParams())
    found = 0
    for pose, image in _frames(mini, 12, seed=2):
        for obs in detector.detect(image, None):
            landmark, gap, distance = _nearest(mini, pose, obs, mini.tags())
            assert obs.candidates == ((landmark.id, 1.0),)
            assert gap < 0.05 * distance + 0.05
            found += 1
    assert found >= 5


def test_nothing_in_view_gives_no_observation(mini):
    blank = np.full((480, 640, 3), 128, np.uint8)
    assert (
        SphereDetector(CameraModel(), mini.spheres(), SphereDetectorParams()).detect(blank, None)
        == []
    )
    assert (
        AprilTagDetector(CameraModel(), mini.tags(), TagDetectorParams()).detect(blank, None) == []
    )


def test_a_tags_claimed_range_and_bearing_errors_are_those_of_its_four_corners(mini):
    # each corner off by corner_sigma_px along each axis, independently: the range the
    # detector gives scatters as it says (sigma / sqrt(2) of the side, not sigma), and so
    # does the bearing (sigma / 2 of the centre)
    camera = CameraModel(bearing_error_px=0.0)
    params = TagDetectorParams()
    detector = AprilTagDetector(camera, mini.tags(), params)
    tag = mini.tags()[0]
    # the tag 2.5 m ahead, facing the camera: its corners as the camera shows them
    half = tag.size / 2.0
    depth = 2.5
    square = np.array(
        [[-half, half, depth], [half, half, depth], [half, -half, depth], [-half, -half, depth]]
    )
    pixels = square[:, :2] / depth * camera.focal_px + [camera.matrix[0, 2], camera.matrix[1, 2]]
    rng = np.random.default_rng(3)
    ranges, bearings, claimed = [], [], []
    for _ in range(300):
        noisy = pixels + rng.normal(0.0, params.corner_sigma_px, pixels.shape)
        obs = detector._observe(noisy, tag)
        offset = obs.position - [camera.x, camera.y]
        ranges.append(float(np.linalg.norm(offset)))
        bearings.append(math.atan2(offset[1], offset[0]))
        claimed.append(obs.covariance)
    cov = np.mean(claimed, axis=0)
    range_std, bearing_std = np.std(ranges), np.std(bearings) * np.mean(ranges)
    # the claim along (x) and across (y) the line of sight, against the scatter
    assert math.sqrt(cov[0, 0]) == pytest.approx(range_std, rel=0.2)
    assert math.sqrt(cov[1, 1]) == pytest.approx(bearing_std, rel=0.2)
