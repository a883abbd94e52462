"""Frontier exploration (section 2.4.5).

Frontier cells are known open cells next to what is still to discover: unknown cells for the
occupancy grid, cells not yet imaged for the imaging-progress grid. Connected frontier cells
form contours; a contour longer than a threshold is split into pieces; each piece offers its
cell nearest the agent as a goal; the goal's cost is ``Wd d + Wl l + Wt dtheta`` (eq. 2.3)
with d from the grid planner on the known map. A goal that another agent, from its last
known pose, reaches more cheaply is left to that agent.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from teamsim.building import UNKNOWN
from teamsim.config import Exploration
from teamsim.geometry import NEIGHBOURS_8, dilate, wrap_angle


@dataclass(frozen=True)
class Frontier:
    """A goal on one contour piece: its cell (row, col), piece size [cells] and length [m]."""

    goal: tuple[int, int]
    cells: int
    length_m: float


@dataclass(frozen=True)
class Pose:
    """Cell (row, col) and heading [rad]."""

    cell: tuple[int, int]
    heading: float


def occupancy_frontier(known: np.ndarray, passable: np.ndarray) -> np.ndarray:
    """Passable known cells with an unknown 4-neighbour (bool (H, W))."""
    return passable & dilate(known == UNKNOWN)


def imaging_frontier(known: np.ndarray, passable: np.ndarray, imaged: np.ndarray) -> np.ndarray:
    """Passable cells not yet imaged next to an imaged cell, and every passable cell next to
    an unknown one (a rover must uncover the floor before it can picture it) (bool (H, W))."""
    unknown = known == UNKNOWN
    return passable & ((~imaged & dilate(imaged | unknown)) | dilate(unknown))


def box_count(mask: np.ndarray, radius: int) -> np.ndarray:
    """Number of True cells in the (2r+1)^2 window around each cell (summed-area table)."""
    k = 2 * radius + 1
    h, w = mask.shape
    # zero-padded by radius + 1 above and left, radius below and right; filled in place,
    # as np.pad costs more than the sums themselves on a grid this size
    sat = np.zeros((h + k, w + k), dtype=np.int32)
    sat[radius + 1 : radius + 1 + h, radius + 1 : radius + 1 + w] = mask
    np.cumsum(sat, axis=0, out=sat)
    np.cumsum(sat, axis=1, out=sat)
    return sat[k:, k:] - sat[:-k, k:] - sat[k:, :-k] + sat[:-k, :-k]


def drop_specks(mask: np.ndarray, todo: np.ndarray, max_cells: int) -> np.ndarray:
    """``mask`` without cells whose 5x5 window holds fewer than ``max_cells`` cells still to
    do: specks left at the edge of a sensor's cone, not worth a trip. A narrow way into a
    large area keeps its frontier (the area's cells fill the window)."""
    if max_cells <= 0:
        return mask
    return mask & (box_count(todo, 2) >= max_cells)


def contours(mask: np.ndarray) -> list[list[tuple[int, int]]]:
    """8-connected groups of frontier cells, each in breadth-first order from one end."""
    cells = {(int(r), int(c)) for r, c in np.argwhere(mask)}
    out = []
    for start in sorted(cells):
        if start not in cells:
            continue
        # walk once to find a far end, then order the contour from there
        group = _bfs(start, cells)
        end = group[-1]
        ordered = _bfs(end, set(group))
        cells.difference_update(ordered)
        out.append(ordered)
    return out


def _bfs(start: tuple[int, int], cells: set[tuple[int, int]]) -> list[tuple[int, int]]:
    seen = {start}
    order = [start]
    queue = deque([start])
    while queue:
        r, c = queue.popleft()
        for dr, dc in NEIGHBOURS_8:
            n = (r + dr, c + dc)
            if n in cells and n not in seen:
                seen.add(n)
                order.append(n)
                queue.append(n)
    return order


def split(contour: list[tuple[int, int]], max_cells: int) -> list[list[tuple[int, int]]]:
    """Consecutive pieces of at most ``max_cells`` cells."""
    max_cells = max(1, max_cells)
    return [contour[i : i + max_cells] for i in range(0, len(contour), max_cells)]


def frontiers(
    mask: np.ndarray,
    agent_cell: tuple[int, int],
    res_m: float,
    max_len_m: float,
) -> list[Frontier]:
    """Goals of every contour piece: each piece's cell nearest the agent."""
    out = []
    ar, ac = agent_cell
    for contour in contours(mask):
        for piece in split(contour, int(max_len_m / res_m)):
            goal = min(piece, key=lambda rc: ((rc[0] - ar) ** 2 + (rc[1] - ac) ** 2, rc))
            out.append(Frontier(goal, len(piece), len(piece) * res_m))
    return out


def cost(weights: Exploration, distance_m: float, length_m: float, turn_rad: float) -> float:
    """Eq. 2.3."""
    return (
        weights.w_distance * distance_m + weights.w_length * length_m + weights.w_heading * turn_rad
    )


def heading_change(pose: Pose, goal: tuple[int, int]) -> float:
    """|dtheta| [rad] to face ``goal`` from ``pose``."""
    if goal == pose.cell:
        return 0.0
    bearing = math.atan2(goal[0] - pose.cell[0], goal[1] - pose.cell[1])
    return abs(wrap_angle(bearing - pose.heading))


def waypoints(field: np.ndarray, goals: list[tuple[int, int]], reach: float) -> np.ndarray:
    """For each goal, the cell where its planned path (steepest descent on ``field``, the
    distance [cells] from the agent) is ``reach`` cells from the agent: where the agent
    heads first to move toward the goal (cells (K, 2); a goal nearer than that: itself)."""
    h, w = field.shape
    padded = np.pad(field, 1, constant_values=np.inf)
    best = field.copy()
    parent = np.arange(h * w).reshape(h, w)
    rows, cols = np.mgrid[0:h, 0:w]
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            if not (dr or dc):
                continue
            near = padded[1 + dr : 1 + dr + h, 1 + dc : 1 + dc + w]
            better = near < best
            best = np.where(better, near, best)
            parent = np.where(better, (rows + dr) * w + (cols + dc), parent)
    flat_field, flat_parent = field.ravel(), parent.ravel()
    cur = np.array([r * w + c for r, c in goals], dtype=np.int64)
    for _ in range(h * w):
        far = flat_field[cur] > reach
        step = flat_parent[cur]
        if not np.any(far & (step != cur)):
            break
        cur = np.where(far, step, cur)
    return np.stack([cur // w, cur % w], axis=1)


def path_heading_changes(
    pose: Pose, field: np.ndarray, goals: list[tuple[int, int]], reach: float
) -> list[float]:
    """|dtheta| [rad] to move toward each goal along its planned path: the turn to face the
    path's point ``reach`` cells on (section 2.4.5: theta, like d, comes from the known
    grid, which is why both "may not be accurate")."""
    if not goals:
        return []
    points = waypoints(field, goals, reach)
    return [heading_change(pose, (int(r), int(c))) for r, c in points]


DistanceFn = Callable[[Pose], np.ndarray]


def choose(
    candidates: list[Frontier],
    me: Pose,
    my_field: np.ndarray,
    others: list[tuple[Pose, DistanceFn]],
    weights: Exploration,
    res_m: float,
) -> Frontier | None:
    """The cheapest goal for ``me`` that no other agent reaches more cheaply.

    my_field: distance [cells] from ``me``; others: each other agent's last known pose and
    a function giving its distance field (called lazily, only when needed). If every goal
    is someone else's, the cheapest of all is taken: the paths diverge again later.
    """
    reach = weights.heading_reach_m / res_m

    def turns(pose: Pose, field: np.ndarray, goals: list[tuple[int, int]]) -> list[float]:
        if weights.heading_reach_m > 0:
            return path_heading_changes(pose, field, goals, reach)
        return [heading_change(pose, g) for g in goals]

    reachable = [f for f in candidates if np.isfinite(my_field[f.goal])]
    if not reachable:
        return None
    my_turns = turns(me, my_field, [f.goal for f in reachable])
    scored = [
        (cost(weights, my_field[f.goal] * res_m, f.length_m, t), f.goal, f)
        for f, t in zip(reachable, my_turns, strict=True)
    ]
    scored.sort(key=lambda t: (t[0], t[1]))
    fields: dict[int, np.ndarray] = {}
    for mine, _, f in scored:
        taken = False
        for k, (pose, field_of) in enumerate(others):
            if k not in fields:
                fields[k] = field_of(pose)
            d = fields[k][f.goal]
            if np.isfinite(d):
                turn = turns(pose, fields[k], [f.goal])[0]
                theirs = cost(weights, d * res_m, f.length_m, turn)
                if theirs < mine:
                    taken = True
                    break
        if not taken:
            return f
    return scored[0][2]
