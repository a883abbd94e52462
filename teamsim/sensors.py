"""Range sensors and cameras: which cells an agent sees from a pose.

A footprint is precomputed per heading bin: the target cells inside the sensor's reach and
field of view, and for each target the cells of its supercover ray (padded to one length).
Seeing is then one gather and an ``all`` over the rays, vectorised over every target.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from teamsim.geometry import supercover

HEADING_BINS = 64


@dataclass(frozen=True)
class Footprint:
    """For one heading bin: targets (K,) and rays (K, L) as flat offsets in a padded grid."""

    targets: np.ndarray
    rays: np.ndarray


def _bin_footprint(radius: float, fov: float, heading: float, width: int) -> Footprint:
    reach = math.ceil(radius)
    offs = []
    for dr in range(-reach, reach + 1):
        for dc in range(-reach, reach + 1):
            dist = math.hypot(dr, dc)
            if dist > radius + 1e-9:
                continue
            if dist > 0 and fov < 2 * math.pi - 1e-9:
                off = math.atan2(dr, dc) - heading
                off = (off + math.pi) % (2 * math.pi) - math.pi
                # a cell counts if any part of it lies within the cone
                if abs(off) > fov / 2 + 0.5 / max(dist, 0.5):
                    continue
            offs.append((dr, dc))
    # close the set under its rays: whatever a ray crosses to reach a seen cell is seen too,
    # so that every cell an agent sees is connected to it through cells it knows
    closed = set(offs)
    for dr, dc in list(offs):
        rows, cols = supercover(dr, dc)
        closed.update(zip(rows.tolist(), cols.tolist(), strict=True))
    offs = sorted(closed)
    rays = []
    for dr, dc in offs:
        rows, cols = supercover(dr, dc)
        keep = ~((rows == dr) & (cols == dc))
        rays.append(rows[keep] * width + cols[keep])
    length = max((r.size for r in rays), default=1) or 1
    padded = np.zeros((len(rays), length), dtype=np.int64)  # 0: the agent's own cell
    for k, r in enumerate(rays):
        padded[k, : r.size] = r
    targets = np.array([dr * width + dc for dr, dc in offs], dtype=np.int64)
    return Footprint(targets, padded)


@lru_cache(maxsize=32)
def footprints(range_cells: float, fov_rad: float, width: int) -> tuple[Footprint, ...]:
    """Footprints for ``HEADING_BINS`` headings of a sensor on grids ``width`` wide."""
    return tuple(
        _bin_footprint(range_cells, fov_rad, 2 * math.pi * b / HEADING_BINS, width)
        for b in range(HEADING_BINS)
    )


def heading_bin(heading_rad: float) -> int:
    return round(heading_rad / (2 * math.pi) * HEADING_BINS) % HEADING_BINS


def visible(
    prints: tuple[Footprint, ...], transparent_flat: np.ndarray, cell_flat: int, heading: float
) -> np.ndarray:
    """Flat indices of the cells seen from ``cell_flat`` facing ``heading`` [rad].

    A target is seen when every cell of its ray before it is transparent; the target itself
    may be opaque (that is how walls are found).
    """
    fp = prints[heading_bin(heading)]
    clear = transparent_flat[cell_flat + fp.rays].all(axis=1)
    return cell_flat + fp.targets[clear]
