"""What a flood costs the server: frames past a socket's limit are refused unread (no parse),
a connection closed for flooding drops what it still sends, and closing a flooder's other
connections is a look-up of its keys in the hub's registry (which closed connections leave)."""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from pathlib import Path
from typing import Any

import orjson
import pytest

from server.core.settings import Settings
from server.link import protocol as p
from server.link.connection import LinkConnection
from server.link.errors import LinkLimit
from server.link.hub import Hub
from server.link.quotas import Quotas
from server.link.senders import GONE_SWEPT_PAST, Senders

FRAME = '{"op": "publish", "topic": "/cmd_vel", "msg": {}}'
MALFORMED = '{"op": "publish", "topic": '  # answered "malformed JSON" if it is ever parsed


class Recording(LinkConnection):
    """A connection whose sent frames and dispatched ops are kept for the test to read."""

    def __init__(self, hub: Hub, *keys: str) -> None:
        self.sent: list[dict[str, Any]] = []
        self.dispatched = 0
        super().__init__(hub, self._send, 64 * 1024)
        self.flood_keys.extend(keys)

    async def _send(self, frame: str | bytes) -> None:
        self.sent.append(orjson.loads(frame))

    async def dispatch(self, op: p.Op) -> None:
        self.dispatched += 1

    async def statuses(self) -> list[str]:
        """The status messages its socket would have sent by now."""
        writing = asyncio.create_task(self.outbox.run())
        await asyncio.sleep(0)  # one turn: the outbox writes all it holds, then waits
        writing.cancel()
        return [f["msg"] for f in self.sent if f.get("op") == "status"]


@pytest.fixture
def hub(make_hub: Callable[..., Hub]) -> Hub:
    return make_hub(link_flood_ban_s=60.0)


async def test_frames_past_a_socket_s_limit_are_refused_unparsed(hub: Hub) -> None:
    conn = Recording(hub, "user:1")
    conn.limit_frames(per_s=1e-6, burst=4)  # four frames, then refusals: a burst's worth
    await conn.handle('{"op": "set_level", "level": "error"}')
    for _ in range(3):
        await conn.handle(FRAME)
    for _ in range(4):  # refused: not one of them is parsed (none is malformed JSON to us)
        await conn.handle(MALFORMED)
    statuses = await conn.statuses()
    assert conn.dispatched == 3
    assert statuses == ["rate limit: too many frames, these are dropped"]  # said once
    assert conn.kicked is None  # a burst of refusals, not more: not yet a flood
    conn.close()


async def test_the_notice_of_dropped_frames_comes_again_after_a_frame_is_accepted(
    hub: Hub,
) -> None:
    conn = Recording(hub, "user:1")
    conn.limit_frames(per_s=1e-6, burst=4)  # (refusals: a burst, so three are no flood)
    await conn.handle('{"op": "set_level", "level": "error"}')
    for _ in range(3):
        await conn.handle(FRAME)
    await conn.handle(FRAME)  # refused: noticed
    await conn.handle(FRAME)  # refused: already told
    assert conn._frames is not None
    conn._frames.tokens = 1.0  # a second later, say: the next one is accepted
    await conn.handle(FRAME)
    await conn.handle(FRAME)  # refused again: told again
    assert await conn.statuses() == ["rate limit: too many frames, these are dropped"] * 2
    assert conn.dispatched == 4
    conn.close()


async def test_a_connection_closed_for_flooding_drops_what_it_still_sends(hub: Hub) -> None:
    conn = Recording(hub, "user:1")
    conn.file_under_flood_keys()
    conn.limit_frames(per_s=1e-6, burst=2)
    for _ in range(2 + 2):  # two accepted, then a burst of refusals
        await conn.handle(FRAME)
    assert conn.kicked is None
    await conn.handle(FRAME)
    assert conn.kicked == (1008, "flooding: far past the frame rate limit")
    assert hub.banned_for("user:1") > 0
    ban = hub.banned["user:1"]
    assert conn._frames is not None
    conn._frames.tokens = 100.0  # within the rate again, say: still nothing is handled
    for _ in range(100):  # buffered before the close: neither handled nor counted again
        await conn.handle(FRAME)
    assert conn.dispatched == 2
    assert hub.banned["user:1"] == ban
    conn.close()


