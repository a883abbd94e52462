"""The script language as a student writes it: every operation, comments, layout, nesting."""

from __future__ import annotations

import pytest

from rover_agent.script import (
    Back,
    Capture,
    Face,
    Forward,
    Goto,
    Program,
    Repeat,
    Scan,
    ScriptLimits,
    Speed,
    Turn,
    Wait,
    parse_script,
)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("forward 1.5", Forward(1.5)),
        ("back 0.25", Back(0.25)),
        ("turn 90", Turn(90.0)),
        ("turn -45.5", Turn(-45.5)),
        ("goto 2 -3.5", Goto(2.0, -3.5)),
        ("face -90", Face(-90.0)),
        ("speed 0.3", Speed(0.3)),
        ("wait 5", Wait(5.0)),
        ("wait 0", Wait(0.0)),
        ("capture", Capture(None)),
        ("capture front", Capture("front")),
        ("capture north-east", Capture("north-east")),
        ("scan", Scan()),
        ("forward .5", Forward(0.5)),
        ("forward 2.", Forward(2.0)),
        ("forward +1", Forward(1.0)),
        ("turn 1e1", Turn(10.0)),
        ("FORWARD 1", Forward(1.0)),
        ("Turn 30", Turn(30.0)),
    ],
)
def test_each_operation_parses_to_its_typed_form(text: str, expected: object) -> None:
    program = parse_script(text)
    assert program.body == (expected,)
    assert program.body[0].line == 1
    assert program.body[0].column == 1


def test_comments_blank_lines_and_indentation_are_ignored_but_lines_are_kept() -> None:
    text = "# a square\n\n   forward 1   # first side\n\t# only a comment\nturn 90#no space\n\n"
    program = parse_script(text)
    assert program.body == (Forward(1.0), Turn(90.0))
    assert [(s.line, s.column) for s in program.body] == [(3, 4), (5, 1)]
    assert program.source == text


def test_windows_and_old_mac_line_endings_number_lines_like_an_editor() -> None:
    program = parse_script("forward 1\r\nturn 90\rscan\n")
    assert [s.line for s in program.body] == [1, 2, 3]


@pytest.mark.parametrize(
    "text",
    [
        "repeat 4 {\n  forward 1\n  turn 90\n}\n",
        "repeat 4\n{\n  forward 1\n  turn 90\n}\n",
        "repeat 4\n\n# the body\n{\nforward 1\nturn 90 }",
        "repeat 4 { forward 1\nturn 90 }",
        "repeat 4{\nforward 1\nturn 90\n}",
    ],
)
def test_braces_on_the_same_line_or_their_own(text: str) -> None:
    assert parse_script(text).body == (Repeat(4, (Forward(1.0), Turn(90.0))),)


def test_nested_repeats_expand_in_order_with_source_lines() -> None:
    text = "repeat 2 {\n  repeat 3 { forward 1 }\n  turn 90\n}\nscan\n"
    program = parse_script(text)
    assert program.body == (Repeat(2, (Repeat(3, (Forward(1.0),)), Turn(90.0))), Scan())
    steps = program.expand()
    assert [s.op for s in steps] == ["forward"] * 3 + ["turn"] + ["forward"] * 3 + ["turn", "scan"]
    assert [s.line for s in steps] == [2, 2, 2, 3, 2, 2, 2, 3, 5]
    assert [s.index for s in steps] == list(range(9))
    assert program.step_count() == 9


def test_repeat_zero_and_an_empty_body_are_allowed_and_expand_to_nothing() -> None:
    program = parse_script("repeat 0 { forward 1 }\nrepeat 3 {\n}\nscan")
    assert [s.op for s in program.expand()] == ["scan"]


def test_steps_carry_arguments_in_script_units() -> None:
    steps = parse_script("goto 1 -2\ncapture mast\nspeed 0.5").expand()
    assert [(s.op, s.args, s.camera) for s in steps] == [
        ("goto", (1.0, -2.0), ""),
        ("capture", (), "mast"),
        ("speed", (0.5,), ""),
    ]


def test_limits_at_their_bounds_are_accepted() -> None:
    limits = ScriptLimits(max_distance_m=2.0, max_speed_mps=0.5, max_repeat=3, max_nesting=2)
    text = "speed 0.5\nforward 2\nback 2\nrepeat 3 { repeat 3 { scan } }"
    assert parse_script(text, limits).step_count() == 12


def test_format_gives_canonical_text_that_parses_back() -> None:
    text = "speed 0.2\nREPEAT 2\n{\n   forward 1.50 # x\n   repeat 1 { capture }\n}\nface -0.25\n"
    program = parse_script(text)
    canonical = program.format()
    assert canonical == (
        "speed 0.2\nrepeat 2 {\n  forward 1.5\n  repeat 1 {\n    capture\n  }\n}\nface -0.25\n"
    )
    assert parse_script(canonical) == program


def test_relined_program_points_at_the_lines_of_its_canonical_text() -> None:
    built = Program((Repeat(2, (Forward(1.0), Turn(90.0))), Scan()))
    relined = built.relined()
    assert relined == built
    assert relined.source == built.format()
    assert [s.line for s in relined.expand()] == [2, 3, 2, 3, 5]
    assert [s.line for s in parse_script(relined.source).expand()] == [2, 3, 2, 3, 5]
