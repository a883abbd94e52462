"""Every parameter has a recorded source; the floor's size follows eq. 2.5."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from teamsim.building import load
from teamsim.config import default_dict, load_config
from teamsim.provenance import SOURCES, exploration_rate, floor_area_m2, leaves, provenance


def test_every_default_parameter_says_where_it_comes_from() -> None:
    rows = provenance(default_dict())
    unlisted = [r["parameter"] for r in rows if r["source"] == "unlisted"]
    assert not unlisted, f"no source recorded for {unlisted}"
    stale = set(SOURCES) - {path for path, _ in leaves(default_dict())}
    assert not stale, f"sources for parameters that no longer exist: {stale}"


def test_eq_2_4_with_table_2_5() -> None:
    assert exploration_rate(0.3, 1.0, math.pi / 2) == pytest.approx(0.075)
    assert exploration_rate(0.3, 1.0, math.pi / 4) == pytest.approx(0.0375)
    assert exploration_rate(1.0, 5.0, math.pi / 2) == pytest.approx(1.25)
    assert floor_area_m2() == pytest.approx(150.0)


def test_the_default_floor_has_the_derived_area() -> None:
    cfg = load_config("1")
    b = load(cfg.building, 10)
    reachable = float(b.reachable().sum()) * cfg.building.resolution_m**2
    assert reachable == pytest.approx(floor_area_m2(), rel=0.02)


def test_the_table_2_5_values_are_the_defaults() -> None:
    cfg = load_config("3")
    ugv, uav = cfg.kinds["ugv"], cfg.kinds["uav"]
    assert ugv.locomotion.speed_mps == 0.3 and uav.locomotion.speed_mps == 1.0
    assert ugv.ranger is not None and ugv.camera is not None and uav.ranger is not None
    assert (ugv.ranger.range_m, ugv.camera.range_m, uav.ranger.range_m) == (1.0, 1.0, 5.0)
    assert ugv.camera.fov_rad == pytest.approx(math.pi / 4)
    assert ugv.ranger.fov_rad == pytest.approx(math.pi / 2) == uav.ranger.fov_rad


def test_the_docs_list_every_parameter_with_its_source() -> None:
    """docs/teamsim.md carries the provenance table (``teamsim params``), row for row."""
    docs = (Path(__file__).resolve().parents[2] / "docs" / "teamsim.md").read_text()
    for row in provenance(default_dict()):
        line = f"| `{row['parameter']}` |"
        assert line in docs, f"{row['parameter']} missing from docs/teamsim.md"
        mine = next(ln for ln in docs.splitlines() if ln.startswith(line))
        assert f"| {row['source']} |" in mine, f"{row['parameter']}: source differs"