async def test_a_flood_closes_the_sender_s_connections_and_no_one_else_s(hub: Hub) -> None:
    flooding = Recording(hub, "user:1", "credential:a")
    same_person = Recording(hub, "user:1", "credential:b")
    same_token = Recording(hub, "user:9", "credential:a")
    someone_else = Recording(hub, "user:2", "credential:c")
    for conn in (flooding, same_person, same_token, someone_else):
        conn.file_under_flood_keys()
    flooding.limit_frames(per_s=1e-6, burst=1)
    for _ in range(1 + 2 + 1):
        await flooding.handle(FRAME)
    assert flooding.kicked is not None
    for other in (same_person, same_token):
        assert other.kicked == (1008, "flooding: another connection of yours flooded")
    assert someone_else.kicked is None
    for conn in (flooding, same_person, same_token, someone_else):
        conn.close()
    assert hub.senders.keys() == 0  # closed connections leave nothing in the registry


def test_a_refusal_asked_in_advance_takes_nothing(tmp_path: Path) -> None:
    settings = Settings(
        environment="test",
        data_dir=tmp_path,
        link_user_commands_per_s=0.001,
        link_user_command_burst=3,
    )
    quotas = Quotas(settings, clock=lambda: 100.0)
    for _ in range(10):
        assert quotas.refusal(1, 7, 100) is None
    for _ in range(3):
        quotas.charge(1, 7, 100)
    refused = quotas.refusal(1, 7, 100)
    assert refused is not None and "over all your connections" in refused
    with pytest.raises(LinkLimit) as raised:
        quotas.charge(1, 7, 100)
    assert raised.value.detail == refused  # the same words, whichever asked
    assert quotas.user_bytes[1] == 300  # only what was charged is in flight


async def test_a_buffered_flood_is_closed_within_a_few_turns_of_the_loop(hub: Hub) -> None:
    """Frames dropped unread give the loop a turn only every so often: a flood already
    buffered is closed after its burst of refusals however busy the loop (one turn a
    frame let a loaded server handle a flood slower than the flood threshold, for ever),
    and the loop still gets turns while it is being refused."""
    conn = Recording(hub, "user:1")
    conn.limit_frames(per_s=1e-6, burst=20)  # 20 handled, then 20 refused, then a flood
    turns = 0
    done = False

    async def ticker() -> None:  # counts the loop's turns while the flood is handled
        nonlocal turns
        while not done:
            turns += 1
            await asyncio.sleep(0)

    async def flood() -> None:
        nonlocal done
        for _ in range(20 + 20 + 1 + 500):
            await conn.handle(FRAME)
        done = True

    await asyncio.gather(ticker(), flood())
    assert conn.kicked is not None and conn.dispatched == 20
    dropped = 20 + 1 + 500
    assert turns < 20 + dropped // 4, "each dropped frame took a turn of the loop"
    assert turns >= 20 + dropped // 64, "dropped frames never let the loop run"
    conn.close()


async def test_a_sender_s_connections_share_one_allowance_of_frames(hub: Hub) -> None:
    """Each socket within its own burst, yet past what the person's sockets may send
    together (two sockets' worth): the third socket's frame is refused unparsed."""
    first, second, third = (Recording(hub, "user:1") for _ in range(3))
    someone_else = Recording(hub, "user:2")
    for conn in (first, second, third, someone_else):
        conn.file_under_flood_keys()
        conn.limit_frames(per_s=1e-6, burst=4)
    await third.handle('{"op": "set_level", "level": "error"}')  # one of the eight
    for conn, frames in ((first, 4), (second, 3)):
        for _ in range(frames):
            await conn.handle(FRAME)
    await third.handle(MALFORMED)  # refused before it is read: never "malformed JSON"
    await someone_else.handle(FRAME)  # another person's allowance is their own
    assert [first.dispatched, second.dispatched, third.dispatched] == [4, 3, 0]
    assert await third.statuses() == ["rate limit: too many frames, these are dropped"]
    assert someone_else.dispatched == 1
    for conn in (first, second, third, someone_else):
        conn.close()


