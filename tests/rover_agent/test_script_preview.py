"""The expected path of a script, checked against geometry done by hand."""

from __future__ import annotations

import cmath
import itertools
import math
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rover_agent.script import PreviewParams, first_problem, parse_script, preview


def yard(obstacles: list[list[list[float]]] | None = None) -> dict[str, Any]:
    """A 6 m x 8 m yard document, as DESIGN.md shapes it, with the given obstacle polygons."""
    return {
        "name": "test",
        "kind": "virtual",
        "title": "Test yard",
        "size": [6.0, 8.0],
        "walls": [[[0, 0], [6, 0], [6, 8], [0, 8], [0, 0]]],
        "obstacles": [{"polygon": p, "height": 0.3} for p in obstacles or []],
        "landmarks": [],
        "start": {"x": 1.0, "y": 1.0, "heading_deg": 0.0},
        "paths": {},
    }


POINT = PreviewParams(rover_radius_m=0.0)


def path(text: str, start: tuple[float, float, float] | None = None, **params: float) -> list:
    return preview(parse_script(text), yard(), start, PreviewParams(**params))


def test_a_square_returns_to_its_start_through_its_corners() -> None:
    points = path("speed 0.5\nrepeat 4 {\n  forward 2\n  turn 90\n}", (1.0, 1.0, 0.0))
    end = points[-1]
    assert (end.x, end.y, end.heading_deg) == pytest.approx((1.0, 1.0, 0.0), abs=1e-9)
    corners = [(p.x, p.y) for p in points if p.step in (1, 3, 5, 7)]
    for corner in [(3.0, 1.0), (3.0, 3.0), (1.0, 3.0), (1.0, 1.0)]:
        assert any(math.dist(corner, c) < 1e-9 for c in corners)
    # 8 m at 0.5 m/s and 360 degrees at 45 degrees/s
    assert end.t == pytest.approx(8 / 0.5 + 360 / 45)
    assert all(p.ok for p in points)


def test_goto_turns_towards_its_point_and_ends_on_it() -> None:
    points = path("goto 4 5", (1.0, 1.0, 0.0))
    end = points[-1]
    assert (end.x, end.y) == (4.0, 5.0)
    bearing = math.degrees(math.atan2(4, 3))
    assert end.heading_deg == pytest.approx(bearing)
    assert end.t == pytest.approx(bearing / 45 + 5 / 0.2)
    assert {p.line for p in points[1:]} == {1}


def test_goto_to_where_the_rover_stands_does_not_move() -> None:
    end = path("goto 1 1", (1.0, 1.0, 30.0))[-1]
    assert (end.x, end.y, end.heading_deg, end.t) == (1.0, 1.0, 30.0, 0.0)


def test_face_turns_the_shorter_way_to_an_absolute_heading() -> None:
    points = path("face -170", (2.0, 2.0, 170.0))
    assert points[-1].heading_deg == pytest.approx(-170.0)
    assert points[-1].t == pytest.approx(20 / 45)  # +20 degrees, not -340


def test_turn_is_relative_left_positive_and_wraps() -> None:
    points = path("turn 270\nturn -45", (2.0, 2.0, 0.0))
    assert [p.heading_deg for p in points[1:]] == pytest.approx([-90.0, -135.0])
    assert points[-1].t == pytest.approx(315 / 45)


def test_back_drives_backwards_without_turning() -> None:
    end = path("back 1.5", (2.0, 3.0, 90.0))[-1]
    assert (end.x, end.y, end.heading_deg) == pytest.approx((2.0, 1.5, 90.0))


def test_speed_wait_capture_and_scan_take_time_in_place() -> None:
    points = path("speed 0.1\nforward 1\nwait 4\ncapture\nscan", (2.0, 2.0, 0.0), capture_s=2.0)
    end = points[-1]
    assert (end.x, end.y, end.heading_deg) == pytest.approx((3.0, 2.0, 0.0))
    assert end.t == pytest.approx(1 / 0.1 + 4 + 2 + 360 / 45)
    assert {p.step for p in points} == {-1, 0, 1, 2, 3, 4}  # every step has a point


def test_points_along_a_move_are_at_most_sample_apart() -> None:
    points = path("forward 1.05", (1.0, 1.0, 0.0), sample_m=0.1)
    gaps = [math.dist((a.x, a.y), (b.x, b.y)) for a, b in itertools.pairwise(points)]
    assert max(gaps) <= 0.1 + 1e-12
    assert len(points) == 1 + 11


