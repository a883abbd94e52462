"""The delay-line schedule as pure functions over absolute times [s since the epoch].

A message sent at `t` departs at the first instant at or after `t` when its line's window is
open (and, with a bandwidth, once the messages ahead of it have been transmitted), and arrives
one delay (plus its transmission time) later. A line is first in, first out: nothing departs
before the message ahead of it. With a time-to-live, a message that cannot arrive in time is
expired at once (and reported by the caller), never dropped in silence.

Windows are given in seconds from the run's start, as in the mission contract:
`None` (always open), `{"intervals": [[open_s, close_s], ...]}` (half-open spans, sorted,
non-overlapping) or `{"period_s": P, "open_s": O, "offset_s": F}` (open in
`[F + kP, F + kP + O)` for k = 0, 1, ...). A transmission that starts inside a window
finishes even if it closes.

A line's parameters may change mid-run (its mission edited: `DelayLine.with_spec`): messages
already planned keep their slots, later ones are planned under the new spec, and none is due
before one sent ahead of it (`last_due`), so a shortened delay never reorders the line.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field, replace
from typing import Any

from server.link.errors import LineSaturated

INF = math.inf


@dataclass(frozen=True)
class AlwaysOpen:
    def next_open(self, t: float) -> float | None:
        return t

    def next_change(self, t: float) -> float | None:
        return None

    def is_open(self, t: float) -> bool:
        return True


@dataclass(frozen=True)
class Intervals:
    """Open spans `[(open_s, close_s), ...]`, sorted and non-overlapping, from the run's start."""

    spans: tuple[tuple[float, float], ...]

    def next_open(self, t: float) -> float | None:
        for start, end in self.spans:
            if t < end:
                return max(t, start)
        return None

    def next_change(self, t: float) -> float | None:
        for start, end in self.spans:
            if t < start:
                return start
            if t < end:
                return end
        return None

    def is_open(self, t: float) -> bool:
        return any(start <= t < end for start, end in self.spans)


@dataclass(frozen=True)
class Periodic:
    """Open for `open_s` of every `period_s`, the first opening at `offset_s` (0 < O <= P)."""

    period_s: float
    open_s: float
    offset_s: float = 0.0

    def _phase(self, t: float) -> float:
        return (t - self.offset_s) % self.period_s

    def next_open(self, t: float) -> float | None:
        if t < self.offset_s:
            return self.offset_s
        phase = self._phase(t)
        return t if phase < self.open_s else t + (self.period_s - phase)

    def next_change(self, t: float) -> float | None:
        if t < self.offset_s:
            return self.offset_s
        if self.open_s >= self.period_s:
            return None
        phase = self._phase(t)
        return t + (self.open_s - phase) if phase < self.open_s else t + (self.period_s - phase)

    def is_open(self, t: float) -> bool:
        return t >= self.offset_s and self._phase(t) < self.open_s


Window = AlwaysOpen | Intervals | Periodic


def window_from_json(spec: dict[str, Any] | None) -> Window:
    """The mission's JSON form of one line's window (validated by the missions domain)."""
    if not spec:
        return AlwaysOpen()
    if "intervals" in spec:
        return Intervals(tuple((float(a), float(b)) for a, b in spec["intervals"]))
    return Periodic(float(spec["period_s"]), float(spec["open_s"]), float(spec.get("offset_s", 0)))


@dataclass(frozen=True)
class LineSpec:
    """One direction of a run's link: delay [s], window, bandwidth [bit/s] or None, TTL [s]."""

    delay_s: float
    window: Window = field(default_factory=AlwaysOpen)
    bandwidth_bps: float | None = None
    ttl_s: float | None = None

    def transmission_s(self, size_bytes: int) -> float:
        return size_bytes * 8.0 / self.bandwidth_bps if self.bandwidth_bps else 0.0


@dataclass(frozen=True)
class Slot:
    """When one message moves: all absolute times [s]; `departed`/`due` None when expired."""

    sent: float
    departed: float | None
    due: float | None
    expires: float | None
    expired: bool
    # the line is busy transmitting this message until then (bandwidth)
    busy_until: float | None = None


