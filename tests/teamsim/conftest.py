"""Small configurations so that whole missions run in seconds."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

SMALL: dict[str, Any] = {
    "building": {
        "width_m": 9.0,
        "height_m": 7.0,
        "min_room_width_m": 3.0,
        "max_room_width_m": 4.0,
        "seed": 3,
    },
    "noise_sources": [
        {"x": 7.0, "y": 5.5, "channels": ["hf", "uhf"], "power_w": 1e-5},
        {"x": 2.0, "y": 1.5, "channels": ["optical"], "power_w": 1e-2},
    ],
    "max_time_s": 4000.0,
}


TINY_ROWS = [
    "####################",
    "#.......#..........#",
    "#.......#..........#",
    "#.......l..........#",
    "#.......#..........#",
    "#B.................#",
    "#..................#",
    "####################",
]


@pytest.fixture
def tiny_file(tmp_path: Path) -> Path:
    """A config whose floor is two small rooms (5 m x 2 m), for missions of a second."""
    floor = tmp_path / "tiny_floor.json"
    floor.write_text(json.dumps({"resolution_m": 0.25, "rows": TINY_ROWS}))
    cfg = tmp_path / "tiny.json"
    cfg.write_text(
        json.dumps({"building": {"file": str(floor)}, "noise_sources": [], "max_time_s": 3000.0})
    )
    return cfg


@pytest.fixture
def small() -> dict[str, Any]:
    return json.loads(json.dumps(SMALL))


@pytest.fixture
def small_file(tmp_path: Path, small: dict[str, Any]) -> Path:
    path = tmp_path / "small.json"
    path.write_text(json.dumps(small))
    return path