def test_leaving_the_yard_is_flagged_from_where_the_body_crosses_the_edge() -> None:
    points = path("forward 2", (1.0, 4.0, 180.0), sample_m=0.05, rover_radius_m=0.15)
    problem = first_problem(points)
    assert problem is not None and problem.outside and not problem.in_obstacle
    assert problem.x < 0.15 <= problem.x + 0.05 + 1e-9
    assert all(p.ok for p in points if p.x >= 0.15 + 1e-9)


def test_entering_an_obstacle_is_flagged() -> None:
    box = [[2.0, 0.5], [3.0, 0.5], [3.0, 1.5], [2.0, 1.5]]
    points = preview(parse_script("forward 3"), yard([box]), (0.5, 1.0, 0.0), POINT)
    hits = [p for p in points if p.in_obstacle]
    assert hits and min(p.x for p in hits) == pytest.approx(2.0, abs=0.1)
    assert all(not p.in_obstacle for p in points if p.x < 2.0 - 1e-9)


def test_the_rover_radius_flags_a_near_miss() -> None:
    box = [[2.0, 1.1], [3.0, 1.1], [3.0, 2.0], [2.0, 2.0]]
    program = parse_script("forward 3")
    assert all(p.ok for p in preview(program, yard([box]), (0.5, 1.0, 0.0), POINT))
    wide = PreviewParams(rover_radius_m=0.15)
    assert first_problem(preview(program, yard([box]), (0.5, 1.0, 0.0), wide)) is not None


def test_a_thin_obstacle_between_two_samples_is_still_found() -> None:
    wall = [[1.52, 0.0], [1.53, 0.0], [1.53, 3.0], [1.52, 3.0]]
    coarse = PreviewParams(rover_radius_m=0.0, sample_m=1.0)
    points = preview(parse_script("forward 2"), yard([wall]), (1.0, 1.0, 0.0), coarse)
    assert [p.in_obstacle for p in points] == [False, True, False]


def test_the_start_defaults_to_the_yards_start() -> None:
    points = preview(parse_script("forward 1"), yard(), None, POINT)
    assert (points[0].x, points[0].y, points[0].step, points[0].line) == (1.0, 1.0, -1, 0)
    assert (points[-1].x, points[-1].y) == pytest.approx((2.0, 1.0))
    assert points[-1].to_dict()["line"] == 1


def test_a_parsed_yard_gives_the_same_preview_as_its_document() -> None:
    yard_module = pytest.importorskip(
        "localization.yard", reason="localization.yard (another engineer's) is not there yet"
    )
    mini = yard_module.load_yard("mini")
    program = parse_script("repeat 4 { forward 2\nturn 90 }\ngoto 3 4")
    assert preview(program, mini) == preview(program, mini.to_dict())


def test_preview_refuses_parameters_that_would_never_finish() -> None:
    from rover_agent.script import Program, Speed

    with pytest.raises(ValueError, match="speed_mps"):
        PreviewParams(speed_mps=0.0)
    with pytest.raises(ValueError, match="speed must be positive"):
        preview(Program((Speed(0.0),)), yard(), None, POINT)


MOVES = st.one_of(
    st.builds(lambda d: (f"forward {d}", d, 0.0), st.integers(1, 30).map(lambda n: n / 10)),
    st.builds(lambda d: (f"back {d}", -d, 0.0), st.integers(1, 30).map(lambda n: n / 10)),
    st.builds(lambda a: (f"turn {a}", 0.0, float(a)), st.integers(-720, 720)),
)


@settings(max_examples=60, deadline=None)
@given(st.lists(MOVES, min_size=1, max_size=12))
def test_the_end_pose_matches_an_independent_integration(moves: list) -> None:
    # position as a complex number, heading as a unit rotation: no shared code with preview
    position, heading = complex(3, 4), 0.0
    for _, distance, angle in moves:
        heading += angle
        position += distance * cmath.exp(1j * math.radians(heading - angle))
    text = "\n".join(line for line, _, _ in moves)
    end = preview(parse_script(text), yard(), (3.0, 4.0, 0.0), POINT)[-1]
    assert (end.x, end.y) == pytest.approx((position.real, position.imag), abs=1e-9)
    assert math.cos(math.radians(end.heading_deg - heading)) == pytest.approx(1.0)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 60), st.integers(0, 80), st.integers(-180, 180))
def test_goto_always_ends_on_its_point(x10: int, y10: int, heading: int) -> None:
    x, y = x10 / 10, y10 / 10
    end = preview(parse_script(f"goto {x} {y}\nturn 30"), yard(), (3.0, 4.0, heading), POINT)[-1]
    assert (end.x, end.y) == (x, y)
