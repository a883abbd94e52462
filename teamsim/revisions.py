"""Git-like revisions of what agents share (section 2.4.3).

Each agent keeps a revision of four data sets: the status table (every agent's last pose,
battery, storage and revision ids), the command pool, the occupancy grid and the
imaging-progress grid. A revision is its content and a random id. Merging joins the
contents (a lattice join, so merges commute, associate and repeat harmlessly); the result
keeps the id of a side it equals, or takes an id derived from both parents, like a merge
commit, so two agents that merged the same pair agree on the id.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

import numpy as np

from teamsim.commands import Pool, merge_pools

T = TypeVar("T")

StatusTable = dict[str, dict[str, Any]]


@dataclass(frozen=True)
class Revision(Generic[T]):
    id: str
    data: T


def random_id(rng: np.random.Generator) -> str:
    return f"{int(rng.integers(0, 2**63)):016x}"


def merged_id(a: str, b: str) -> str:
    lo, hi = sorted((a, b))
    return hashlib.blake2b(f"{lo}:{hi}".encode(), digest_size=8).hexdigest()


def merge_revisions(
    a: Revision[T],
    b: Revision[T],
    join: Callable[[T, T], T],
    equal: Callable[[T, T], bool],
) -> Revision[T]:
    """Join of two revisions (see the module docstring for the id rule)."""
    if a.id == b.id:
        return a
    data = join(a.data, b.data)
    same_a, same_b = equal(data, a.data), equal(data, b.data)
    if same_a and same_b:
        return a if a.id < b.id else b
    if same_a:
        return Revision(a.id, a.data)
    if same_b:
        return Revision(b.id, b.data)
    return Revision(merged_id(a.id, b.id), data)


def join_grids(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cell-wise maximum: occupancy codes grow unknown < free < low < wall, imaging
    False < True; every agent observes the same truth, so the larger code is the known one."""
    return np.maximum(a, b)


def grids_equal(a: np.ndarray, b: np.ndarray) -> bool:
    return bool(np.array_equal(a, b))


def join_status(a: StatusTable, b: StatusTable) -> StatusTable:
    """Per agent, the newer entry (an agent alone writes its own entry)."""
    out = {}
    for name in sorted(set(a) | set(b)):
        x, y = a.get(name), b.get(name)
        if x is None or (y is not None and (y["time_s"], y["seq"]) > (x["time_s"], x["seq"])):
            out[name] = y
        else:
            out[name] = x
    return out  # type: ignore[return-value]


def status_equal(a: StatusTable, b: StatusTable) -> bool:
    return a == b


def join_pools(a: Pool, b: Pool) -> Pool:
    return merge_pools(a, b)


def pools_equal(a: Pool, b: Pool) -> bool:
    return a == b


def merge_grid_revisions(a: Revision[np.ndarray], b: Revision[np.ndarray]) -> Revision[np.ndarray]:
    return merge_revisions(a, b, join_grids, grids_equal)


def merge_status_revisions(
    a: Revision[StatusTable], b: Revision[StatusTable]
) -> Revision[StatusTable]:
    return merge_revisions(a, b, join_status, status_equal)


def merge_pool_revisions(a: Revision[Pool], b: Revision[Pool]) -> Revision[Pool]:
    return merge_revisions(a, b, join_pools, pools_equal)
