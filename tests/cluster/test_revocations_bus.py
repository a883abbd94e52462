"""Revocations over a bus: each process applies the others' changes, never its own twice."""

from __future__ import annotations

from server.core.revocations import Revocations
from server.link.bus import InProcessBus


def test_a_change_reaches_the_other_process_once() -> None:
    bus = InProcessBus()  # a bus both "processes" share
    here, there = Revocations(), Revocations()
    here.connect(bus)
    disconnect = there.connect(bus)
    heard_here: list[str] = []
    heard_there: list[str] = []
    here.subscribe(7, lambda: heard_here.append("7"))
    there.subscribe(7, lambda: heard_there.append("7"))
    mark = there.mark()
    here.notify(7)
    assert heard_here == ["7"] and heard_there == ["7"]
    assert there.changed_since(7, mark) and not there.changed_since(8, mark)
    disconnect()
    here.notify(7)
    assert heard_there == ["7"]  # disconnected: no longer hears
    bus.publish("revoked", "not a user")  # ignored, logged
