"""The delay lines of every run in this process: plan, store, release at the due time, deliver.

One timer for the whole process (a heap of due times; the timer is re-armed when an earlier
deadline comes): no task sleeps per message. A durable message (command, event) is committed
(group commit) before it is acknowledged or scheduled; it is delivered exactly once in the
normal path (marked delivered after it was handed to its receiver), in order per line; one
whose receiver is away waits for it (store and forward) and is delivered, marked `late`, when
it comes back. On start, the `queued` rows of the table are scheduled again: overdue ones go
at once, marked `late`. Telemetry passes the same lines in memory only.

A delivery may be confirmed later (a receiver on another process, over the bus): the item is
then `sending`, and what must come after it (its line's commands, its channel's messages)
waits until `confirmed` says whether it was taken (done) or not (back first in the wait).
"""

from __future__ import annotations

import asyncio
import datetime as dt
import logging
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from server.link.delayline import DelayLine, DueQueue, LineSpec, Slot
from server.link.models import MessageStatus
from server.link.topics import Direction, Priority, run_again_if_repeated
from server.link.writer import GroupWriter

log = logging.getLogger(__name__)


def to_datetime(t: float | None) -> dt.datetime | None:
    return None if t is None else dt.datetime.fromtimestamp(t, dt.UTC)


def to_seconds(value: dt.datetime | None) -> float | None:
    return None if value is None else value.timestamp()


def message_id_of(run_id: int, direction: Direction, seq: int) -> str:
    return f"r{run_id}{direction.value[0]}{seq}"


@dataclass(slots=True, eq=False)
class Item:
    """One message on a line. `channel` is where it is delivered; `payload` what is sent."""

    run_id: int
    direction: Direction
    seq: int
    topic: str
    op: str
    priority: Priority
    channel: str
    payload: str
    sent: float
    due: float | None
    departed: float | None = None
    expires: float | None = None
    busy_until: float | None = None
    client_id: str | None = None
    user_id: int | None = None
    reply_to: str | None = None  # a connection channel told of expiry
    bypass: bool = False
    state: str = "scheduled"  # scheduled | waiting | sending | done
    charge: Any = None  # its share of its sender's quotas, until it settles
    expiry_armed: bool = False  # its expiry check is in the heap
    frame_id: str | None = None  # the id of a frame sent off the line (an unstored stop)

    @property
    def durable(self) -> bool:
        return self.priority.durable

    @property
    def message_id(self) -> str:
        """Globally unique; the rover executes an id at most once."""
        if self.frame_id is not None:
            return self.frame_id
        return message_id_of(self.run_id, self.direction, self.seq)

    def row(self, status: MessageStatus, note: str = "") -> dict[str, Any]:
        return {
            "run_id": self.run_id,
            "direction": self.direction,
            "seq": self.seq,
            "op": self.op,
            "topic": self.topic,
            "priority": self.priority,
            "client_id": None if self.client_id is None else str(self.client_id)[:256],
            "user_id": self.user_id,
            "payload": self.payload,
            "size_bytes": len(self.payload),
            "status": status,
            "bypass": self.bypass,
            "sent_at": to_datetime(self.sent),
            "departed_at": to_datetime(self.departed),
            "due_at": to_datetime(self.due),
            "busy_until": to_datetime(self.busy_until),
            "expires_at": to_datetime(self.expires),
            "delivered_at": None,
            "note": note,
        }


@dataclass
class Line:
    run_id: int
    direction: Direction
    delay: DelayLine
    next_seq: int
    pending: int = 0  # items of this line in the heap
    in_flight: dict[int, Item] = field(default_factory=dict)  # durable, not yet delivered
    # commands to the rover waiting for it, in line order: whatever their topic, none is
    # delivered before those sent earlier (a script before the cmd_vel that followed it)
    held: deque[Item] = field(default_factory=deque)


# deliver(item) -> True when a receiver took it; False: keep it waiting for one; a string:
# it can never be delivered (the run ended...), expire it with that note; None: handed on,
# `Scheduler.confirmed` tells later
Deliver = Callable[[Item], bool | str | None]
# notified when an item is delivered or expired (LinkState, the sender's status)
Notify = Callable[[Item, MessageStatus], None]


