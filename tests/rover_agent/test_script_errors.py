"""Every kind of error, with the line and column a student is shown, and recovery after it."""

from __future__ import annotations

import pytest

from rover_agent.script import ScriptError, ScriptIssue, ScriptLimits, parse_script, suggest


def issues(text: str, limits: ScriptLimits | None = None) -> list[tuple[int, int, str]]:
    with pytest.raises(ScriptError) as caught:
        parse_script(text, limits)
    return [(i.line, i.column, i.message) for i in caught.value.issues]


def only(text: str, limits: ScriptLimits | None = None) -> tuple[int, int, str]:
    found = issues(text, limits)
    assert len(found) == 1, found
    return found[0]


@pytest.mark.parametrize(
    ("typo", "nearest"),
    [
        ("forwrd", "forward"),
        ("trun", "turn"),
        ("repaet", "repeat"),
        ("Captur", "capture"),
        ("scna", "scan"),
        ("bakc", "back"),
        ("got", "goto"),
        ("spede", "speed"),
        ("drive", "forward"),
        ("photo", "capture"),
        ("Loop", "repeat"),
        ("pause", "wait"),
    ],
)
def test_a_misspelt_operation_suggests_the_nearest(typo: str, nearest: str) -> None:
    assert suggest(typo) == nearest
    line, column, message = only(f"scan\n  {typo} 1\n")
    assert (line, column) == (2, 3)
    assert message == f"unknown operation '{typo}'; did you mean '{nearest}'?"


def test_turning_right_is_explained() -> None:
    message = only("right 90")[2]
    assert message == (
        "unknown operation 'right'; did you mean 'turn'? (left is positive: 'turn -90' turns right)"
    )


def test_an_unknown_word_far_from_any_operation_lists_them() -> None:
    line, column, message = only("fly 3")
    assert (line, column) == (1, 1)
    assert message.startswith("unknown operation 'fly'; operations: forward, back, turn")


@pytest.mark.parametrize(
    ("text", "column", "fragment"),
    [
        ("10 forward", 1, "expected an operation, found the number '10'"),
        ("@home", 1, "unknown operation '@home'"),
        ("forward", 8, "'forward' needs a distance in metres, e.g. 'forward 1.5'"),
        ("goto 1", 7, "'goto' needs a y coordinate in metres"),
        ("turn   ", 5, "'turn' needs an angle in degrees"),
        ("forward 1 2", 11, "'forward' takes 1 argument; unexpected '2'"),
        ("scan now", 6, "'scan' takes no argument; unexpected 'now'"),
        ("capture a b", 11, "'capture' takes 1 argument; unexpected 'b'"),
        ("forward 1m", 9, "expected a distance in metres (a number), found '1m'"),
        ("wait soon", 6, "expected a duration in seconds (a number), found 'soon'"),
        ("goto 1 y", 8, "expected a y coordinate in metres (a number), found 'y'"),
        ("turn nan", 6, "'nan' is refused: an angle in degrees must be finite"),
        ("forward inf", 9, "'inf' is refused"),
        ("face -Infinity", 6, "expected a heading in degrees (a number), found '-Infinity'"),
        ("turn 1e999", 6, "'1e999' is too large for an angle in degrees"),
        ("forward 0", 9, "forward: must be more than 0 m; use 'back', got 0"),
        ("forward -1", 9, "forward: must be more than 0 m; use 'back', got -1"),
        ("back -0.5", 6, "back: must be more than 0 m; use 'forward', got -0.5"),
        ("forward 20.5", 9, "forward: 20.5 m is more than the limit of 20 m"),
        ("turn -2000", 6, "turn: -2000 degrees is beyond the limit of ±1080 degrees"),
        ("goto 1 5000", 8, "goto: 5000 m is beyond the limit of ±1000 m"),
        ("face 400", 6, "heading must be within -360..360, got 400"),
        ("speed 0", 7, "speed: must be more than 0 m/s, got 0"),
        ("speed 1.5", 7, "speed: 1.5 m/s is more than the limit of 1 m/s"),
        ("wait -1", 6, "cannot wait a negative time, got -1"),
        ("wait 4000", 6, "4000 s is more than the limit of 3600 s"),
        ("capture 3", 9, "expected a camera name, found '3'"),
        ("capture " + "c" * 65, 9, "camera name longer than 64 characters"),
        ("repeat { scan }", 7, "'repeat' needs a count, e.g. 'repeat 4 { ... }'"),
        ("repeat 2.5 { scan }", 8, "repeat count must be a whole number, found '2.5'"),
        ("repeat -1 { scan }", 8, "repeat count must be within 0..1000, got -1"),
        ("repeat 1001 { scan }", 8, "repeat count must be within 0..1000, got 1001"),
        ("repeat 2 3 { scan }", 10, "'repeat' takes 1 argument; unexpected '3'"),
        ("repeat 2\nscan", 9, "expected '{' after 'repeat N'"),
        ("{ scan }", 1, "'{' must follow 'repeat N'"),
        ("scan { turn 1 }", 6, "'{' must follow 'repeat N', not 'scan'"),
        ("scan }", 6, "'}' without a matching '{'"),
        ("repeat 2 { scan } turn 5", 19, "expected end of line after '}', found 'turn'"),
        ("repeat 2 {\nscan\n", 10, "this '{' is never closed by a '}'"),
        ("", 1, "the script has no operations"),
        ("# only a comment\n\n", 1, "the script has no operations"),
    ],
)
def test_each_error_names_what_is_wrong_where(text: str, column: int, fragment: str) -> None:
    found = issues(text)
    assert any(c == column and fragment in m for _, c, m in found), found


