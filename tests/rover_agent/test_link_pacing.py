"""A rover that reconnects with a backlog flushes it within what the server allows.

The server closes and bans a sender whose frames, past its burst, keep being refused (a
flood). A rover back from an outage holds thousands of events: its link must pace them, never
burst them all, or it is banned for flushing its own backlog, again on every reconnect.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import Any

import httpx
import pytest

from rover_agent.link import Backoff, Bucket, LinkClient, Outbox, Pacing
from rover_agent.msgs import Event
from tests.server.link.conftest import World
from tests.waiting import eventually

BACKLOG = 1200
# frames: tighter than the server's defaults (400 a second, a burst of 800), so that a
# backlog sent at once is judged a flood within a few hundred frames; the link is not told
# them: it paces its frames by its own defaults and the server's answers. Stored events are
# let through faster than by default (50 a second), and so are the link's own, to keep the
# test short: at those the backlog takes a minute
SERVER_LIMITS = {
    "link_rover_frames_per_s": 250.0,
    "link_rover_frame_burst": 150.0,
    "link_rover_events_per_s": 2000.0,
    "link_rover_event_burst": 2000.0,
    "link_flood_ban_s": 60.0,
}


async def stored_event_ids(world: World) -> list[str]:
    """The client ids of the run's stored events (rover to Earth), in the line's order."""
    ids: list[str] = []
    async with httpx.AsyncClient(base_url=world.http, timeout=60) as http:
        while True:
            reply = await http.get(
                f"/api/runs/{world.run_id}/messages",
                params={"direction": "down", "offset": len(ids), "limit": 500},
                headers=world.teacher.headers,
            )
            items = reply.json()["items"]
            ids += [m["client_id"] for m in items if m["topic"] == "/marsyard/events"]
            if len(items) < 500:
                return ids


async def flush_backlog(world: World, backlog: int) -> tuple[list[str], list[str]]:
    """Queue `backlog` events while offline, connect, wait until all are acknowledged (or
    the link is closed for flooding): the keys made, and why the link was ever down."""
    pacing = Pacing(events_per_s=1000.0, event_burst=1000.0)  # frames: the defaults
    client = LinkClient(
        world.ws("/ws/rover"), world.rover_token, lambda _: None, Backoff(0.05), pacing=pacing
    )
    event = Event(kind="step_done", message="from the backlog").to_ros()
    keys = [f"ev-backlog-{n:05d}" for n in range(backlog)]
    for key in keys:  # queued while offline: all of it waits when the link comes up
        client.publish("/marsyard/events", event, "event", key)
    closes: list[str] = []
    runner = asyncio.create_task(client.run())

    async def flushed() -> bool:
        if client.last_error and client.last_error not in closes:
            closes.append(client.last_error)
        flooded = any("flooding" in c for c in closes)  # no point waiting out the ban
        return flooded or not client.outbox.events_waiting

    try:
        await eventually(flushed, what="the backlog acknowledged", within_s=120, every_s=0.02)
    finally:
        await client.close()
        await asyncio.wait_for(runner, 30)
    return keys, closes


async def test_a_backlog_of_events_is_flushed_without_being_judged_a_flood(
    world_factory: Callable[..., Any],
) -> None:
    world: World = await world_factory(settings_overrides=SERVER_LIMITS)
    keys, closes = await flush_backlog(world, BACKLOG)
    assert not [c for c in closes if "flooding" in c], closes
    assert await stored_event_ids(world) == keys  # each once, in order


async def test_a_server_tighter_than_the_link_s_pace_slows_it_before_it_is_a_flood(
    world_factory: Callable[..., Any],
) -> None:
    # half the link's own pace and less than half its burst: the first frames past the
    # server's burst are dropped, the link slows down and sends the dropped events again
    tighter = SERVER_LIMITS | {"link_rover_frames_per_s": 100.0, "link_rover_frame_burst": 40.0}
    world: World = await world_factory(settings_overrides=tighter)
    keys, closes = await flush_backlog(world, 300)
    assert not [c for c in closes if "flooding" in c], closes
    stored = await stored_event_ids(world)
    assert sorted(stored) == keys  # each once (the dropped ones come later than their turn)


def test_a_quiet_link_sends_at_once_and_a_busy_one_at_its_pace() -> None:
    bucket = Bucket(per_s=200.0, burst=100.0, now=0.0)
    for _ in range(100):  # a burst goes at once
        assert bucket.wait_s(0.0) == 0.0
        bucket.take(0.0)
    assert bucket.wait_s(0.0) > 0  # then one every 5 ms
    assert bucket.wait_s(0.005) == 0.0
    bucket.slow_down(0.005)  # the server dropped frames: half the pace, an empty bucket
    assert (bucket.per_s, bucket.burst) == (100.0, 50.0)
    assert bucket.wait_s(0.005) == pytest.approx(0.01)
    for _ in range(10):
        bucket.slow_down(1.0)
    assert (bucket.per_s, bucket.burst) == (25.0, 12.5)  # never below an eighth


def test_a_full_window_of_events_lets_telemetry_pass_and_retries_keep_the_order() -> None:
    box = Outbox()
    for n in range(4):
        box.put("event", f"event-{n}", f"e{n}")
    box.put("telemetry", "odom")
    first, second = box.take(), box.take()
    assert first is not None and second is not None
    window_full = box.take(events=False)  # no event may go: the telemetry behind them does
    assert window_full is not None and window_full.frame == "odom"
    assert box.take(events=False) is None
    assert box.unanswered_before("e1") == ["e0"]
    assert box.retry("e1", "e0") == 2  # refused for now: back in the order they were made
    assert box.events_waiting == 4 and len(box) == 4
    sent = []
    while (entry := box.take()) is not None:
        sent.append(entry.frame)
    assert sent == ["event-0", "event-1", "event-2", "event-3"]