class Scheduler:
    def __init__(
        self,
        writer: GroupWriter,
        deliver: Deliver,
        notify: Notify,
        *,
        late_after_s: float = 1.0,
        clock: Callable[[], float] = time.time,
    ) -> None:
        self.writer = writer
        self.deliver = deliver
        self.notify = notify
        self.late_after_s = late_after_s
        self.clock = clock
        self.lines: dict[tuple[int, Direction], Line] = {}
        self.waiting: dict[str, deque[Item]] = {}
        # the item awaiting its receiver's confirmation, by what must wait behind it
        self.sending: dict[Any, Item] = {}
        self._heap = DueQueue()
        self._timer: asyncio.TimerHandle | None = None
        self._timer_at = float("inf")

    # --- lines ----------------------------------------------------------------------------

    def has_line(self, run_id: int, direction: Direction) -> bool:
        return (run_id, direction) in self.lines

    def add_line(
        self,
        run_id: int,
        direction: Direction,
        spec: LineSpec,
        run_start: float,
        next_seq: int,
        queued: list[Item],
    ) -> Line:
        """A line resumed from its stored queued items (sorted by seq)."""
        slots = [Slot(i.sent, i.departed, i.due, i.expires, False, i.busy_until) for i in queued]
        line = Line(run_id, direction, DelayLine.restore(spec, run_start, slots), next_seq)
        self.lines[(run_id, direction)] = line
        for item in queued:
            line.in_flight[item.seq] = item
            self._push(line, item)
        return line

    def respec(self, run_id: int, direction: Direction, spec: LineSpec) -> bool:
        """The line's delay, window, bandwidth or time-to-live changed (its mission was
        edited mid-run): what is already on the line keeps its slot (due time, expiry), what
        is sent from now on is planned under `spec`, and never due before a message sent
        earlier (a shortened delay does not overtake). False: no such line, or no change."""
        line = self.lines.get((run_id, direction))
        if line is None or line.delay.spec == spec:
            return False
        line.delay = line.delay.with_spec(spec)
        return True

    # --- sending --------------------------------------------------------------------------

    def plan(self, line: Line, size_bytes: int, now: float | None = None) -> tuple[int, Slot]:
        """Reserve the next seq and the slot of a message sent now."""
        sent = self.clock() if now is None else now
        slot = line.delay.send(sent, size_bytes)
        seq = line.next_seq
        line.next_seq += 1
        return seq, slot

    def store(self, item: Item) -> asyncio.Future[None]:
        """Commit a durable item; schedule it once committed. Await the future to acknowledge."""
        line = self.lines[(item.run_id, item.direction)]
        expired = item.due is None
        future = self.writer.insert(
            item.row(MessageStatus.expired if expired else MessageStatus.queued)
        )
        if not expired:
            line.in_flight[item.seq] = item

        def committed(done: asyncio.Future[None]) -> None:
            if done.cancelled() or done.exception() is not None:
                line.in_flight.pop(item.seq, None)
                return
            if expired:
                self.notify(item, MessageStatus.expired)
            else:
                self._push(line, item)

        future.add_done_callback(committed)
        return future

    def adopt(self, item: Item) -> None:
        """A durable item committed by someone else's transaction: schedule it now."""
        if item.due is None:
            self.notify(item, MessageStatus.expired)
            return
        line = self.lines[(item.run_id, item.direction)]
        line.in_flight[item.seq] = item
        self._push(line, item)

    def send_volatile(self, item: Item) -> None:
        """Telemetry: no storage; delivered inline when due now and nothing is ahead of it."""
        line = self.lines[(item.run_id, item.direction)]
        if item.due is None:
            self.notify(item, MessageStatus.expired)
            return
        if line.pending == 0 and item.due <= self.clock():
            self.deliver(item)
            item.state = "done"
            return
        self._push(line, item)

    # --- the timer ------------------------------------------------------------------------

    def _push(self, line: Line, item: Item) -> None:
        assert item.due is not None
        line.pending += 1
        self._heap.push(item.due, item)
        if item.due < self._timer_at:
            self._arm(item.due)

    def _arm(self, when: float) -> None:
        loop = asyncio.get_running_loop()
        if self._timer is not None:
            self._timer.cancel()
        self._timer_at = when
        self._timer = loop.call_at(loop.time() + (when - self.clock()), self._fire)

    def _fire(self) -> None:
        self._timer, self._timer_at = None, float("inf")
        now = self.clock()
        for item in self._heap.pop_due(now):
            if item.state == "scheduled":
                line = self.lines.get((item.run_id, item.direction))
                if line is not None:
                    line.pending -= 1
                self._release(item, now)
            elif item.state == "waiting":  # its expiry check came due
                self._expire_waiting(item, now)
            elif item.state == "sending":  # checked again if it comes back to wait
                item.expiry_armed = False
        upcoming = self._heap.next_due
        if upcoming is not None:
            self._arm(upcoming)

    def stop(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None

    # --- delivery -------------------------------------------------------------------------

    @staticmethod
    def _in_line_order(item: Item) -> bool:
        """Published commands to the rover keep their order across topics; service calls
        (to services the rover may never offer) and the emergency stop do not wait on them."""
        return item.direction is Direction.up and item.op == "publish" and not item.bypass

    def _order_key(self, item: Item) -> Any:
        """What an unconfirmed delivery holds back: its line's commands, or its channel."""
        if self._in_line_order(item):
            return (item.run_id, item.direction)
        return item.channel

    def _release(self, item: Item, now: float) -> None:
        if self._in_line_order(item):
            line = self.lines.get((item.run_id, item.direction))
            if (
                (line is not None and line.held)
                or (item.run_id, item.direction) in self.sending
                or not self._try_deliver(item, now)
            ):
                self._wait(item)
            return
        waiting = self.waiting.get(item.channel)
        if waiting or item.channel in self.sending or not self._try_deliver(item, now):
            self._wait(item)

    def _wait(self, item: Item, first: bool = False) -> None:
        item.state = "waiting"
        waiting = self.waiting.setdefault(item.channel, deque())
        waiting.appendleft(item) if first else waiting.append(item)
        if self._in_line_order(item):
            line = self.lines.get((item.run_id, item.direction))
            if line is not None:
                line.held.appendleft(item) if first else line.held.append(item)
        if item.expires is not None and not item.expiry_armed:
            item.expiry_armed = True  # once: a refused delivery waits again on the same entry
            self._heap.push(item.expires, item)
            if item.expires < self._timer_at:
                self._arm(item.expires)

    def _try_deliver(self, item: Item, now: float) -> bool:
        if item.expires is not None and now > item.expires and not item.bypass:
            self._finish(item, now, MessageStatus.expired, "expired while its receiver was away")
            return True
        result = self.deliver(item)
        if result is None:  # handed on; `confirmed` says later
            item.state = "sending"
            self.sending[self._order_key(item)] = item
            return True
        return self._settle(item, now, result)

    def _settle(self, item: Item, now: float, result: bool | str) -> bool:
        if result is False:
            return False
        if isinstance(result, str):
            self._finish(item, now, MessageStatus.expired, result)
            return True
        if item.durable:
            late = item.due is not None and now - item.due > self.late_after_s
            self._finish(item, now, MessageStatus.late if late else MessageStatus.delivered)
        else:
            item.state = "done"
        return True

    def confirmed(self, item: Item, result: bool | str) -> None:
        """The receiver's answer about an item handed on (True: taken; False: nobody took
        it, it waits first in line; a string: it never can be, expired with that note)."""
        key = self._order_key(item)
        if self.sending.get(key) is item:
            del self.sending[key]
        if item.state != "sending":  # given up meanwhile (its run ended)
            return
        now = self.clock()
        if not self._settle(item, now, result):
            self._wait(item, first=True)
            return
        # what waited behind it may go now
        if self._in_line_order(item):
            line = self.lines.get(key)
            if line is not None:
                self._flush_held(line, now)
        else:
            self.flush(item.channel)

    def _finish(self, item: Item, now: float, status: MessageStatus, note: str = "") -> None:
        item.state = "done"
        line = self.lines.get((item.run_id, item.direction))
        if line is not None:
            line.in_flight.pop(item.seq, None)
        if item.durable:
            self.writer.mark(
                item.run_id,
                item.direction.value,
                item.seq,
                status.value,
                to_datetime(now),
                note,
                # a script or a call, sent again after a restart, would run twice
                may_wait=not (
                    item.direction is Direction.up and run_again_if_repeated(item.topic, item.op)
                ),
            )
        self.notify(item, status)

    def _unwait(self, item: Item) -> bool:
        """Take a waiting item off its channel (and its line's held order)."""
        waiting = self.waiting.get(item.channel)
        if waiting is None or item not in waiting:
            return False
        waiting.remove(item)
        if not waiting:
            del self.waiting[item.channel]
        line = self.lines.get((item.run_id, item.direction))
        if line is not None and item in line.held:
            line.held.remove(item)
        return True

    def _expire_waiting(self, item: Item, now: float) -> None:
        if self._unwait(item):
            self._finish(item, now, MessageStatus.expired, "expired while its receiver was away")
            line = self.lines.get((item.run_id, item.direction))
            if line is not None and line.held:  # those behind it may go now
                self._flush_held(line, now)

    def expire(self, item: Item, note: str) -> None:
        """Give up on an item (e.g. its run ended before it arrived)."""
        self._finish(item, self.clock(), MessageStatus.expired, note)

    def expire_line(self, run_id: int, direction: Direction, note: str) -> int:
        """Give up on everything still on a line (its run ended): each is marked expired and
        reported to its sender. The emergency stop is kept: it still reaches the rover."""
        line = self.lines.get((run_id, direction))
        if line is None:
            return 0
        now = self.clock()
        expired = 0
        for item in sorted(line.in_flight.values(), key=lambda i: i.seq):
            if item.bypass:
                continue
            if item.state == "waiting":
                self._unwait(item)
            elif item.state == "scheduled":
                line.pending -= 1  # its heap entry is skipped once it is done
            self._finish(item, now, MessageStatus.expired, note)
            expired += 1
        return expired

    def _flush_held(self, line: Line, now: float) -> int:
        """Deliver the line's held commands in line order, up to the first whose receiver is
        still away."""
        count = 0
        while line.held and (line.run_id, line.direction) not in self.sending:
            item = line.held[0]
            if not self._try_deliver(item, now):
                break
            self._unwait(item)  # delivered, expired, or handed on (back first if refused)
            count += 1
        return count

    def flush(self, channel: str) -> int:
        """A receiver of `channel` appeared: deliver what waits for it, in order."""
        waiting = self.waiting.get(channel)
        if not waiting:
            return 0
        now = self.clock()
        if self._in_line_order(waiting[0]):
            keys = {(item.run_id, item.direction) for item in waiting}
            lines = [self.lines[key] for key in sorted(keys, key=str) if key in self.lines]
            return sum(self._flush_held(line, now) for line in lines)
        count = 0
        while waiting and channel not in self.sending:
            item = waiting[0]
            if not self._try_deliver(item, now):
                break
            waiting.popleft()
            count += 1
        if not waiting and self.waiting.get(channel) is waiting:
            self.waiting.pop(channel, None)
        return count

    def drop_line(self, run_id: int, direction: Direction) -> None:
        """Forget a line without touching its rows (another process owns it now): nothing of
        it is delivered or marked from here any more."""
        line = self.lines.pop((run_id, direction), None)
        if line is None:
            return
        for item in line.in_flight.values():
            if item.state == "waiting":
                self._unwait(item)
            item.state = "done"  # its heap entries are skipped
        for key, item in list(self.sending.items()):
            if item.run_id == run_id and item.direction is direction:
                del self.sending[key]

    def idle(self, run_id: int) -> bool:
        """Whether nothing of the run is on its lines here: none due, none waiting for its
        receiver, none being handed on (or no lines at all)."""
        for direction in (Direction.up, Direction.down):
            line = self.lines.get((run_id, direction))
            if line is not None and (line.pending or line.in_flight or line.held):
                return False
        return True

    def in_flight(self, run_id: int) -> list[Item]:
        items: list[Item] = []
        for direction in (Direction.up, Direction.down):
            line = self.lines.get((run_id, direction))
            if line is not None:
                items.extend(line.in_flight.values())
        return items
