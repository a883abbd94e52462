"""Whole small missions, one per case, and what a mission says about bad input."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from teamsim.config import ConfigError, config_from_dict, default_dict, load_config
from teamsim.metrics import COLUMNS
from teamsim.revisions import Revision
from teamsim.simulation import Simulation
from teamsim.world import empty_occupancy
from tests.teamsim.conftest import SMALL


@pytest.fixture(scope="module")
def results() -> dict[str, dict[str, Any]]:
    return {
        case: Simulation(load_config(case, overrides=SMALL), seed=4).run()
        for case in ("1", "2", "3")
    }


@pytest.mark.slow
@pytest.mark.parametrize("case", ["1", "2", "3"])
def test_each_case_maps_images_and_delivers_everything(results: dict, case: str) -> None:
    r = results[case]
    assert r["end_reason"] == "3D map complete"
    m = r["metrics"]
    assert all(m[c] is not None for c in COLUMNS), m
    assert m["first_images_to_base_s"] <= m["all_images_to_base_s"] < m["map_3d_complete_s"]
    assert m["imaging_complete_s"] <= m["all_images_to_base_s"]
    # the paper's rule (section 2.5): 1000 s after the first pictures reach the cloud, and
    # not before the last ones have; our block model is the second figure
    rule = max(m["first_images_to_base_s"] + 1000.0, m["all_images_to_base_s"])
    assert m["map_3d_complete_s"] == rule
    assert m["map_3d_blocks_s"] > m["all_images_to_base_s"]
    assert r["base_received_mb"] == pytest.approx(r["recorded_mb"], rel=1e-6), "no picture lost"


def test_the_drone_brings_the_map_and_the_first_pictures_home_sooner(results: dict) -> None:
    one, three = results["1"]["metrics"], results["3"]["metrics"]
    assert three["occupancy_grid_s"] < one["occupancy_grid_s"]
    assert three["first_images_to_base_s"] < one["first_images_to_base_s"]
    assert three["map_3d_complete_s"] < one["map_3d_complete_s"]


def test_progress_series_and_link_graphs_are_recorded(results: dict) -> None:
    r = results["3"]
    assert r["series"][0]["t"] <= 10 and r["series"][-1]["t"] == r["time_s"]
    fractions = [s["agents"]["base"]["occupancy"] for s in r["series"]]
    assert fractions == sorted(fractions), "the base's map only grows"
    edges = r["links"][0]["graphs"]
    assert set(edges) == {"hf", "uhf", "optical"}
    assert any(e["from"] == "ugv1" and e["to"] == "base" for e in edges["hf"])


@pytest.mark.slow
def test_a_seed_decides_everything(small: dict) -> None:
    small["max_time_s"] = 200.0
    a = Simulation(load_config("2", overrides=small), seed=9).run()
    b = Simulation(load_config("2", overrides=small), seed=9).run()
    assert a["series"] == b["series"] and a["events"] == b["events"]


def test_an_unreachable_room_is_reported_and_the_mission_still_ends(tmp_path: Path) -> None:
    floor = tmp_path / "sealed.json"
    rows = ["##########", "#B...#...#", "#....#...#", "#....#...#", "##########"]
    floor.write_text(json.dumps({"resolution_m": 0.25, "rows": rows}))
    cfg = load_config("1", overrides={"building": {"file": str(floor)}, "noise_sources": []})
    r = Simulation(cfg, seed=1).run()
    assert r["end_reason"] == "3D map complete"
    assert r["unreachable"]["cells"] == 9
    [region] = r["unreachable"]["regions"]
    assert region["bbox_m"] == [1.625, 0.375, 2.125, 0.875]


def test_a_missing_or_wrong_field_is_named() -> None:
    data = default_dict()
    del data["channels"]["hf"]["bandwidth_hz"]
    with pytest.raises(ConfigError, match=r"channels\.hf\.bandwidth_hz: missing field"):
        config_from_dict(data, "1")
    data = default_dict()
    data["tick_s"] = "fast"
    with pytest.raises(ConfigError, match=r"tick_s: expected a number"):
        config_from_dict(data, "1")
    with pytest.raises(ConfigError, match=r"cases\.9"):
        load_config("9")
    with pytest.raises(ConfigError, match=r"building\.typo: unknown field"):
        load_config("1", overrides={"building": {"typo": 1}})
    with pytest.raises(ConfigError, match=r"building\.file"):
        Simulation(load_config("1", overrides={"building": {"file": "no/such/floor.json"}}))


def test_a_plain_dict_config_picks_its_case() -> None:
    data = default_dict()
    data["case"] = "2"
    sim = Simulation(data, seed=1)
    assert [a.kind for a in sim.world.agents] == ["base", "ugv", "ugv"]


def test_without_optical_pictures_go_over_wifi_at_11_mbps(tiny_file: Path) -> None:
    cfg = load_config("1", path=tiny_file, overrides={"disabled_channels": ["optical"]})
    r = Simulation(cfg, seed=1).run()
    assert r["end_reason"] == "3D map complete"
    assert r["base_received_mb"] == pytest.approx(r["recorded_mb"], rel=1e-6)
    m = r["metrics"]
    # one rover unloads everything at the end: the transfer lasts its size over 11 Mbps
    wifi_s = r["recorded_mb"] * 8e6 / 11e6
    took = m["all_images_to_base_s"] - m["first_images_to_base_s"]
    assert wifi_s - 2.0 <= took <= 1.2 * wifi_s + 5.0


@pytest.mark.slow
def test_without_mules_no_drone_is_sent_and_pictures_come_home_with_the_rovers(
    small: dict,
) -> None:
    small["mission"] = {"mules": False}
    r = Simulation(load_config("3", overrides=small), seed=4).run()
    kinds = {e["command"]["kind"] for e in r["events"] if e["event"] == "issued"}
    assert "mule" not in kinds and r["end_reason"] == "3D map complete"


def test_the_mules_start_when_the_base_has_the_grid_one_event_as_in_the_paper(
    results: dict,
) -> None:
    """Table 2.6's grid column and the mules' start are one event (section 2.4.4): the
    base issues the first mule the tick its grid is complete by the column's rule."""
    r = results["3"]
    mules = [
        e["t"] for e in r["events"] if e["event"] == "issued" and e["command"]["kind"] == "mule"
    ]
    assert mules, "the drone is sent as a mule"
    grid = r["metrics"]["occupancy_grid_s"]
    assert grid - 1.0 <= min(mules) <= grid + 1.0


