"""The checker core, fed values and times: each kind met and failed, and the edge of each rule."""

from __future__ import annotations

import math

import pytest
from pydantic import ValidationError

from server.objectives.checker import Checker, Status, check_run
from server.objectives.language import OBJECTIVES, parse_objectives
from server.objectives.poses import pose_of
from server.objectives.record import PoseSample, PoseSource, RoverEvent, RunRecord, Uplink
from server.objectives.validate import objective_errors
from server.objectives.yardmap import yard_map
from tests.server.objectives.scripted import yard_document

T0 = 1_800_000_000.0
MINI = yard_map(yard_document("mini"))


def pose(
    t: float,
    x: float,
    y: float,
    theta: float = 0.0,
    source: PoseSource = PoseSource.truth,
    sigma: float = 0.0,
    sigma_theta: float = 0.0,
) -> PoseSample:
    return PoseSample(T0 + t, x, y, theta, source, int(t * 10), sigma, sigma_theta)


def capture(t: float, x: float, y: float, theta: float, camera: str = "front") -> RoverEvent:
    return RoverEvent(T0 + t, f"r1d{int(t)}", "capture", camera=camera, pose=(x, y, theta))


def statuses(
    objectives: list[dict[str, object]],
    *entries: object,
    ended: float | None = 100.0,
    simulated: bool = True,
) -> list[Status]:
    record = RunRecord(1, T0, None if ended is None else T0 + ended, simulated)
    for entry in entries:
        if isinstance(entry, PoseSample):
            record.poses.append(entry)
        elif isinstance(entry, RoverEvent):
            record.events.append(entry)
        else:
            assert isinstance(entry, Uplink)
            record.uplinks.append(entry)
    verdicts = check_run(parse_objectives(objectives), MINI, record, now=T0 + 1000)
    return [v.status for v in verdicts]


def test_reach_needs_the_stay() -> None:
    goal = [{"kind": "reach", "x": 3.0, "y": 1.0, "radius_m": 0.3, "stay_s": 2}]
    inside = [pose(t, 3.0, 1.0) for t in (10, 11, 12.5)]
    assert statuses(goal, *inside) == [Status.met]
    left = [pose(10, 3.0, 1.0), pose(11, 4.0, 1.0), pose(12.5, 3.0, 1.0)]
    assert statuses(goal, *left) == [Status.failed]
    assert statuses(goal, *left, ended=None) == [Status.pending]


def test_an_estimate_counts_only_when_it_holds_inside_by_its_uncertainty() -> None:
    goal = [{"kind": "reach", "x": 3.0, "y": 1.0, "radius_m": 0.3}]
    sure = pose(10, 3.1, 1.0, source=PoseSource.estimate, sigma=0.05)
    unsure = pose(10, 3.1, 1.0, source=PoseSource.estimate, sigma=0.3)
    assert statuses(goal, sure, simulated=False) == [Status.met]
    assert statuses(goal, unsure, simulated=False) == [Status.failed]


def test_the_true_pose_wins_over_the_estimate_on_a_simulated_rover() -> None:
    goal = [{"kind": "reach", "x": 3.0, "y": 1.0, "radius_m": 0.3}]
    estimate = pose(10, 3.0, 1.0, source=PoseSource.estimate)
    truth = pose(10, 1.0, 1.0)
    assert statuses(goal, estimate, truth, simulated=True) == [Status.failed]
    assert statuses(goal, estimate, truth, simulated=False) == [Status.met]


def test_photograph_checks_range_bearing_facing_and_occlusion() -> None:
    goal = [{"kind": "photograph", "landmark": "red-1"}]  # red-1 at (5.75, 1.5)
    assert statuses(goal, capture(5, 4.0, 1.5, 0.0)) == [Status.met]
    assert statuses(goal, capture(5, 4.0, 1.5, math.pi / 2)) == [Status.failed]  # looks north
    assert statuses(goal, capture(5, 1.0, 1.5, 0.0)) == [Status.failed]  # 4.75 m away
    tag = [{"kind": "photograph", "landmark": "tag-0"}]  # on the east wall, facing west
    assert statuses(tag, capture(5, 4.5, 2.75, 0.0)) == [Status.met]
    behind = [{"kind": "photograph", "landmark": "orange-1"}]  # (5.75, 4.0), rock at (3, 4)
    assert statuses(behind, capture(5, 2.2, 4.0, 0.0)) == [Status.failed]
    assert statuses(behind, capture(5, 3.6, 4.0, 0.0)) == [Status.met]