async def test_a_sender_s_connections_spend_one_budget_of_refusals(hub: Hub) -> None:
    """Refusals on two sockets of one person add up: once they pass a burst in all, the
    next refused frame, on any of them, is a flood that closes them all (each socket's
    refusals alone are within its burst)."""
    first, second, third = (Recording(hub, "user:1") for _ in range(3))
    for conn in (first, second, third):
        conn.file_under_flood_keys()
        conn.limit_frames(per_s=1e-6, burst=4)
    for conn in (first, second):
        for _ in range(4 + 2):  # its burst accepted, then half a burst refused
            await conn.handle(FRAME)
    assert all(conn.kicked is None for conn in (first, second, third))
    await third.handle(FRAME)
    assert third.kicked == (1008, "flooding: far past the frame rate limit")
    for other in (first, second):
        assert other.kicked == (1008, "flooding: another connection of yours flooded")
    for conn in (first, second, third):
        conn.close()


async def test_a_sender_s_allowance_outlives_its_last_connection(hub: Hub) -> None:
    """One socket at a time, each within its own burst: the sender's allowance (two sockets'
    worth) is spent by the first two, and the third's frame is refused unparsed (a rover's
    one socket that reconnected got a new burst parsed every time)."""
    dispatched = []
    for _ in range(3):
        conn = Recording(hub, "rover:1")
        conn.file_under_flood_keys()
        conn.limit_frames(per_s=1e-6, burst=2)
        for _ in range(2):
            await conn.handle(FRAME)
        dispatched.append(conn.dispatched)
        conn.close()
        assert hub.senders.keys() == 0  # no connection of it left filed
    assert dispatched == [2, 2, 0]


async def test_reconnecting_spends_the_same_budget_of_refusals(hub: Hub) -> None:
    """A single socket refused just short of a flood, which then connects again, is closed
    for flooding on its next refusal: its refusals did not start again from nothing."""
    first = Recording(hub, "rover:1")
    first.file_under_flood_keys()
    first.limit_frames(per_s=1e-6, burst=2)
    for _ in range(2 + 2):  # its burst accepted, then a burst refused: not yet a flood
        await first.handle(FRAME)
    assert first.kicked is None
    first.close()
    again = Recording(hub, "rover:1")
    again.file_under_flood_keys()
    again.limit_frames(per_s=1e-6, burst=2)
    for _ in range(2 + 1):  # the rest of the sender's allowance (two sockets'), then one
        await again.handle(FRAME)
    assert again.dispatched == 2
    assert again.kicked == (1008, "flooding: far past the frame rate limit")
    again.close()


def test_a_gone_sender_s_allowance_is_forgotten_once_refilled() -> None:
    """What senders that have gone leave behind is bounded: an allowance is dropped once it
    would be full again, and one asked for again after that is a full one."""
    now = [0.0]
    senders: Senders[object] = Senders(clock=lambda: now[0])

    def come_and_go(key: str) -> None:
        shared = senders.frames_of(key, per_s=10.0, burst=2.0)
        assert shared.frames.allow(now[0])
        conn = object()
        senders.add(conn, [key])
        senders.discard(conn, [key])

    for n in range(200):
        come_and_go(f"rover:{n}")
    assert senders.allowances() == 200  # none refilled yet: each still counts
    now[0] += 10.0  # all refilled (a burst of 4 at 20 a second, refusals untouched)
    for n in range(200, 300):
        come_and_go(f"rover:{n}")
    assert senders.keys() == 0
    assert senders.allowances() <= 100 + GONE_SWEPT_PAST
    fresh = senders.frames_of("rover:0", per_s=10.0, burst=2.0)
    assert fresh.frames.allow(now[0], 4.0)  # a whole allowance again
