"""The teamsim command line: run, table --json, ablations."""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import pytest

from teamsim.cli import main
from teamsim.metrics import COLUMNS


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


def test_table_json_has_the_issues_shape(
    tiny_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["table", "--runs", "1", "--json", "--config", str(tiny_file)]) == 0
    obj = json.loads(capsys.readouterr().out)
    assert set(obj) == {"cases", "paper"}
    assert set(obj["cases"]) == {"1", "2", "3"} and set(obj["paper"]) == {"1", "2", "3"}
    for case in obj["cases"].values():
        assert set(COLUMNS) <= set(case)
        assert all(isinstance(case[c], float) for c in COLUMNS)
    assert obj["paper"]["1"]["map_3d_complete_s"] == 3400


def test_a_bad_config_file_is_reported(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"cloud": {"instances": "many"}}))
    assert main(["run", "--case", "1", "--config", str(bad)]) == 2
    assert "cloud.instances" in capsys.readouterr().err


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
        "jamming",
        "smoke",
        "no skip rule",
    }
    assert variants["baseline"]["map_3d_complete_s"] is not None
    assert variants["no optical"]["first_images_to_base_s"] is None, "pictures need optical"
    assert variants["no optical"]["ended"] != ["3D map complete"]
