"""The `/marsyard/link` message: both lines (delay, window, next change) and what is in flight."""

from __future__ import annotations

import time
from typing import Any

from rover_agent.msgs import InFlight, LinkLine, LinkState, Time
from server.link.delayline import DelayLine
from server.link.scheduler import Scheduler
from server.link.topics import Direction


def link_state(
    scheduler: Scheduler,
    run_id: int,
    listed: int = 50,
    elsewhere: dict[Direction, DelayLine] | None = None,
) -> dict[str, Any]:
    """The `/marsyard/link` message (marsyard_msgs/LinkState): both lines (delay, window
    open, next change, bandwidth) and the commands and events in flight with due times.

    A process that does not hold the run's lines gives their delays and windows from
    `elsewhere` (the run's parameters) and nothing in flight: the owner knows that."""
    now = time.time()
    lines = {}
    for direction in (Direction.up, Direction.down):
        held = scheduler.lines.get((run_id, direction))
        line = held.delay if held is not None else None
        if line is None and elsewhere is not None:
            line = elsewhere.get(direction)
        if line is None:
            lines[direction] = LinkLine(delay_s=0.0)
            continue
        change = line.next_change(now)
        lines[direction] = LinkLine(
            delay_s=line.spec.delay_s,
            open=line.window_open(now),
            next_change=Time.from_seconds(change) if change is not None else Time(),
            bandwidth_bps=line.spec.bandwidth_bps or 0.0,
        )
    in_flight = sorted(scheduler.in_flight(run_id), key=lambda i: (i.due or 0, i.seq))
    state = LinkState(
        stamp=Time.from_seconds(now),
        uplink=lines[Direction.up],
        downlink=lines[Direction.down],
        in_flight=[
            InFlight(
                id=item.message_id,
                topic=item.topic,
                direction=item.direction.value,
                due=Time.from_seconds(item.due or now),
            )
            for item in in_flight[:listed]
        ],
    )
    return state.to_ros()
