"""The supercover line against brute-force segment-square intersection, and the planner
against Dijkstra."""

from __future__ import annotations

import heapq
import itertools
import math
from fractions import Fraction

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from teamsim.geometry import line_product, supercover
from teamsim.planner import distance_field, extract_path


def touches(dr: int, dc: int, r: int, c: int) -> bool:
    """Does the segment (0,0)-(dc,dr) meet the closed square of cell (r, c)? (Exact.)"""
    t0, t1 = Fraction(0), Fraction(1)
    for d, centre in ((dc, c), (dr, r)):
        lo, hi = Fraction(2 * centre - 1, 2), Fraction(2 * centre + 1, 2)
        if d == 0:
            if not lo <= 0 <= hi:
                return False
            continue
        a, b = sorted((lo / d, hi / d))
        t0, t1 = max(t0, a), min(t1, b)
    return t0 <= t1


def brute(dr: int, dc: int) -> set[tuple[int, int]]:
    return {
        (r, c)
        for r in range(min(0, dr) - 1, max(0, dr) + 2)
        for c in range(min(0, dc) - 1, max(0, dc) + 2)
        if touches(dr, dc, r, c)
    }


@settings(max_examples=200, deadline=None)
@given(st.integers(-25, 25), st.integers(-25, 25))
def test_supercover_is_every_cell_the_segment_touches(dr: int, dc: int) -> None:
    rows, cols = supercover(dr, dc)
    got = list(zip(rows.tolist(), cols.tolist(), strict=True))
    assert len(got) == len(set(got)), "no cell twice"
    assert set(got) == brute(dr, dc)


def test_a_diagonal_through_corners_takes_the_cells_that_meet_there() -> None:
    rows, cols = supercover(2, 2)
    assert set(zip(rows.tolist(), cols.tolist(), strict=True)) == {
        (0, 0), (0, 1), (1, 0), (1, 1), (1, 2), (2, 1), (2, 2)
    }  # fmt: skip


def test_line_product_multiplies_the_crossed_cells() -> None:
    grid = np.ones((5, 5))
    grid[2, 2] = 0.5
    grid[2, 3] = 0.1
    assert line_product(grid, (2, 0), (2, 4)) == 0.5 * 0.1
    assert line_product(grid, (0, 0), (0, 4)) == 1.0


def dijkstra(passable: np.ndarray, src: tuple[int, int]) -> np.ndarray:
    h, w = passable.shape
    d = np.full((h, w), np.inf)
    d[src] = 0.0
    heap = [(0.0, src)]
    while heap:
        dist, (r, c) = heapq.heappop(heap)
        if dist > d[r, c]:
            continue
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                rr, cc = r + dr, c + dc
                if (dr or dc) and 0 <= rr < h and 0 <= cc < w and passable[rr, cc]:
                    nd = dist + (math.sqrt(2) if dr and dc else 1.0)
                    if nd < d[rr, cc] - 1e-12:
                        d[rr, cc] = nd
                        heapq.heappush(heap, (nd, (rr, cc)))
    return d


def test_distance_field_equals_dijkstra_on_random_grids() -> None:
    rng = np.random.default_rng(5)
    for _ in range(5):
        passable = rng.random((30, 40)) > 0.3
        passable[0, 0] = True
        want = dijkstra(passable, (0, 0))
        got = distance_field(passable, (0, 0))
        assert np.array_equal(np.isfinite(got), np.isfinite(want))
        finite = np.isfinite(want)
        assert np.allclose(got[finite], want[finite], atol=1e-6)


def test_path_runs_from_source_to_goal_through_passable_cells() -> None:
    passable = np.ones((10, 10), dtype=bool)
    passable[5, :8] = False  # a wall with a gap at the right
    field = distance_field(passable, (0, 0))
    path = extract_path(field, (9, 0))
    assert path[0] == (0, 0) and path[-1] == (9, 0)
    assert all(passable[c] for c in path)
    assert all(max(abs(a[0] - b[0]), abs(a[1] - b[1])) == 1 for a, b in itertools.pairwise(path))
    passable[5, 8:] = False  # close the gap
    assert extract_path(distance_field(passable, (0, 0)), (9, 0)) == []
