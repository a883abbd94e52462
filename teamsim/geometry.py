"""Grid geometry: the supercover line, angles, flood fills.

Cells are indexed ``(row, col)`` with row along y and col along x; cell centres sit at
integer coordinates in cell units. The supercover of a segment is every cell whose closed
square the segment touches (Dedu's supercover, not Bresenham): a segment through a corner
takes all the cells meeting there, so no signal or sight line slips diagonally between two
walls that touch at a corner.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

Offsets = tuple[np.ndarray, np.ndarray]

NEIGHBOURS_8 = ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1))


def wrap_angle(a: float) -> float:
    """Angle in (-pi, pi] [rad]."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi if a != math.pi else a


def _supercover_first_quadrant(dx: int, dy: int) -> tuple[np.ndarray, np.ndarray]:
    """Cells (cols, rows) touched by the segment (0, 0)-(dx, dy), dx > 0, dy >= 0.

    Column i spans x in [i - 1/2, i + 1/2]; over that span the segment covers
    y in [dy xa / dx, dy xb / dx] and so rows ceil(ylo - 1/2) .. floor(yhi + 1/2).
    Doubled numerators keep the arithmetic exact on the half-cell boundaries.
    """
    two_dx = 2 * dx
    i = np.arange(dx + 1, dtype=np.int64)
    xa2 = np.maximum(2 * i - 1, 0)
    xb2 = np.minimum(2 * i + 1, two_dx)
    j_lo = -((dx - dy * xa2) // two_dx)
    j_hi = (dy * xb2 + dx) // two_dx
    counts = j_hi - j_lo + 1
    cols = np.repeat(i, counts)
    starts = np.repeat(j_lo - np.concatenate(([0], np.cumsum(counts)[:-1])), counts)
    rows = starts + np.arange(cols.size)
    return cols, rows


@lru_cache(maxsize=200_000)
def supercover(drow: int, dcol: int) -> Offsets:
    """Offsets ``(rows, cols)`` of the cells on the line from cell (0, 0) to (drow, dcol).

    Both ends are included; the result depends on the offset only, so it is cached and
    shared by every line between cell centres (sensor rays, links, noise maps).
    """
    if dcol == 0:
        lo, hi = min(0, drow), max(0, drow)
        rows = np.arange(lo, hi + 1, dtype=np.int64)
        return rows, np.zeros_like(rows)
    sx = 1 if dcol > 0 else -1
    sy = 1 if drow >= 0 else -1
    qcols, qrows = _supercover_first_quadrant(abs(dcol), abs(drow))
    rows, cols = qrows * sy, qcols * sx
    rows.setflags(write=False)
    cols.setflags(write=False)
    return rows, cols


def line_cells(a: tuple[int, int], b: tuple[int, int]) -> Offsets:
    """Absolute ``(rows, cols)`` of the supercover from cell ``a`` to cell ``b``."""
    rows, cols = supercover(b[0] - a[0], b[1] - a[1])
    return rows + a[0], cols + a[1]


def line_product(grid: np.ndarray, a: tuple[int, int], b: tuple[int, int]) -> float:
    """Product of ``grid`` over the supercover from ``a`` to ``b`` (the integral of eq. 2.1)."""
    rows, cols = line_cells(a, b)
    return float(np.prod(grid[rows, cols]))


def products_from(grid: np.ndarray, source: tuple[int, int]) -> np.ndarray:
    """For every cell c, the product of ``grid`` along the line from ``source`` to c.

    grid: (H, W); returns (H, W). Lines are gathered into one array and reduced with
    ``np.multiply.reduceat``, so the only Python loop is over cached offsets.
    """
    h, w = grid.shape
    starts, idx_r, idx_c = [], [], []
    total = 0
    for r in range(h):
        for c in range(w):
            rows, cols = supercover(r - source[0], c - source[1])
            starts.append(total)
            total += rows.size
            idx_r.append(rows)
            idx_c.append(cols)
    all_r = np.concatenate(idx_r) + source[0]
    all_c = np.concatenate(idx_c) + source[1]
    values = grid[all_r, all_c].astype(np.float64)
    return np.multiply.reduceat(values, np.asarray(starts)).reshape(h, w)


def shift(mask: np.ndarray, dr: int, dc: int, fill: bool = False) -> np.ndarray:
    """``out[r, c] = mask[r + dr, c + dc]``, ``fill`` outside."""
    out = np.full_like(mask, fill)
    h, w = mask.shape
    rs, re = max(0, -dr), min(h, h - dr)
    cs, ce = max(0, -dc), min(w, w - dc)
    out[rs:re, cs:ce] = mask[rs + dr : re + dr, cs + dc : ce + dc]
    return out


def dilate(mask: np.ndarray, eight: bool = False) -> np.ndarray:
    """Cells of ``mask`` and their 4- (or 8-) neighbours."""
    out = mask.copy()
    out[1:, :] |= mask[:-1, :]
    out[:-1, :] |= mask[1:, :]
    out[:, 1:] |= mask[:, :-1]
    out[:, :-1] |= mask[:, 1:]
    if eight:
        out[1:, 1:] |= mask[:-1, :-1]
        out[1:, :-1] |= mask[:-1, 1:]
        out[:-1, 1:] |= mask[1:, :-1]
        out[:-1, :-1] |= mask[1:, 1:]
    return out


def flood(passable: np.ndarray, seed: tuple[int, int]) -> np.ndarray:
    """Cells of ``passable`` 8-connected to ``seed`` (bool (H, W))."""
    reached = np.zeros_like(passable, dtype=bool)
    if not passable[seed]:
        return reached
    reached[seed] = True
    while True:
        grown = dilate(reached, eight=True) & passable
        if grown.sum() == reached.sum():
            return grown
        reached = grown
