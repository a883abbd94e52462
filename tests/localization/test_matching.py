"""Rigid fit and map matching."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from localization.detection import Observation
from localization.geometry import rotation, world_to_rover
from localization.matching import Matcher, MatcherParams, rigid_fit


def test_rigid_fit_recovers_a_known_transform():
    rng = np.random.default_rng(0)
    a = rng.uniform(-3, 3, (6, 2))
    r_true, t_true = rotation(2.4), np.array([1.5, -0.7])
    r, t = rigid_fit(a, a @ r_true.T + t_true)
    assert np.allclose(r, r_true) and np.allclose(t, t_true)


def test_rigid_fit_never_returns_a_reflection():
    rng = np.random.default_rng(1)
    a = rng.uniform(-3, 3, (5, 2))
    mirrored = a * np.array([1.0, -1.0])  # a reflection is not a rigid motion
    r, _ = rigid_fit(a, mirrored)
    assert np.linalg.det(r) == pytest.approx(1.0)
    assert np.allclose(r @ r.T, np.eye(2))


def test_rigid_fit_of_collinear_and_two_point_sets():
    r_true, t_true = rotation(-0.9), np.array([2.0, 3.0])
    line = np.array([[0.0, 0.0], [1.0, 1.0], [2.5, 2.5]])
    two = np.array([[0.5, -1.0], [2.0, 1.0]])
    for a in (line, two):
        r, t = rigid_fit(a, a @ r_true.T + t_true)
        assert np.allclose(r, r_true) and np.allclose(t, t_true)


def test_rigid_fit_is_batched():
    rng = np.random.default_rng(2)
    a = rng.uniform(-2, 2, (7, 4, 2))
    angles = rng.uniform(-3, 3, 7)
    b = np.stack([a[i] @ rotation(angles[i]).T + i for i in range(7)])
    r, t = rigid_fit(a, b)
    assert np.allclose(np.arctan2(r[:, 1, 0], r[:, 0, 0]), angles)
    assert np.allclose(t, np.arange(7)[:, None] * np.ones(2))


LANDMARKS = {
    "a": (0.2, 4.0),
    "b": (5.8, 3.0),
    "c": (3.0, 7.8),
    "d": (3.5, 0.2),
    "e": (5.8, 6.0),
    "f": (0.2, 6.5),
    "g": (1.5, 0.3),
}


def _observations(pose: np.ndarray, ids: list[str], rng: np.random.Generator, wrong: dict):
    obs = []
    for name in ids:
        rover = world_to_rover(pose, np.array([LANDMARKS[name]]))[0] + rng.normal(0, 0.01, 2)
        others = [n for n in sorted(LANDMARKS) if n != name]
        candidates = wrong.get(name) or ((name, 0.7), (others[0], 0.2), (others[1], 0.1))
        obs.append(
            Observation(float(rover[0]), float(rover[1]), ((1e-4, 0), (0, 1e-4)), candidates)
        )
    return obs


def test_matcher_finds_pose_and_identities():
    rng = np.random.default_rng(4)
    pose = np.array([2.5, 3.0, 0.6])
    obs = _observations(pose, ["a", "b", "c", "d", "e"], rng, {})
    match = Matcher(LANDMARKS, MatcherParams()).match(obs)
    assert match is not None
    assert np.allclose(match.pose[:2], pose[:2], atol=0.03)
    assert match.pose[2] == pytest.approx(pose[2], abs=0.02)
    assert sorted(match.identities) == ["a", "b", "c", "d", "e"]
    assert np.all(np.linalg.eigvalsh(match.cov) > 0)


def test_a_misidentified_landmark_is_gated_out():
    rng = np.random.default_rng(5)
    pose = np.array([3.0, 4.0, -2.0])
    # "d" is seen but its only candidate is "g": no pose agrees with it and the others
    obs = _observations(pose, ["a", "b", "c", "d"], rng, {"d": (("g", 1.0),)})
    match = Matcher(LANDMARKS, MatcherParams()).match(obs)
    assert match is not None
    assert "g" not in match.identities and len(match.identities) == 3
    assert np.allclose(match.pose[:2], pose[:2], atol=0.03)


def test_too_few_observations_give_no_match():
    rng = np.random.default_rng(6)
    obs = _observations(np.array([1.0, 1.0, 0.0]), ["a"], rng, {})
    assert Matcher(LANDMARKS, MatcherParams()).match(obs) is None


@settings(max_examples=25, deadline=None)
@given(
    permutation=st.permutations(range(5)),
    x=st.floats(1.0, 5.0),
    y=st.floats(1.0, 7.0),
    heading=st.floats(-math.pi, math.pi),
    seed=st.integers(0, 1000),
)
def test_a_permutation_of_the_observations_gives_the_same_pose(permutation, x, y, heading, seed):
    rng = np.random.default_rng(seed)
    obs = _observations(np.array([x, y, heading]), ["a", "b", "c", "e", "f"], rng, {})
    matcher = Matcher(LANDMARKS, MatcherParams())
    first = matcher.match(obs)
    second = matcher.match([obs[i] for i in permutation])
    assert first is not None and second is not None
    assert np.array_equal(first.pose, second.pose)
    assert first.identities == second.identities
