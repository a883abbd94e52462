"""The teamsim command line: run, table --json, ablations."""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import pytest

from teamsim.cli import main
from teamsim.metrics import COLUMNS


@pytest.mark.slow
def test_run_writes_metrics_plots_and_a_replay(
    tiny_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    assert (
        main(["run", "--case", "2", "--seed", "1", "--out", str(out), "--config", str(tiny_file)])
        == 0
    )
    printed = json.loads(capsys.readouterr().out)
    assert printed["end_reason"] == "3D map complete"
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["metrics"] == printed["metrics"]
    for name in ("occupancy.png", "imaging.png", "transfer.png", "links.png", "maps.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with gzip.open(out / "replay.jsonl.gz", "rt") as replay:
        frames = [json.loads(line) for line in replay]
    assert frames[0]["time_s"] == 0 and frames[-1]["done"]


@pytest.mark.slow
def test_table_json_has_the_issues_shape_and_the_print_its_intervals(
    tiny_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["table", "--runs", "2", "--json", "--config", str(tiny_file)]) == 0
    obj = json.loads(capsys.readouterr().out)
    assert set(obj) == {"cases", "paper", "orders", "runs"}
    assert set(obj["cases"]) == {"1", "2", "3"} and set(obj["paper"]) == {"1", "2", "3"}
    for case in obj["cases"].values():
        assert set(COLUMNS) <= set(case)
        for c in COLUMNS:  # today's key keeps the mean; the interval sits beside it
            assert case[c] == pytest.approx(sum(case["per_seed"][c]) / 2)
            lo, hi = case[c + "_ci95"]
            assert lo <= case[c] <= hi
        assert case["map_3d_blocks_s"] is not None, "the block model is reported beside"
    assert obj["paper"]["1"]["map_3d_complete_s"] == 3400
    for col in COLUMNS:
        assert 0 <= obj["orders"][col]["held"] <= obj["orders"][col]["of"] == 2
    # the same missions again (computed once per process), printed for a reader
    assert main(["table", "--runs", "2", "--config", str(tiny_file)]) == 0
    out = capsys.readouterr().out
    assert "95% interval" in out and "seeds holding it" in out
    assert "target 25% (goal 15%)" in out and "(target 2 of 2, goal 2)" in out
    assert "cells within 25% of the paper's:" in out
    assert "%  ok" in out or "MISSES target 25%" in out, "each cell's distance and verdict"
    assert "3D map, blocks*" in out and "paper's rule" in out


def test_a_bad_config_file_is_reported(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"cloud": {"instances": "many"}}))
    assert main(["run", "--case", "1", "--config", str(bad)]) == 2
    assert "cloud.instances" in capsys.readouterr().err


@pytest.mark.slow
def test_ablations_show_what_each_channel_buys(
    tiny_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["ablations", "--runs", "1", "--case", "3", "--json", "--config", str(tiny_file)]
    assert main(args) == 0
    obj = json.loads(capsys.readouterr().out)
    variants = obj["variants"]
    assert set(variants) == {
        "baseline",
        "no HF",
        "no UHF",
        "no optical",
        "no mules",
        "jamming",
        "smoke",
        "smoke at base",
        "no skip rule",
    }
    assert variants["baseline"]["map_3d_complete_s"] is not None
    # without optical the pictures still arrive, over WiFi, and later
    assert variants["no optical"]["ended"] == ["3D map complete"]
    slow = variants["no optical"]["all_images_to_base_s"]
    assert slow > variants["baseline"]["all_images_to_base_s"]
    # what each channel's variant takes away was used in the baseline, and is gone
    assert variants["baseline"]["usage"]["picture_optical_s"] > 0
    assert variants["no optical"]["usage"]["picture_optical_s"] == 0
    assert variants["no HF"]["usage"]["status_merges_hf_sole"] == 0
    assert variants["smoke"]["exercise"] == [
        "picture_optical_s",
        "picture_smoke_s",
        "picture_smoke_mb",
    ]
    for name, row in variants.items():
        if name == "baseline":
            continue
        assert row["section"] and row["claim"] and row["metric"] in COLUMNS
        # one seed gives no interval: a difference claim cannot be resolved
        expected = {"later": {"not resolved at this N"}, "completes": {"holds", "does not hold"}}
        assert row["verdict"] in expected[row["expect"]], name


def test_params_lists_every_parameter_with_its_source(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["params", "--json"]) == 0
    obj = json.loads(capsys.readouterr().out)
    rows = {r["parameter"]: r for r in obj["parameters"]}
    assert {r["source"] for r in rows.values()} <= {"paper", "derived", "invented"}
    assert rows["kinds.ugv.camera.data_rate_mbs"]["source"] == "paper"
    assert rows["building.width_m"]["source"] == "derived"
    assert obj["floor_area_m2"] == pytest.approx(150.0)
    assert main(["params"]) == 0
    assert "invented (" in capsys.readouterr().out
