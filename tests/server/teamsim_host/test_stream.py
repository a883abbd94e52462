"""A team mission seen and steered through its delay lines, by raw rosbridge peers."""

from __future__ import annotations

import time

from tests.server.teamsim_host.conftest import DELAY_S, Peer, TeamWorld, is_event, is_state, stamp_s


async def test_state_streams_to_viewers_no_sooner_than_the_downlink_delay(team: TeamWorld) -> None:
    viewer = await Peer.connect(team.ws(team.student))
    await viewer.subscribe("/teamsim/state", "/marsyard/events")
    started_event = await viewer.until(is_event("mission_started"))
    first_at, first = await viewer.until(is_state)
    second_at, second = await viewer.until(is_state)
    for arrived, frame in ((first_at, first), (second_at, second)):
        msg = frame["msg"]
        # published (stamped) by the host, then held by the downlink for its delay
        assert arrived - stamp_s(msg) >= DELAY_S - 0.05
        assert arrived - team.extra["started_at"] >= DELAY_S
        assert msg["run_id"] == team.run_id and msg["case"] == "1" and msg["seed"] == 3
        assert [a["name"] for a in msg["agents"]] == ["base", "ugv1"]
        assert {"occupancy", "imaging", "pose", "battery"} <= set(msg["agents"][1])
    # each channel's link graph, with the rate of every edge [bit/s]
    assert set(second["msg"]["links"]) == {"hf", "uhf", "optical"}
    assert all(e["rate_bps"] > 0 for e in second["msg"]["links"]["hf"])
    assert second["msg"]["time_s"] > first["msg"]["time_s"]
    # the host keeps the progress series, so a late viewer sees each plot from the start
    history = second["msg"]["history"]
    assert history["t"][-1] == second["msg"]["time_s"] and len(history["t"]) >= 2
    assert len(history["agents"]["ugv1"]["occupancy_known"]) == len(history["t"])
    assert "case 1, seed 3" in started_event[1]["msg"]["message"]
    await viewer.close()


async def test_a_command_reaches_the_worker_after_the_uplink_delay(team: TeamWorld) -> None:
    student = await Peer.connect(team.ws(team.student))
    await student.subscribe("/teamsim/state", "/marsyard/events")
    await student.until(is_state)
    sent = time.time()
    await student.publish(
        "c1", "/teamsim/command", {"kind": "recall", "priority": 95, "agent": "ugv1"}
    )
    _, ack = await student.until(lambda f: f.get("op") == "status" and f.get("id") == "c1")
    assert ack["msg"] == "queued" and ack["due"] >= sent + DELAY_S - 0.05
    _, accepted = await student.until(is_event("pool_changed"))
    event = accepted["msg"]
    assert event["command_id"] == ack["message_id"] and event["status"] == "pending"
    assert event["priority"] == 95 and "recall accepted" in event["message"]
    # the worker answered after the uplink delay; the answer came down the downlink
    assert stamp_s(event) >= sent + DELAY_S - 0.05
    # the next snapshots hold the recall in the base's pool, for ugv1, at its priority
    _, later = await student.until(
        lambda f: (
            is_state(f)
            and any(c["params"].get("recall") for c in f["msg"]["base_pool"] if "params" in c)
        )
    )
    recall = next(c for c in later["msg"]["base_pool"] if c["params"].get("recall"))
    assert recall["agent"] == "ugv1" and recall["priority"] == 95 and recall["kind"] == "goto"
    await student.close()


async def test_bad_and_unauthorised_commands_are_refused(team: TeamWorld) -> None:
    student = await Peer.connect(team.ws(team.student))
    observer = await Peer.connect(team.ws(team.observer))
    await student.subscribe("/marsyard/events")
    await observer.subscribe("/marsyard/events")
    await observer.publish("o1", "/teamsim/command", {"kind": "recall", "priority": 90})
    _, status = await observer.until(lambda f: f.get("op") == "status" and f.get("id") == "o1")
    assert status["level"] == "error" and "observers may not publish" in status["msg"]

    await student.publish("b1", "/teamsim/command", {"kind": "recall", "priority": 150})
    _, queued = await student.until(lambda f: f.get("op") == "status" and f.get("id") == "b1")
    _, refused = await student.until(is_event("refused"))
    assert refused["msg"]["command_id"] == queued["message_id"]
    assert "priority: expected an integer 0..100, got 150" in refused["msg"]["message"]
    # a command the worker itself cannot take (no such agent) is refused the same way
    await student.publish("b2", "/teamsim/command", {"kind": "explore", "agent": "uav9"})
    _, other = await student.until(is_event("refused"))
    assert "agent:" in other["msg"]["message"] and "uav9" in other["msg"]["message"]
    # the observer's command never reached the simulation: nothing else was refused or taken
    await student.publish("g1", "/teamsim/command", {"kind": "recall", "priority": 40})
    _, taken = await student.until(is_event("pool_changed"))
    assert "recall accepted" in taken["msg"]["message"]
    kinds = [f["msg"]["kind"] for _, f in student.frames if f.get("topic") == "/marsyard/events"]
    accepted = [
        f["msg"]
        for _, f in student.frames
        if f.get("topic") == "/marsyard/events" and f["msg"]["kind"] == "pool_changed"
    ]
    # one command accepted (its later statuses come as pool_changed too, with its own id)
    assert kinds.count("refused") == 2
    assert {e["command_id"] for e in accepted} == {taken["msg"]["command_id"]}
    await student.close()
    await observer.close()
