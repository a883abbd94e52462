"""Frontier detection and choice on small hand-made grids."""

from __future__ import annotations

import math

import numpy as np

from teamsim.building import FREE, UNKNOWN, WALL
from teamsim.config import Exploration
from teamsim.frontier import (
    Frontier,
    Pose,
    choose,
    contours,
    drop_specks,
    frontiers,
    imaging_frontier,
    occupancy_frontier,
    path_heading_changes,
    split,
    waypoints,
)
from teamsim.planner import distance_field

WEIGHTS = Exploration(1.0, 0.0, 100.0, 2.0, 4, 2.0, 40.0, 0.5)


def grid(rows: list[str]) -> np.ndarray:
    codes = {"?": UNKNOWN, ".": FREE, "#": WALL}
    return np.array([[codes[ch] for ch in row] for row in rows], dtype=np.int8)


def test_occupancy_frontier_is_known_floor_next_to_unknown() -> None:
    known = grid(
        [
            "#####",
            "#...?",
            "#...?",
            "#####",
        ]
    )
    mask = occupancy_frontier(known, known == FREE)
    assert np.argwhere(mask).tolist() == [[1, 3], [2, 3]]


def test_imaging_frontier_is_the_edge_of_what_is_pictured() -> None:
    known = grid(["......", "......"])
    imaged = np.zeros(known.shape, dtype=bool)
    imaged[:, :2] = True
    mask = imaging_frontier(known, known == FREE, imaged)
    assert np.argwhere(mask).tolist() == [[0, 2], [1, 2]]


def test_contours_group_connected_cells_and_long_ones_split() -> None:
    mask = np.zeros((3, 12), dtype=bool)
    mask[0, :10] = True
    mask[2, 11] = True
    groups = contours(mask)
    assert sorted(len(g) for g in groups) == [1, 10]
    long = max(groups, key=len)
    assert [len(p) for p in split(long, 4)] == [4, 4, 2]
    goals = frontiers(mask, (0, 0), 0.5, 2.0)  # pieces of at most 4 cells
    assert len(goals) == 4
    assert {g.goal for g in goals} == {(0, 0), (0, 2), (0, 6), (2, 11)}, (
        "nearest cell of each piece"
    )
    assert sum(g.cells for g in goals) == 11


def test_specks_are_dropped_but_a_narrow_way_into_a_room_is_kept() -> None:
    todo = np.zeros((9, 9), dtype=bool)
    todo[1, 1] = True  # a speck
    todo[4:9, 4:9] = True  # a room behind a one-cell gap at (4, 3)
    todo[4, 3] = True
    mask = np.zeros_like(todo)
    mask[1, 1] = mask[4, 3] = True
    kept = drop_specks(mask, todo, 4)
    assert not kept[1, 1] and kept[4, 3]


def test_choice_prefers_what_lies_ahead_and_leaves_goals_others_reach_cheaper() -> None:
    known = np.full((5, 21), FREE, dtype=np.int8)
    passable = known == FREE
    left, right = Frontier((2, 0), 1, 0.25), Frontier((2, 20), 1, 0.25)
    me = Pose((2, 10), 0.0)  # facing +x, toward the right goal
    field = distance_field(passable, me.cell)
    best = choose([left, right], me, field, [], WEIGHTS, 0.25)
    assert best == right
    other = Pose((2, 18), 0.0)  # nearer the right goal and facing it
    best = choose(
        [left, right],
        me,
        field,
        [(other, lambda p: distance_field(passable, p.cell))],
        WEIGHTS,
        0.25,
    )
    assert best == left
    assert math.isclose(WEIGHTS.w_heading, 100.0)


def test_unreachable_frontiers_are_not_chosen() -> None:
    known = grid(["..#..", "..#.."])
    field = distance_field(known == FREE, (0, 0))
    assert choose([Frontier((0, 4), 1, 0.25)], Pose((0, 0), 0.0), field, [], WEIGHTS, 0.25) is None


def test_the_path_reading_of_theta_turns_toward_where_the_planned_path_goes() -> None:
    """Eq. 2.3's theta read along the planned path (``heading_reach_m`` > 0): a goal
    straight ahead behind a wall is reached by going round it, so the turn is large."""
    known = grid([
        ".......",
        ".......",
        "...#...",
        "...#...",
        "...#...",
    ])  # fmt: skip
    field = distance_field(known == FREE, (4, 0))
    me = Pose((4, 0), 0.0)  # facing +x (along the row), the wall between it and the goal
    goal = (4, 6)
    (point,) = waypoints(field, [goal], 2.0)
    assert field[tuple(point)] <= 2.0 and point[0] < 4, "the path's first cells go round"
    (turn,) = path_heading_changes(me, field, [goal], 2.0)
    assert turn > math.radians(30)
    near = (4, 1)  # nearer than the reach: the turn is to the goal itself
    assert path_heading_changes(me, field, [near], 2.0) == [0.0]


def test_the_path_reading_changes_the_choice_the_bearing_reading_makes() -> None:
    known = grid([
        ".......",
        "..#....",
        "..#....",
        "..#....",
        "..#....",
    ])  # fmt: skip
    field = distance_field(known == FREE, (4, 0))
    me = Pose((4, 0), 0.0)
    behind_wall, up = Frontier((4, 6), 1, 0.25), Frontier((2, 1), 1, 0.25)
    bearing = choose([behind_wall, up], me, field, [], WEIGHTS, 0.25)
    assert bearing == behind_wall, "straight ahead by bearing, though a wall is in the way"
    path_weights = Exploration(1.0, 0.0, 100.0, 2.0, 4, 2.0, 40.0, 0.5, heading_reach_m=1.0)
    assert choose([behind_wall, up], me, field, [], path_weights, 0.25) == up