def test_the_base_recalls_the_rovers_once_it_knows_the_imaging_is_complete(
    results: dict,
) -> None:
    """Section 2.4.4: the rovers come home when recalled by the base once it determines the
    imaging is complete; the base's imaging grid lags the truth, never leads it."""
    for case in ("1", "2", "3"):
        r = results[case]
        recalls = [
            e for e in r["events"]
            if e["event"] == "issued" and e["command"]["kind"] == "goto"
            and e["command"]["params"].get("recall")
        ]  # fmt: skip
        rovers = {e["command"]["agent"] for e in recalls}
        assert rovers <= {"ugv1", "ugv2"} and recalls, case
        assert min(e["t"] for e in recalls) >= r["metrics"]["imaging_complete_s"] - 1.0, case


def test_a_rover_keeps_its_goal_while_the_goal_is_still_a_frontier(small: dict) -> None:
    """What ``exploration.replan_interval_s`` means (docs, "Round 25"): a goal is given up
    only once it is no longer a frontier cell (or is given up as stalled, unreachable or
    too close); the interval only delays the re-choice after that. Re-choosing every 2 s
    whatever the goal's state livelocks a lone rover under table 2.4's turn weight."""
    from teamsim.behaviour import _is_frontier

    sim = Simulation(load_config("1", overrides=small), seed=1)
    w = sim.world
    rover = w.by_name["ugv1"]
    held, since, longest, changes = None, 0.0, 0.0, 0
    while sim.time_s < 80.0:
        sim.step()
        goal = rover.memo.get("goal")
        if goal == held:
            longest = max(longest, sim.time_s - since)
            continue
        if held is not None and rover.active is not None and rover.active.kind == "image":
            changes += 1
            # the goal it left is no frontier now, or one it gave up
            assert not _is_frontier(w, rover, True, list(rover.nav.blacklist), held), sim.time_s
        held, since = goal, sim.time_s
    assert changes >= 3
    assert longest > 3 * w.config.exploration.replan_interval_s