def test_photograph_from_a_yard_camera_and_any_picture() -> None:
    # south-west camera at (0.2, 0.2) heading 45 deg, 70 deg wide: sees cyan-1 (0.25, 1.25)?
    # no (bearing 87 deg); sees red-2 by the west wall? no; yellow-1 far to the north-east: yes
    goal = [{"kind": "photograph", "landmark": "yellow-1", "camera": "south-west"}]
    assert statuses(goal, capture(5, 0, 0, 0, camera="south-west")) == [Status.met]
    assert statuses(goal, capture(5, 4.0, 6.5, 0.0, camera="front")) == [Status.failed]
    anything = [{"kind": "photograph"}]
    assert statuses(anything, capture(5, 0, 0, 0, camera="north-east")) == [Status.met]
    assert statuses(anything) == [Status.failed]


def test_photograph_with_the_true_pose_at_the_capture() -> None:
    goal = [{"kind": "photograph", "landmark": "red-1"}]
    # the rover believes it looks at red-1, the simulator knows it looks north
    truth = pose(4.9, 4.0, 1.5, math.pi / 2)
    assert statuses(goal, truth, capture(5, 4.0, 1.5, 0.0)) == [Status.failed]


def test_photograph_on_a_physical_rover_by_the_estimate_and_its_uncertainty() -> None:
    goal = [{"kind": "photograph", "landmark": "red-1"}]  # red-1 at (5.75, 1.5); 60 deg wide
    # from (4, 1.5) turned 22 deg off red-1: inside the half-width of 30 deg when the rover is
    # sure of its heading, not when its uncertainty (10 deg) could put red-1 outside it
    off = math.radians(22)

    def estimate(sigma_theta: float) -> PoseSample:
        return pose(4.9, 4.0, 1.5, off, PoseSource.estimate, 0.02, sigma_theta)

    sure, unsure = estimate(math.radians(1)), estimate(math.radians(10))
    picture = capture(5, 4.0, 1.5, off)
    assert statuses(goal, sure, picture, simulated=False) == [Status.met]
    assert statuses(goal, unsure, picture, simulated=False) == [Status.failed]
    # a true pose recorded on a physical rover is not trusted: the estimate decides
    truth_north = pose(4.95, 4.0, 1.5, math.pi / 2)
    assert statuses(goal, sure, truth_north, picture, simulated=False) == [Status.met]
    assert statuses(goal, sure, truth_north, picture, simulated=True) == [Status.failed]


def test_waypoints_in_order() -> None:
    goal = [{"kind": "waypoints", "points": [[2, 1], [3, 1]], "radius_m": 0.2}]
    assert statuses(goal, pose(1, 2, 1), pose(2, 3, 1)) == [Status.met]
    assert statuses(goal, pose(1, 3, 1), pose(2, 2, 1)) == [Status.failed]


def test_within_seconds_and_uplinks() -> None:
    reach = {"kind": "reach", "x": 3.0, "y": 1.0, "radius_m": 0.3}
    seconds = [reach, {"kind": "within", "seconds": 60}]
    assert statuses(seconds, pose(30, 3, 1)) == [Status.met, Status.met]
    assert statuses(seconds, pose(90, 3, 1)) == [Status.met, Status.failed]
    assert statuses(seconds, ended=None) == [Status.pending, Status.failed]  # now is past 60 s
    uplinks = [reach, {"kind": "within", "uplinks": 1}]
    ups = [Uplink(T0 + n, f"r1u{n}", "/cmd_vel") for n in (1, 40)]
    assert statuses(uplinks, ups[0], pose(30, 3, 1), ups[1]) == [Status.met, Status.met]
    assert statuses(uplinks, *ups, pose(50, 3, 1)) == [Status.met, Status.failed]


