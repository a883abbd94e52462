"""``teamsim tail``: where one run's time goes before its occupancy grid is complete."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from teamsim.cli import main
from teamsim.config import load_config
from teamsim.simulation import Simulation
from teamsim.tail import analyse
from tests.teamsim.conftest import SMALL

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def small_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("tail") / "small.json"
    path.write_text(json.dumps(SMALL))
    return path


@pytest.fixture(scope="module")
def report(small_path: Path) -> dict:
    """One run of case 1 on the small floor, analysed once for the tests below."""
    return analyse(load_config("1", path=str(small_path)), seed=2, window_s=200.0)


def test_watching_a_run_changes_nothing_in_it(small_path: Path, report: dict) -> None:
    cfg = load_config("1", path=str(small_path))
    assert report["milestones"] == Simulation(cfg, 2).run()["metrics"]


def test_every_second_and_metre_before_the_grid_is_accounted_for(
    small_path: Path, report: dict
) -> None:
    grid = report["milestones"]["occupancy_grid_s"]
    lo, hi = report["window_s"]
    assert hi == grid and lo == grid - 200.0
    speed = load_config("1", path=str(small_path)).kinds["ugv"].locomotion.speed_mps
    for name, length in (("all", grid), ("window", 200.0)):
        p = report["rovers"]["ugv1"][name]
        assert sum(p["seconds"].values()) == pytest.approx(length)
        assert 0 < p["metres"] <= length * speed * 1.06  # speed jitter is +-5 %
        assert p["far_goal_metres"] <= p["goal_metres"] <= p["metres"] + 0.1
        assert p["far_goal_new_cells"] <= p["goal_new_cells"]
        assert 0 <= p["productive_share"] <= 1 and 0 <= p["uhf_to_base_share"] <= 1
    whole, tail = report["rovers"]["ugv1"]["all"], report["rovers"]["ugv1"]["window"]
    assert tail["goals"] <= whole["goals"] and tail["metres"] <= whole["metres"]


def test_the_base_learns_the_grid_no_sooner_than_the_rover_that_maps_it(report: dict) -> None:
    reached = report["grid_reached_s"]
    assert reached["rover_own"] <= reached["base"] == report["milestones"]["occupancy_grid_s"]


def test_the_last_cells_are_those_after_the_late_share_and_by_the_grid(report: dict) -> None:
    late = report["late_cells"]
    assert late["cells"] > 0 and late["patches"] >= 1
    big = late["largest"]
    assert big["cells"] <= late["cells"]
    assert late["after_s"] < big["mapped_from_s"] <= big["mapped_by_s"]
    assert big["mapped_by_s"] <= report["milestones"]["occupancy_grid_s"]
    assert big["x_m"][0] <= big["x_m"][1] and big["y_m"][0] <= big["y_m"][1]


def test_the_command_prints_json_and_names_a_bad_window(
    tiny_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["tail", "--case", "1", "--seed", "2", "--config", str(tiny_file)]
    assert main([*args, "--window", "100", "--json"]) == 0
    obj = json.loads(capsys.readouterr().out)
    assert set(obj) >= {"milestones", "grid_reached_s", "rovers", "late_cells"}
    assert main(args) == 0
    assert "goals" in capsys.readouterr().out
    assert main([*args, "--window", "0"]) == 2
    assert "window_s" in capsys.readouterr().err