def test_a_reused_distance_field_is_the_asking_agents_own(small: dict) -> None:
    """A field from a cell on another agent's map (which may not know the cell's
    surroundings) must not be reused for this agent's map."""
    sim = Simulation(load_config("2", overrides=small), seed=1)
    sim.run(30.0)
    w = sim.world
    rover = w.by_name["ugv1"]
    here = rover.cell(w.building)
    blank = Revision("blank", empty_occupancy(rover.occ.data.shape))
    assert np.isfinite(w.field("ground", blank, here, "ugv2")).sum() == 1
    assert np.isfinite(w.field("ground", rover.occ, here, "ugv1")).sum() > 10


def test_optical_beams_send_at_once_while_the_radios_take_turns(small: dict) -> None:
    """Sections 2.2.2 and 2.3.4: one transmitter per connected group on a radio, but
    directional optical beams do not interfere, so a rover unloading at the base is not
    slowed by the team standing beside it."""
    sim = Simulation(load_config("3", overrides=small), seed=4)
    sim.step()  # the team starts around the base: every channel is one group of four
    w = sim.world
    assert np.count_nonzero(w.rates["optical"]) >= 2
    assert list(w.shares["optical"]) == [1.0] * len(w.agents)
    assert list(w.shares["uhf"]) == pytest.approx([1 / len(w.agents)] * len(w.agents))


@pytest.mark.slow
def test_mapping_first_only_for_rovers_with_no_faster_teammate(small: dict) -> None:
    """Section 2.4.2's "the fastest agents" map first (``grid_first_when_fastest``, off by
    default): with no drone a rover takes unknown floor first; beside a drone it images."""
    from teamsim.behaviour import _mapping_first

    small["exploration"] = {"grid_first_when_fastest": True}
    for case, expect in (("2", True), ("3", False)):
        sim = Simulation(load_config(case, overrides=small), seed=1)
        sim.run(5.0)
        assert _mapping_first(sim.world, sim.world.by_name["ugv1"]) is expect, case
    sim = Simulation(load_config("2", overrides=small), seed=1)
    sim.run()  # once its grid is complete a rover images what is left
    assert not _mapping_first(sim.world, sim.world.by_name["ugv1"])
    assert sim.result()["end_reason"] == "3D map complete"


def test_usage_counts_what_each_channel_carried_where_nothing_else_reached(
    results: dict, small: dict
) -> None:
    """The ablations show that a variant takes away something the baseline used: the
    counters say how often a channel was the only edge, and removing it zeroes its own."""
    used = results["3"]["usage"]
    assert used["status_merges_hf_sole"] > 0, "the rovers leave UHF reach, HF still carries"
    assert used["picture_optical_s"] > 0
    assert used["picture_smoke_s"] <= used["picture_optical_s"]
    assert used["map_merges_uhf_sole_to_base"] <= used["map_merges_uhf_sole"]
    small["disabled_channels"] = ["hf"]
    small["max_time_s"] = 300.0
    without = Simulation(load_config("3", overrides=small), seed=4).run()["usage"]
    assert without["status_merges_hf_sole"] == 0