def test_max_scripts_counts_scripts_only() -> None:
    goal = [{"kind": "reach", "x": 3.0, "y": 1.0}, {"kind": "max_scripts", "count": 1}]
    script = [Uplink(T0 + n, f"r1u{n}", "/marsyard/script") for n in (1, 2)]
    teleop = Uplink(T0 + 3, "r1u3", "/cmd_vel")
    assert statuses(goal, script[0], teleop, pose(30, 3, 1)) == [Status.met, Status.met]
    assert statuses(goal, *script, pose(30, 3, 1)) == [Status.met, Status.failed]


def test_no_collision_from_the_true_pose_and_from_the_rovers_report() -> None:
    goal = [{"kind": "no_collision"}]
    assert statuses(goal, pose(1, 1, 1), pose(2, 2, 2)) == [Status.met]
    assert statuses(goal, pose(1, 2.6, 4.0)) == [Status.failed]  # 0.1 m from the rock
    blocked = RoverEvent(T0 + 5, "r1d5", "step_failed", "blocked: the rover hit an obstacle")
    assert statuses(goal, blocked) == [Status.failed]
    assert statuses(goal, pose(1, 1, 1), ended=None) == [Status.pending]


def test_a_decided_verdict_names_when_and_its_evidence() -> None:
    objectives = parse_objectives([{"kind": "reach", "x": 3.0, "y": 1.0, "radius_m": 0.3}])
    checker = Checker(objectives, MINI, started=T0, pose_source=PoseSource.truth)
    checker.feed(pose(1, 1, 1))
    assert checker.verdicts[0].status is Status.pending
    checker.feed(pose(7, 3, 1))
    checker.feed(pose(8, 1, 1))  # leaving afterwards changes nothing
    checker.finish(T0 + 10)
    verdict = checker.verdicts[0]
    assert (verdict.status, verdict.at, verdict.evidence) == (Status.met, T0 + 7, ["pose:70"])


def test_the_language_names_the_field_that_is_wrong() -> None:
    with pytest.raises(ValidationError) as wrong_type:
        OBJECTIVES.validate_python([{"kind": "within", "seconds": "soon"}])
    assert wrong_type.value.errors()[0]["loc"] == (0, "within", "seconds")
    with pytest.raises(ValidationError) as unknown:
        OBJECTIVES.validate_python([{"kind": "teleport"}])
    assert "kind" in str(unknown.value) or unknown.value.errors()[0]["type"] == "union_tag_invalid"
    with pytest.raises(ValidationError, match="exactly one region"):
        OBJECTIVES.validate_python([{"kind": "reach", "landmark": "red-1", "x": 1, "y": 1}])


def test_objectives_are_checked_against_the_yard_and_the_kind() -> None:
    objectives = parse_objectives(
        [
            {"kind": "photograph", "landmark": "purple-9"},
            {"kind": "waypoints", "points": [[1, 1], [7, 1]]},
            {"kind": "reach", "x": 3, "y": 1},
        ]
    )
    errors = objective_errors(objectives, MINI, "script")
    assert [e["loc"] for e in errors] == [
        ["body", "objectives", 0, "landmark"],
        ["body", "objectives", 1, "points"],
    ]
    assert "outside yard mini" in errors[1]["msg"]
    teamsim = objective_errors(parse_objectives([{"kind": "photograph"}]), MINI, "teamsim")
    assert teamsim[0]["loc"] == ["body", "objectives", 0, "kind"]


def test_poses_from_telemetry_frames() -> None:
    quarter = {"x": 0, "y": 0, "z": math.sin(math.pi / 4), "w": math.cos(math.pi / 4)}
    covariance = [0.0] * 36
    covariance[0], covariance[7], covariance[35] = 0.04, 0.01, 0.0025
    estimate = {
        "pose": {
            "pose": {"position": {"x": 1, "y": 2, "z": 0}, "orientation": quarter},
            "covariance": covariance,
        }
    }
    x, y, theta, sigma_xy, sigma_theta = pose_of("/localization/pose", estimate) or (0,) * 5
    assert (x, y) == (1, 2) and theta == pytest.approx(math.pi / 2)
    assert sigma_xy == pytest.approx(0.2) and sigma_theta == pytest.approx(0.05)
    truth = {"header": {}, "pose": {"position": {"x": 3, "y": 4, "z": 0}, "orientation": quarter}}
    assert pose_of("/sim/ground_truth", truth) == pytest.approx((3, 4, math.pi / 2, 0, 0))
    assert pose_of("/odom", {"pose": "nonsense"}) is None
