"""The host's pure parts: command checks, mission params, the line limit, the progress
series, and the core that pairs the worker's answers with the commands sent."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from server.teamsim_host.commands import CommandRefused, MissionParams, check_command
from server.teamsim_host.core import EVENTS_TOPIC, STATE_TOPIC, TeamRunCore
from server.teamsim_host.history import ProgressHistory
from server.teamsim_host.lines import LineSplitter


@pytest.mark.parametrize(
    ("msg", "field", "words"),
    [
        ("recall", "msg", "expected an object"),
        ({"priority": 5}, "kind", "expected one of recall, mule"),
        ({"kind": "dance"}, "kind", "got 'dance'"),
        ({"kind": "recall", "priority": 101}, "priority", "0..100, got 101"),
        ({"kind": "recall", "priority": True}, "priority", "integer"),
        ({"kind": "recall", "priority": 2.5}, "priority", "integer"),
        ({"kind": "mule", "priority": 70}, "target", "required for a mule command"),
        ({"kind": "explore"}, "agent", "required"),
        ({"kind": "recall", "speed": 3}, "speed", "not a field of a recall command"),
        ({"kind": "image", "agent": ""}, "agent", "a name of 1 to 64"),
        ({"kind": "goto", "agent": "ugv1", "x": "far", "y": 1}, "x", "number of metres"),
        ({"kind": "goto", "agent": "ugv1", "x": 1, "y": float("nan")}, "y", "number"),
    ],
)
def test_a_bad_command_is_refused_naming_its_field(msg: object, field: str, words: str) -> None:
    with pytest.raises(CommandRefused) as refused:
        check_command(msg)
    assert refused.value.field == field
    assert str(refused.value).startswith(f"{field}: ") and words in str(refused.value)


def test_a_good_command_becomes_the_workers_line() -> None:
    assert check_command({"kind": "recall", "priority": 90}) == {
        "op": "command",
        "kind": "recall",
        "priority": 90,
    }
    assert check_command({"kind": "mule", "target": "ugv2", "agent": "uav1"}) == {
        "op": "command",
        "kind": "mule",
        "target": "ugv2",
        "agent": "uav1",
    }
    goto = check_command({"kind": "goto", "agent": "ugv1", "x": 3, "y": 4.5, "priority": 0})
    assert goto["x"] == 3.0 and isinstance(goto["x"], float) and goto["priority"] == 0


def test_mission_params_defaults_bounds_and_argv() -> None:
    params = MissionParams.from_params({"case": 3, "seed": 1})
    assert (params.case, params.seed, params.speed, params.interval_s) == ("3", 1, 10.0, 5.0)
    assert params.argv()[:4] == ["--case", "3", "--seed", "1"]
    for bad, field in [
        ({"case": "3; rm"}, "params.case"),
        ({"seed": "1"}, "params.seed"),
        ({"speed": 0}, "params.speed"),
        ({"speed": 1e6}, "params.speed"),
        ({"interval_s": 0.1}, "params.interval_s"),
    ]:
        with pytest.raises(CommandRefused) as refused:
            MissionParams.from_params(bad)
        assert refused.value.field == field


@given(
    lines=st.lists(st.binary(max_size=40).map(lambda b: b.replace(b"\n", b"")), max_size=20),
    cuts=st.lists(st.integers(min_value=0, max_value=1000), max_size=10),
)
def test_lines_survive_any_chunking_and_overlong_ones_are_dropped(
    lines: list[bytes], cuts: list[int]
) -> None:
    limit = 20
    stream = b"".join(line + b"\n" for line in lines)
    splitter = LineSplitter(limit)
    got: list[bytes] = []
    start = 0
    for cut in [*sorted(c % (len(stream) + 1) for c in cuts), len(stream)]:
        got += splitter.feed(stream[start:cut])
        start = max(start, cut)
    assert splitter.finish() is None
    assert got == [line for line in lines if len(line) <= limit]
    assert splitter.dropped == sum(len(line) > limit for line in lines)


def snapshot(t: float, known: float = 0.1, done: bool = False, **metrics: float) -> dict:
    return {
        "time_s": t,
        "case": "1",
        "seed": 2,
        "agents": [{"name": "ugv1", "occupancy_known": known, "imaged": known / 2}],
        "links": {"hf": [{"from": "base", "to": "ugv1", "rate_bps": 5e4}]},
        "base_pool": [],
        "progress": {"metrics": metrics, "imaged_truth": known / 2, "base_received_mb": 1.0},
    }


def test_progress_history_is_bounded_and_keeps_the_newest() -> None:
    history = ProgressHistory(max_points=10)
    for k in range(100):
        history.add(snapshot(float(k), known=k / 100))
    series = history.to_json()
    assert len(series["t"]) <= 20 and series["t"][-1] == 99.0 and series["t"][0] == 0.0
    assert len(series["agents"]["ugv1"]["occupancy_known"]) == len(series["t"])
    assert series["agents"]["ugv1"]["occupancy_known"][-1] == 0.99
    assert series["links"]["hf"]["edges"][-1] == 1.0
    assert sorted(series["t"]) == series["t"]
    history.add(snapshot(5.0))  # a restarted simulation begins a new series
    assert history.to_json()["t"] == [5.0]


def core() -> TeamRunCore:
    return TeamRunCore(7, MissionParams(case="1", seed=2), clock=lambda: 1000.5)


def test_answers_pair_with_commands_in_order_and_refusals_name_the_field() -> None:
    c = core()
    line, outs = c.command({"kind": "recall", "priority": 90}, "r7u1")
    assert line == {"op": "command", "kind": "recall", "priority": 90} and outs == []
    c.command({"kind": "explore", "agent": "uav9"}, "r7u2")
    _, bad = c.command({"kind": "recall", "priority": -1}, "r7u3")
    assert bad[0].topic == EVENTS_TOPIC and bad[0].msg["kind"] == "refused"
    assert bad[0].msg["command_id"] == "r7u3" and "priority:" in bad[0].msg["message"]
    [ack] = c.worker_line({"op": "ack", "kind": "recall", "ids": ["a1", "a2"], "time_s": 40.0})
    assert ack.msg["kind"] == "pool_changed" and ack.msg["command_id"] == "r7u1"
    assert ack.msg["priority"] == 90 and "a1, a2" in ack.msg["message"]
    [err] = c.worker_line({"op": "error", "error": "agent: expected one of ugv1, got 'uav9'"})
    assert err.msg["command_id"] == "r7u2" and "agent: expected one of ugv1" in err.msg["message"]
    assert ack.msg["stamp"] == {"secs": 1000, "nsecs": 500_000_000}


def test_snapshots_become_state_and_milestones_become_events_once() -> None:
    c = core()
    [state] = c.worker_line({"op": "snapshot", "data": snapshot(0.0)})
    assert state.topic == STATE_TOPIC and state.msg["run_id"] == 7 and state.msg["restarts"] == 0
    outs = c.worker_line({"op": "snapshot", "data": snapshot(10.0, occupancy_grid_s=8.0)})
    assert [o.msg.get("kind") for o in outs[1:]] == ["mission_phase"]
    assert outs[1].msg["message"] == "occupancy grid complete at 8 s"
    again = c.worker_line({"op": "snapshot", "data": snapshot(20.0, occupancy_grid_s=8.0)})
    assert len(again) == 1
    [done] = c.worker_line({"op": "done", "result": {"end_reason": "3D map complete"}})
    assert done.msg["kind"] == "mission_done" and "3D map complete" in done.msg["message"]
    _, late = c.command({"kind": "recall"}, "r7u9")
    assert "the mission is over (3D map complete)" in late[0].msg["message"]
    assert c.worker_exited(0, []) == []


def test_a_crash_refuses_what_was_unanswered_and_a_restart_starts_afresh() -> None:
    c = core()
    c.worker_line({"op": "snapshot", "data": snapshot(30.0, occupancy_grid_s=8.0)})
    c.command({"kind": "recall"}, "r7u1")
    outs = c.worker_exited(-9, ["MemoryError"])
    assert [o.msg["kind"] for o in outs] == ["refused", "simulation_failed"]
    assert outs[0].msg["command_id"] == "r7u1"
    assert "ended (-9): MemoryError" in outs[1].msg["message"]
    [restart] = c.restarting()
    assert restart.msg["kind"] == "simulation_restarted" and c.restarts == 1
    assert c.milestones == {} and c.sim_time_s == 0.0


def test_a_user_commands_status_comes_down_as_it_changes_with_its_message_id() -> None:
    c = core()
    c.command({"kind": "goto", "agent": "ugv1", "x": 4.0, "y": 3.5}, "r7u9")
    c.worker_line({"op": "ack", "kind": "goto", "ids": ["g1"], "time_s": 40.0})

    def pool_state(t: float, status: str, note: str = "") -> list:
        data = snapshot(t)
        data["base_pool"] = [
            {"id": "b0", "kind": "image", "agent": "ugv1", "priority": 50, "status": "active"},
            {"id": "g1", "kind": "goto", "agent": "ugv1", "priority": 80, "status": status,
             "note": note},
        ]  # fmt: skip
        return c.worker_line({"op": "snapshot", "data": data})

    [state] = pool_state(45.0, "pending")  # accepted, not yet heard of from the rover
    base_pool = state.msg["base_pool"]
    assert "message_id" not in base_pool[0] and base_pool[1]["message_id"] == "r7u9"
    told = [out.msg for out in pool_state(50.0, "active")[1:]]
    assert [(e["kind"], e["status"], e["command_id"]) for e in told] == [
        ("pool_changed", "active", "r7u9")
    ]
    assert told[0]["message"] == "goto for ugv1 (g1): active at 50 s"
    assert pool_state(55.0, "active")[1:] == []  # told once
    [_, cancelled] = pool_state(60.0, "cancelled", "goal not reachable: it is a wall")
    assert cancelled.msg["status"] == "cancelled"
    assert "(goal not reachable: it is a wall)" in cancelled.msg["message"]


def test_a_recall_of_every_agent_is_followed_per_agent_and_told_as_a_recall() -> None:
    c = core()
    c.command({"kind": "recall", "priority": 90}, "r7u4")
    c.worker_line({"op": "ack", "kind": "recall", "ids": ["h1", "h2"], "time_s": 10.0})
    data = snapshot(20.0)
    home = {"home": True, "recall": True}
    data["base_pool"] = [
        {"id": "h1", "kind": "goto", "agent": "ugv1", "priority": 90, "status": "active",
         "params": home},
        {"id": "h2", "kind": "goto", "agent": "uav1", "priority": 90, "status": "pending",
         "params": home},
    ]  # fmt: skip
    [state, told] = c.worker_line({"op": "snapshot", "data": data})
    assert [e["message_id"] for e in state.msg["base_pool"]] == ["r7u4", "r7u4"]
    assert told.msg["message"] == "recall for ugv1 (h1): active at 20 s"
    c.restarting()  # a restarted simulation knows none of them
    [again] = c.worker_line({"op": "snapshot", "data": data})
    assert all("message_id" not in e for e in again.msg["base_pool"])
