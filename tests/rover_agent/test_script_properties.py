"""Properties of the parser over many programs and arbitrary text (hypothesis)."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rover_agent.script import (
    Back,
    Capture,
    Face,
    Forward,
    Goto,
    Program,
    Repeat,
    Scan,
    ScriptError,
    ScriptLimits,
    Speed,
    Statement,
    Turn,
    Wait,
    parse_script,
)

LIMITS = ScriptLimits()
# the format round trip is about syntax: allow any expansion size
ROOMY = ScriptLimits(max_steps=10**12)


def _number(low: float, high: float, exclude_low: bool = False) -> st.SearchStrategy[float]:
    return st.floats(low, high, exclude_min=exclude_low, allow_nan=False, allow_infinity=False)


CAMERA = st.from_regex(r"[A-Za-z][A-Za-z0-9_\-]{0,20}", fullmatch=True)
OPERATIONS: st.SearchStrategy[Statement] = st.one_of(
    _number(0, LIMITS.max_distance_m, True).map(Forward),
    _number(0, LIMITS.max_distance_m, True).map(Back),
    _number(-LIMITS.max_turn_deg, LIMITS.max_turn_deg).map(Turn),
    st.builds(
        Goto,
        _number(-LIMITS.max_coordinate_m, LIMITS.max_coordinate_m),
        _number(-LIMITS.max_coordinate_m, LIMITS.max_coordinate_m),
    ),
    _number(-360, 360).map(Face),
    _number(0, LIMITS.max_speed_mps, True).map(Speed),
    _number(0, LIMITS.max_wait_s).map(Wait),
    st.one_of(st.none(), CAMERA).map(Capture),
    st.just(Scan()),
)


def statements(depth: int) -> st.SearchStrategy[Statement]:
    if depth == 0:
        return OPERATIONS
    inner = st.lists(statements(depth - 1), max_size=4).map(tuple)
    return st.one_of(OPERATIONS, st.builds(Repeat, st.integers(0, LIMITS.max_repeat), inner))


PROGRAMS = st.lists(statements(LIMITS.max_nesting), min_size=1, max_size=8).map(
    lambda body: Program(tuple(body))
)


@pytest.mark.slow
@settings(max_examples=150, deadline=None)
@given(PROGRAMS)
def test_any_program_printed_back_parses_to_the_same_program(program: Program) -> None:
    text = program.format()
    parsed = parse_script(text, ROOMY)
    assert parsed == program
    assert parsed.format() == text


@settings(max_examples=100, deadline=None)
@given(PROGRAMS.filter(lambda p: p.step_count() <= 2000))
def test_expansion_length_is_the_counted_size(program: Program) -> None:
    steps = parse_script(program.format(), ROOMY).expand()
    assert len(steps) == program.step_count()
    assert [s.index for s in steps] == list(range(len(steps)))
    assert all(s.line >= 1 for s in steps)


WORDS = st.sampled_from(
    [
        "forward",
        "back",
        "turn",
        "goto",
        "face",
        "speed",
        "wait",
        "capture",
        "scan",
        "repeat",
        "forwrd",
        "{",
        "}",
        "#",
        "1",
        "-2.5",
        "1e999",
        "nan",
        "x",
        "0",
        "1001",
        "\n",
        "\r\n",
        " ",
        "\t",
        "é",
        "\x00",
        ".",
        "+",
        "-",
    ]
)
GRAMMARISH = st.lists(WORDS, max_size=120).map(" ".join)


def _check_text(text: str) -> None:
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    try:
        program = parse_script(text)
    except ScriptError as error:
        assert error.issues
        for issue in error.issues:
            assert 1 <= issue.line <= len(lines)
            assert 1 <= issue.column <= len(lines[issue.line - 1]) + 1
            assert issue.message
        return
    assert parse_script(program.format()) == program


@settings(max_examples=300, deadline=None)
@given(st.text(max_size=200))
def test_arbitrary_text_parses_or_raises_script_error_only(text: str) -> None:
    _check_text(text)


@settings(max_examples=300, deadline=None)
@given(GRAMMARISH)
def test_near_miss_scripts_parse_or_raise_script_error_only(text: str) -> None:
    _check_text(text)
