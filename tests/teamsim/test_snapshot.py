"""Snapshots stay small and faithful; commands added at the base travel by merges only."""

from __future__ import annotations

import json

import numpy as np
import pytest

from teamsim.config import load_config
from teamsim.simulation import Simulation
from teamsim.snapshot import encode_grid, rle, unrle
from tests.teamsim.conftest import SMALL


def test_rle_round_trips_and_downsampling_keeps_walls() -> None:
    rng = np.random.default_rng(2)
    grid = rng.integers(0, 4, size=(13, 17))
    assert np.array_equal(unrle(rle(grid), grid.shape), grid)
    enc = encode_grid(grid, max_runs=30)
    assert enc["scale"] > 1
    coarse = unrle(enc["runs"], tuple(enc["shape"]))
    assert coarse.max() == grid.max()


def test_a_full_size_snapshot_is_json_and_under_64_kb() -> None:
    sim = Simulation(load_config("3"), seed=1)
    sim.run(120.0)
    snap = sim.snapshot()
    text = json.dumps(snap)
    assert len(text) < 64_000
    assert {a["name"] for a in snap["agents"]} == {"base", "uav1", "ugv1", "ugv2"}
    ugv = next(a for a in snap["agents"] if a["name"] == "ugv1")
    occ = ugv["occupancy"]
    if occ["scale"] == 1:
        grid = unrle(occ["runs"], tuple(occ["shape"]))
        b = sim.world.building
        assert np.array_equal(grid, b.crop(sim.world.by_name["ugv1"].occ.data))
    assert set(snap["links"]) == {"hf", "uhf", "optical"}
    assert snap["progress"]["metrics"]["occupancy_grid_s"] is None or snap["time_s"] >= 0


def test_recall_reaches_the_rover_through_merges_and_brings_it_home() -> None:
    sim = Simulation(load_config("1", overrides=SMALL), seed=2)
    sim.run(60.0)
    [cid] = sim.add_base_command("recall", 90, agent="ugv1")
    ugv = sim.world.by_name["ugv1"]
    assert cid in sim.world.base.pool.data and cid not in ugv.pool.data, "only in the base's pool"
    sim.run(sim.time_s + 5.0)
    assert cid in ugv.pool.data and ugv.active is not None and ugv.active.id == cid
    sim.run(sim.time_s + 200.0)
    b = sim.world.building
    assert ugv.pool.data[cid].status == "complete"
    assert ugv.cell(b) == sim.world.base.cell(b)
    image = [c for c in ugv.pool.data.values() if c.kind == "image"]
    assert image and all(c.status == "cancelled" for c in image), "recall drops the imaging"
    sim.run(sim.time_s + 120.0)
    assert ugv.storage_mb == 0.0, "and unloads its pictures at the base"


def test_bad_base_commands_name_the_field() -> None:
    sim = Simulation(load_config("1", overrides=SMALL), seed=2)
    with pytest.raises(ValueError, match="kind"):
        sim.add_base_command("dance", 50)
    with pytest.raises(ValueError, match="agent"):
        sim.add_base_command("image", 50, agent="nobody")
    with pytest.raises(ValueError, match="agent"):
        sim.add_base_command("mule", 70, target="ugv1")  # case 1 has no drone
    drone = Simulation(load_config("3", overrides=SMALL), seed=2)
    with pytest.raises(ValueError, match="no camera"):
        drone.add_base_command("image", 50, agent="uav1")
    with pytest.raises(ValueError, match="x"):
        sim.add_base_command("goto", 50, agent="ugv1", y=1.0)