def plan(
    spec: LineSpec,
    run_start: float,
    sent: float,
    size_bytes: int,
    free_at: float = -INF,
    ttl_s: float | None = None,
) -> Slot:
    """Schedule one message on a line that is free (FIFO, bandwidth) from `free_at`.

    departure = first open instant >= max(sent, free_at); due = departure + size*8/bps + delay.
    """
    ttl = ttl_s if ttl_s is not None else spec.ttl_s
    expires = sent + ttl if ttl is not None else None
    start_rel = spec.window.next_open(max(sent, free_at) - run_start)
    if start_rel is None:
        return Slot(sent, None, None, expires, expired=True)
    departed = run_start + start_rel
    busy_until = departed + spec.transmission_s(size_bytes)
    due = busy_until + spec.delay_s
    if expires is not None and due > expires:
        return Slot(sent, None, None, expires, expired=True)
    return Slot(sent, departed, due, expires, expired=False, busy_until=busy_until)


# a due time further ahead is refused: it says the line is saturated, and past year 9999 it
# could not even be stored
MAX_AHEAD_S = 366 * 86400.0


@dataclass
class DelayLine:
    """One line's running state: when it is next free. `plan` is the pure step.

    Restored after a restart from the stored slots of the messages still on the line
    (`restore`), so that later messages are scheduled exactly as without the restart.
    """

    spec: LineSpec
    run_start: float
    free_at: float = -INF
    # never deliver out of order, even after the delay was shortened
    last_due: float = -INF

    def send(self, sent: float, size_bytes: int, ttl_s: float | None = None) -> Slot:
        """The slot of a message sent at `sent`; the line moves on only when it is taken
        (a message that would arrive past MAX_AHEAD_S raises LineSaturated, line unchanged)."""
        slot = plan(self.spec, self.run_start, sent, size_bytes, self.free_at, ttl_s)
        if slot.expired:
            return slot
        if slot.due is not None and slot.due - sent > MAX_AHEAD_S:
            raise LineSaturated()
        busy_until, due = slot.busy_until, slot.due
        assert busy_until is not None and due is not None
        if due < self.last_due:
            due = self.last_due
            slot = replace(slot, due=due)
        self.free_at, self.last_due = busy_until, due
        return slot

    def with_spec(self, spec: LineSpec) -> DelayLine:
        """The same line under new parameters: already planned messages keep their slots (and
        the line's order: nothing later is due before them)."""
        return replace(self, spec=spec)

    @classmethod
    def restore(cls, spec: LineSpec, run_start: float, slots: list[Slot]) -> DelayLine:
        live = [s for s in slots if not s.expired and s.busy_until is not None]
        free_at = max((s.busy_until for s in live if s.busy_until is not None), default=-INF)
        last_due = max((s.due for s in live if s.due is not None), default=-INF)
        return cls(spec, run_start, free_at, last_due)

    def window_open(self, now: float) -> bool:
        return self.spec.window.is_open(now - self.run_start)

    def next_change(self, now: float) -> float | None:
        change = self.spec.window.next_change(now - self.run_start)
        return None if change is None else self.run_start + change


@dataclass(order=True)
class _Due:
    due: float
    order: int
    item: Any = field(compare=False)


class DueQueue:
    """Items by due time (ties in insertion order): `push`, `pop_due(now)`, `next_due`."""

    def __init__(self) -> None:
        self._heap: list[_Due] = []
        self._counter = 0

    def push(self, due: float, item: Any) -> None:
        self._counter += 1
        heapq.heappush(self._heap, _Due(due, self._counter, item))

    def pop_due(self, now: float) -> list[Any]:
        out = []
        while self._heap and self._heap[0].due <= now:
            out.append(heapq.heappop(self._heap).item)
        return out

    @property
    def next_due(self) -> float | None:
        return self._heap[0].due if self._heap else None

    def __len__(self) -> int:
        return len(self._heap)
