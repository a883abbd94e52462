"""Merges commute, associate and repeat harmlessly; revision ids follow the content."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from teamsim.commands import COMPLETE, Command, merge_pools, set_status
from teamsim.revisions import (
    Revision,
    join_grids,
    join_status,
    merge_grid_revisions,
    merge_pool_revisions,
)

grids = st.lists(st.integers(0, 3), min_size=12, max_size=12).map(
    lambda v: np.array(v, dtype=np.int8).reshape(3, 4)
)


@settings(max_examples=60, deadline=None)
@given(grids, grids, grids)
def test_grid_join_is_a_lattice_join(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> None:
    assert np.array_equal(join_grids(a, b), join_grids(b, a))
    assert np.array_equal(join_grids(join_grids(a, b), c), join_grids(a, join_grids(b, c)))
    assert np.array_equal(join_grids(a, a), a)


def entry(name: str, t: float, seq: int) -> dict:
    return {"name": name, "time_s": t, "seq": seq, "x": t}


tables = st.dictionaries(
    st.sampled_from(["a", "b", "c"]),
    st.tuples(st.integers(0, 5), st.integers(0, 3)),
).map(lambda d: {k: entry(k, float(t), s) for k, (t, s) in d.items()})


@settings(max_examples=60, deadline=None)
@given(tables, tables, tables)
def test_status_join_keeps_each_agents_newest_entry(a: dict, b: dict, c: dict) -> None:
    assert join_status(a, b) == join_status(b, a)
    assert join_status(join_status(a, b), c) == join_status(a, join_status(b, c))
    assert join_status(a, a) == a
    for name, e in join_status(a, b).items():
        for side in (a, b):
            if name in side:
                assert (e["time_s"], e["seq"]) >= (side[name]["time_s"], side[name]["seq"])


def pool_of(spec: list[tuple[int, int, bool]]) -> dict[str, Command]:
    out = {}
    for cid, version, done in spec:
        cmd = Command(f"c{cid}", "goto", "ugv1", 50, "base", float(cid))
        for _ in range(version):
            cmd = set_status(
                cmd, "active" if cmd.status != "active" else "preempted", f"w{version}"
            )
        if done:
            cmd = set_status(cmd, COMPLETE, "ugv1")
        out[cmd.id] = cmd
    return out


pools = st.lists(st.tuples(st.integers(0, 4), st.integers(0, 3), st.booleans()), max_size=5).map(
    pool_of
)


@settings(max_examples=60, deadline=None)
@given(pools, pools, pools)
def test_pool_merge_is_commutative_associative_idempotent(a: dict, b: dict, c: dict) -> None:
    assert merge_pools(a, b) == merge_pools(b, a)
    assert merge_pools(merge_pools(a, b), c) == merge_pools(a, merge_pools(b, c))
    assert merge_pools(a, a) == a


def test_a_finished_command_stays_finished_after_any_merge() -> None:
    cmd = Command("x", "image", "ugv1", 50, "base", 0.0)
    done = set_status(cmd, COMPLETE, "ugv1")
    busy = set_status(
        set_status(set_status(cmd, "active", "ugv1"), "preempted", "ugv1"), "active", "ugv1"
    )
    assert merge_pools({"x": busy}, {"x": done})["x"].status == COMPLETE
    assert merge_pools({"x": done}, {"x": busy})["x"].status == COMPLETE


def test_revision_ids_commute_and_follow_the_content() -> None:
    a = Revision("aaaa", np.array([1, 0, 0], dtype=np.int8))
    b = Revision("bbbb", np.array([0, 3, 0], dtype=np.int8))
    ab, ba = merge_grid_revisions(a, b), merge_grid_revisions(b, a)
    assert ab.id == ba.id and ab.id not in ("aaaa", "bbbb")
    assert np.array_equal(ab.data, [1, 3, 0])
    assert merge_grid_revisions(ab, a).id == ab.id, "nothing new from a: the id stays"
    assert merge_grid_revisions(a, a) is a
    empty = Revision("p1", {})
    assert merge_pool_revisions(empty, Revision("p2", {})).id == "p1", "equal content: smaller id"
