"""Command preemption (tables 2.2, 2.3)."""

from __future__ import annotations

import pytest

from teamsim.commands import (
    ACTIVE,
    COMPLETE,
    PENDING,
    PREEMPTED,
    activate,
    finish,
    new_command,
)


def pool(*cmds):
    return {c.id: c for c in cmds}


def test_a_higher_priority_command_preempts_and_finishing_resumes_the_next() -> None:
    image = new_command("i", "image", "ugv1", 50, "base", 0.0)
    p, active = activate(pool(image), "ugv1")
    assert active is not None and active.id == "i" and p["i"].status == ACTIVE
    p["m"] = new_command("m", "goto", "ugv1", 90, "base", 5.0, home=True)
    p, active = activate(p, "ugv1")
    assert active is not None and active.id == "m"
    assert p["i"].status == PREEMPTED
    p = finish(p, "m", "ugv1")
    p, active = activate(p, "ugv1")
    assert p["m"].status == COMPLETE
    assert active is not None and active.id == "i" and p["i"].status == ACTIVE


def test_equal_priorities_run_oldest_first_and_others_wait_pending() -> None:
    a = new_command("a", "goto", "ugv1", 60, "base", 2.0, x=1.0, y=1.0)
    b = new_command("b", "goto", "ugv1", 60, "base", 1.0, x=2.0, y=2.0)
    other = new_command("c", "explore", "uav1", 99, "base", 0.0)
    p, active = activate(pool(a, b, other), "ugv1")
    assert active is not None and active.id == "b"
    assert p["a"].status == PENDING and p["c"].status == PENDING, "not ugv1's"


def test_background_commands_do_not_take_part_in_preemption() -> None:
    work = new_command("w", "image", "ugv1", 50, "base", 0.0)
    tx = new_command("t", "transmit", "ugv1", 70, "uav1", 1.0, to="uav1", background=True)
    _, active = activate(pool(work, tx), "ugv1")
    assert active is not None and active.id == "w"


def test_terminal_statuses_are_final() -> None:
    p = finish(pool(new_command("x", "goto", "ugv1", 50, "base", 0.0, x=0, y=0)), "x", "ugv1")
    p = finish(p, "x", "ugv1", ACTIVE)
    assert p["x"].status == COMPLETE


def test_bad_commands_are_refused_naming_the_field() -> None:
    with pytest.raises(ValueError, match="kind"):
        new_command("x", "dance", "ugv1", 50, "base", 0.0)
    with pytest.raises(ValueError, match="priority"):
        new_command("x", "goto", "ugv1", 101, "base", 0.0)