def test_several_errors_are_all_reported_each_at_its_line_and_column() -> None:
    text = "\n".join(
        [
            "speed 0.2",  # 1 fine
            "forwrd 1",  # 2 typo
            "turn 90",  # 3 fine
            "repeat x {",  # 4 bad count, its block still parsed
            "  wait soon",  # 5 bad number inside
            "}",  # 6 closes line 4's block: no spurious error
            "goto 1",  # 7 missing y
            "scan 2",  # 8 extra argument
            "}",  # 9 unmatched
            "face 999",  # 10 out of range
        ]
    )
    found = issues(text)
    assert [(line, column) for line, column, _ in found] == [
        (2, 1),
        (4, 8),
        (5, 8),
        (7, 7),
        (8, 6),
        (9, 1),
        (10, 6),
    ]
    assert "did you mean 'forward'" in found[0][2]


def test_errors_inside_a_misspelt_repeat_are_found_and_its_brace_is_not_an_error() -> None:
    found = issues("repet 3 {\n  forwrd 1\n}\nscan\n")
    assert [(line, column) for line, column, _ in found] == [(1, 1), (2, 3)]
    assert "did you mean 'repeat'" in found[0][2]


def test_issue_is_json_ready_and_the_error_lists_all_of_them() -> None:
    with pytest.raises(ScriptError) as caught:
        parse_script("trun 1\nforward x")
    error = caught.value
    assert isinstance(error, ValueError)
    assert (
        error.to_detail()
        == [i.to_dict() for i in error.issues]
        == [
            {"line": 1, "column": 1, "message": "unknown operation 'trun'; did you mean 'turn'?"},
            {
                "line": 2,
                "column": 9,
                "message": "expected a distance in metres (a number), found 'x'",
            },
        ]
    )
    assert "line 1, column 1" in str(error) and "line 2, column 9" in str(error)
    assert str(ScriptIssue(3, 4, "bad")) == "line 3, column 4: bad"


def test_columns_count_characters_not_bytes() -> None:
    assert only("# é\n  ééé 1")[:2] == (2, 3)
    assert only("capture ñ")[:2] == (1, 9)


def test_an_oversized_script_is_refused_before_parsing() -> None:
    limits = ScriptLimits(max_bytes=100)
    line, column, message = only("scan\n" * 21, limits)
    assert (line, column) == (1, 1)
    assert message == "script is 105 bytes long; the limit is 100"
    assert parse_script("scan\n" * 20, limits).step_count() == 20


def test_too_many_lines_are_refused_at_the_first_line_past_the_limit() -> None:
    limits = ScriptLimits(max_lines=10)
    assert only("scan\n" * 10 + "scan", limits)[:2] == (11, 1)


