"""Yards: the shipped ones keep the contract; bad files name the file and the field."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from localization.yard import (
    SphereLandmark,
    TagLandmark,
    YardError,
    load_yard,
    shipped_yard_names,
)


def test_the_shipped_yards_are_mini_and_main():
    assert {"mini", "main"} <= set(shipped_yard_names())


@pytest.mark.parametrize("name", ["mini", "main"])
def test_a_shipped_yard_has_what_the_server_and_simulator_need(name: str):
    yard = load_yard(name)
    assert yard.name == name and yard.kind == "virtual" and yard.title
    assert len(yard.landmarks) >= 6
    assert len(yard.spheres()) >= 6 and len(yard.tags()) >= 6
    assert "lap" in yard.paths and len(yard.paths) >= 3
    width, height = yard.size
    for lm in yard.landmarks:
        assert 0 <= lm.x <= width and 0 <= lm.y <= height
    assert all(isinstance(lm, SphereLandmark | TagLandmark) for lm in yard.landmarks)


def test_sizes_match_a_classroom_and_the_hall():
    assert max(load_yard("mini").size) < 10
    assert load_yard("main").size == pytest.approx((15.0, 15.0), abs=1.0)


@pytest.mark.parametrize("name", ["mini", "main"])
def test_to_dict_gives_the_document_back(name: str, tmp_path: Path):
    yard = load_yard(name)
    document = yard.to_dict()
    path = tmp_path / "copy.json"
    path.write_text(json.dumps(document))
    assert load_yard(path) == yard
    assert json.loads(json.dumps(document)) == document


def _write(tmp_path: Path, document: dict) -> Path:
    path = tmp_path / "broken.json"
    path.write_text(json.dumps(document))
    return path


@pytest.mark.parametrize(
    ("breaks", "field"),
    [
        (lambda d: d.pop("size"), "size"),
        (lambda d: d["landmarks"][2].pop("diameter"), "landmarks[2].diameter"),
        (lambda d: d["landmarks"][0].update(x="east"), "landmarks[0].x"),
        (lambda d: d["landmarks"][12].update(tag_id=9999), "landmarks[12].tag_id"),
        (lambda d: d["start"].pop("heading_deg"), "start.heading_deg"),
        (lambda d: d["paths"].update(lap=[[1, 1]]), "paths.lap"),
        (lambda d: d.update(kind="imaginary"), "kind"),
        (lambda d: d["obstacles"][0].pop("height"), "obstacles[0].height"),
    ],
)
def test_a_wrong_or_missing_field_names_the_file_and_the_field(tmp_path, breaks, field):
    document = load_yard("mini").to_dict()
    breaks(document)
    path = _write(tmp_path, document)
    with pytest.raises(YardError) as raised:
        load_yard(path)
    assert str(path) in str(raised.value) and field in str(raised.value)


def test_an_unknown_name_lists_the_shipped_yards():
    with pytest.raises(YardError, match="mini"):
        load_yard("no-such-yard")


def test_invalid_json_names_the_file(tmp_path: Path):
    path = tmp_path / "bad.json"
    path.write_text("{")
    with pytest.raises(YardError, match=r"bad\.json"):
        load_yard(path)


@pytest.mark.parametrize("name", ["mini", "main"])
def test_every_shipped_path_is_drivable_without_collisions(name: str):
    from localization.odometry import WheelGeometry
    from localization.sim import BodyParams, DiffDriveBody, PathFollower, path_start_pose
    from localization.sim.drive import FollowerParams

    yard = load_yard(name)
    for path, points in yard.paths.items():
        body = DiffDriveBody(yard, BodyParams(), path_start_pose(points), seed=1)
        follower = PathFollower(points, 1, WheelGeometry(), FollowerParams())
        collisions = steps = 0
        while (command := follower.command(body.pose)) is not None and steps < 5000:
            collisions += body.step(command[0], command[1], 0.1).collided
            steps += 1
        assert steps < 5000 and collisions == 0, path
