"""Grid planner on the known map: distance fields and paths (the role navfn plays).

The field is the exact 8-connected (octile) shortest-path distance from a source cell over
traversable cells. It is computed by sweeps: along each of the 8 directions, every straight
run of traversable cells is relaxed in one vectorised prefix minimum
(``d[k] = min over j <= k of d[j] + (k - j) step``), and rounds of the 8 sweeps repeat
until nothing changes. A round costs a few array operations, and the number of rounds is the
number of turns a shortest path needs, so a building floor takes a handful.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

_BIG = 1.0e6
_DIRECTIONS = ((0, 1), (1, 0), (1, 1), (1, -1))


def _lines(h: int, w: int, dr: int, dc: int) -> np.ndarray:
    """Flat indices (n_lines, L) of the straight lines along (dr, dc); pad = h*w."""
    seqs: list[list[int]] = []
    if (dr, dc) == (0, 1):
        seqs = [[r * w + c for c in range(w)] for r in range(h)]
    elif (dr, dc) == (1, 0):
        seqs = [[r * w + c for r in range(h)] for c in range(w)]
    elif (dr, dc) == (1, 1):
        for k in range(-(w - 1), h):  # r - c = k
            seqs.append([r * w + (r - k) for r in range(max(0, k), min(h, w + k))])
    else:
        for k in range(h + w - 1):  # r + c = k
            seqs.append([r * w + (k - r) for r in range(max(0, k - w + 1), min(h, k + 1))])
    length = max(len(s) for s in seqs)
    out = np.full((len(seqs), length), h * w, dtype=np.int64)
    for i, s in enumerate(seqs):
        out[i, : len(s)] = s
    return out


@lru_cache(maxsize=8)
def _sweeps(h: int, w: int) -> tuple[tuple[np.ndarray, float], ...]:
    out = []
    for dr, dc in _DIRECTIONS:
        idx = _lines(h, w, dr, dc)
        step = math.sqrt(2.0) if dr and dc else 1.0
        out.append((idx, step))
        out.append((idx[:, ::-1].copy(), step))
    return tuple(out)


def distance_field(
    passable: np.ndarray, source: tuple[int, int], max_rounds: int = 1000
) -> np.ndarray:
    """Octile distance [cells] from ``source`` over ``passable`` (H, W); inf where unreachable."""
    h, w = passable.shape
    blocked = np.append(~passable.ravel(), True)
    src = source[0] * w + source[1]
    blocked[src] = False
    d = np.full(h * w + 1, np.inf)
    d[src] = 0.0
    prepared = []
    for idx, step in _sweeps(h, w):
        blk = blocked[idx]
        # segment offsets keep a run's prefix minimum from leaking past a blocked cell
        segpos = np.cumsum(blk, axis=1) * _BIG + np.arange(idx.shape[1]) * step
        wall = np.where(blk, np.inf, 0.0)
        prepared.append((idx, segpos, wall))
    for _ in range(max_rounds):
        before = d.copy()
        for idx, segpos, wall in prepared:
            vals = d[idx]
            best = np.minimum.accumulate(vals - segpos, axis=1)
            best += segpos
            best += wall
            np.minimum(vals, best, out=best)
            d[idx] = best
        if not np.any(d < before - 1e-6):
            break
    out = d[: h * w].reshape(h, w)
    # a prefix minimum may carry a value past a blocked cell, but only with BIG added:
    # anything that large was never reached
    out[out >= _BIG / 2] = np.inf
    return out


def extract_path(field: np.ndarray, goal: tuple[int, int]) -> list[tuple[int, int]]:
    """Cells from the field's source to ``goal`` by steepest descent (empty if unreachable)."""
    if not np.isfinite(field[goal]):
        return []
    h, w = field.shape
    path = [goal]
    cur = goal
    while field[cur] > 0:
        best, best_val = cur, field[cur]
        r, c = cur
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                rr, cc = r + dr, c + dc
                if (dr or dc) and 0 <= rr < h and 0 <= cc < w and field[rr, cc] < best_val:
                    best, best_val = (rr, cc), field[rr, cc]
        if best == cur:
            break
        cur = best
        path.append(cur)
    path.reverse()
    return path
