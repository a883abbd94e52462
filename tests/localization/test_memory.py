"""Landmark memory: propagation against the motion equations, growth, pruning, merging."""

from __future__ import annotations

import math

import numpy as np
import pytest

from localization.detection import Observation
from localization.geometry import rotation, world_to_rover
from localization.memory import LandmarkMemory, MemoryParams, propagate_point
from localization.odometry import integrate_pose


def _obs(x: float, y: float, name: str = "red-1", var: float = 1e-3) -> Observation:
    return Observation(x, y, ((var, 0.0), (0.0, var)), ((name, 1.0),))


@pytest.mark.parametrize(
    ("distance", "turn"), [(1.0, 0.0), (0.0, math.pi / 2), (0.4, 0.3), (-0.3, -1.2)]
)
def test_propagation_agrees_with_the_rover_motion(distance: float, turn: float):
    """A point fixed in the yard, re-expressed in the rover's frame after the move."""
    start = np.array([1.0, 2.0, 0.7])
    landmark = np.array([[3.0, 3.5]])
    before = world_to_rover(start, landmark)[0]
    after_pose = integrate_pose(start, distance, turn)
    expected = world_to_rover(after_pose, landmark)[0]
    moved, _, _ = propagate_point(before, distance, turn)
    assert np.allclose(moved, expected, atol=1e-12)


def test_propagation_jacobians_match_numerical_ones():
    p, u, eps = np.array([2.0, -0.5]), np.array([0.3, 0.4]), 1e-6
    _, f, g = propagate_point(p, *u)
    f_num = np.column_stack(
        [
            (propagate_point(p + e, *u)[0] - propagate_point(p - e, *u)[0]) / (2 * eps)
            for e in np.eye(2) * eps
        ]
    )
    g_num = np.column_stack(
        [
            (propagate_point(p, *(u + e))[0] - propagate_point(p, *(u - e))[0]) / (2 * eps)
            for e in np.eye(2) * eps
        ]
    )
    assert np.allclose(f, f_num, atol=1e-6) and np.allclose(g, g_num, atol=1e-6)
    assert np.allclose(f, rotation(-0.4))


def test_variance_grows_with_motion_and_old_entries_are_dropped():
    memory = LandmarkMemory(MemoryParams(max_std=0.05, max_age=1000.0))
    memory.add([_obs(2.0, 0.5)])
    traces = []
    for _ in range(400):
        memory.propagate(0.05, 0.02, 0.1)
        if memory.entries:
            traces.append(np.trace(memory.entries[0].observation.covariance))
    assert np.all(np.diff(traces) > 0)
    assert memory.entries == []


def test_a_new_sighting_replaces_the_matching_old_one():
    memory = LandmarkMemory(MemoryParams())
    memory.add([_obs(2.0, 0.5, var=1e-2), _obs(1.0, -1.0, "blue-1")])
    memory.propagate(0.1, 0.0, 0.1)
    memory.add([_obs(1.92, 0.49, var=1e-3)])
    assert len(memory.entries) == 2
    red = next(e for e in memory.entries if e.observation.best == "red-1")
    assert red.fresh and red.observation.x == pytest.approx(1.92)
    assert red.observation.covariance[0, 0] == pytest.approx(1e-3)


def test_a_distant_sighting_of_the_same_colour_is_a_new_entry():
    memory = LandmarkMemory(MemoryParams())
    memory.add([_obs(2.0, 0.5)])
    memory.add([_obs(4.0, -2.0)])
    assert len(memory.entries) == 2