def test_nesting_deeper_than_the_limit_is_refused_at_the_too_deep_repeat() -> None:
    limits = ScriptLimits(max_nesting=2)
    text = "repeat 2 {\n repeat 2 {\n  repeat 2 { scan }\n }\n}"
    line, column, message = only(text, limits)
    assert (line, column) == (3, 3)
    assert message == "repeat nested too deep: at most 2 levels"


def test_a_repeat_that_unrolls_too_far_is_refused() -> None:
    line, column, message = only("scan\nrepeat 1000 {\n  repeat 1000 { forward 1 }\n}\n")
    assert (line, column) == (2, 1)
    assert message == "script expands to more than 2000 steps (this repeat alone makes 1000000)"


def test_the_step_limit_counts_the_whole_script() -> None:
    limits = ScriptLimits(max_steps=5)
    assert parse_script("repeat 5 { scan }", limits).step_count() == 5
    line, _, message = only("repeat 5 { scan }\nturn 1", limits)
    assert line == 2
    assert message == "script expands to more than 5 steps"


def test_limits_load_from_json_and_refuse_bad_fields() -> None:
    from rover_agent.script import LimitsError

    limits = ScriptLimits.from_json('{"max_speed_mps": 0.3, "max_repeat": 10}')
    assert limits == ScriptLimits(max_speed_mps=0.3, max_repeat=10)
    assert ScriptLimits.from_json(limits.to_json()) == limits
    assert "speed: 0.5 m/s is more than the limit of 0.3 m/s" in only("speed 0.5", limits)[2]
    for document, field in [
        ('{"max_sped_mps": 1}', "max_sped_mps"),
        ('{"max_repeat": 2.5}', "max_repeat"),
        ('{"max_wait_s": -1}', "max_wait_s"),
        ('{"max_wait_s": "long"}', "max_wait_s"),
        ('{"max_steps": true}', "max_steps"),
        ("[1]", "limits"),
        ("{", "limits"),
    ]:
        with pytest.raises(LimitsError, match=field):
            ScriptLimits.from_json(document)


@pytest.mark.parametrize(
    ("text", "hint"),
    [
        ("forward 1,5", "write decimals with a point: '1.5'"),
        ("forward 2m", "write the number alone ('2'): units are m, degrees and s"),
        ("turn 90°", "write the number alone ('90')"),
        ("forward 1 turn 90", "one operation a line: put 'turn' on a line of its own"),
    ],
)
def test_common_slips_get_a_hint(text: str, hint: str) -> None:
    assert hint in only(text)[2]


def test_anything_after_a_closing_brace_is_reported_and_still_checked() -> None:
    found = issues("repeat 2 { scan } forwrd 1")
    assert [(line, column) for line, column, _ in found] == [(1, 19), (1, 19)]
    assert "expected end of line after '}'" in found[0][2]
    assert "did you mean 'forward'" in found[1][2]


@pytest.mark.parametrize(
    "text",
    [
        "{" * 60_000,
        "}" * 60_000,
        "repeat 1 {" * 6_000,
        "repeat 1 {\n" * 5_000,
        "} x {" * 12_000,
        "x" * 60_000,
        "repeat " + "9" * 5_000 + " { scan }",
        "forward " + "1" * 60_000,
    ],
    ids=["open", "close", "repeats", "repeat-lines", "junk", "word", "count", "number"],
)
def test_hostile_scripts_within_the_size_limit_are_refused_cleanly(text: str) -> None:
    found = issues(text)
    assert 1 <= len(found) <= ScriptLimits().max_issues + 1
    assert all(len(message) < 300 for _, _, message in found)


def test_the_number_of_issues_reported_is_bounded() -> None:
    found = issues("fly\n" * 500, ScriptLimits(max_issues=10))
    assert len(found) == 11
    assert found[-1] == (11, 1, "too many errors; stopped after 10")


def test_nesting_limits_beyond_what_the_parser_can_recurse_are_refused() -> None:
    from rover_agent.script import LimitsError

    with pytest.raises(LimitsError, match="max_nesting"):
        ScriptLimits(max_nesting=1000)
