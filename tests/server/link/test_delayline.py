"""The delay-line schedule against a brute-force model of what must arrive when.

The model steps through whole seconds looking for an open window; the line under test uses
closed forms over absolute times. Windows, sizes, bandwidth and TTLs are whole numbers so the
model is exact. The state machine sends, advances time, opens and closes windows and restarts
the line from its stored slots (as the server does after a crash).
"""

from __future__ import annotations

from dataclasses import dataclass

from hypothesis import settings as hyp_settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, initialize, invariant, precondition, rule

from server.link.delayline import (
    AlwaysOpen,
    DelayLine,
    DueQueue,
    Intervals,
    LineSpec,
    Periodic,
    Slot,
    plan,
    window_from_json,
)

RUN_START = 1_800_000_000.0  # absolute times, as stored
HORIZON = 2_000  # the model gives up looking for a window after this many seconds


def test_departure_waits_for_the_window_and_arrival_is_one_delay_later() -> None:
    spec = LineSpec(delay_s=20.0, window=Intervals(((100.0, 200.0),)))
    slot = plan(spec, RUN_START, RUN_START + 10.0, size_bytes=100)
    assert slot.departed == RUN_START + 100.0
    assert slot.due == RUN_START + 120.0
    inside = plan(spec, RUN_START, RUN_START + 150.0, size_bytes=100)
    assert inside.departed == RUN_START + 150.0
    assert plan(spec, RUN_START, RUN_START + 250.0, size_bytes=100).expired


def test_bandwidth_queues_messages_behind_each_other() -> None:
    line = DelayLine(LineSpec(delay_s=1.0, bandwidth_bps=8_000.0), RUN_START)
    first = line.send(RUN_START, size_bytes=1_000)  # one second on the wire
    second = line.send(RUN_START, size_bytes=1_000)
    assert (first.departed, first.due) == (RUN_START, RUN_START + 2.0)
    assert (second.departed, second.due) == (RUN_START + 1.0, RUN_START + 3.0)


def test_ttl_expires_a_message_that_cannot_arrive_in_time() -> None:
    spec = LineSpec(delay_s=5.0, window=Periodic(60.0, 10.0), ttl_s=30.0)
    assert not plan(spec, RUN_START, RUN_START + 1.0, 10).expired
    late = plan(spec, RUN_START, RUN_START + 15.0, 10)  # next window at 60 s: due 65 > 45
    assert late.expired and late.due is None and late.expires == RUN_START + 45.0


def test_periodic_window_changes() -> None:
    window = window_from_json({"period_s": 10, "open_s": 4, "offset_s": 2})
    assert not window.is_open(1.0) and window.is_open(2.0) and not window.is_open(6.0)
    assert window.next_change(3.0) == 6.0 and window.next_change(7.0) == 12.0
    assert window.next_open(0.0) == 2.0 and window.next_change(0.0) == 2.0
    assert isinstance(window_from_json(None), AlwaysOpen)


@dataclass
class ModelMessage:
    key: int
    sent: int
    departed: int | None
    due: int | None


class LineMachine(RuleBasedStateMachine):
    """The line under test (DelayLine + DueQueue) beside a model that counts seconds."""

    def __init__(self) -> None:
        super().__init__()
        self.now = 0
        self.keys = 0
        self.model: list[ModelMessage] = []
        self.model_free = 0
        self.model_last_due = 0
        self.arrived: list[int] = []
        self.stored: dict[int, Slot] = {}  # the durable table: undelivered slots by key

    @initialize(
        kind=st.sampled_from(["always", "intervals", "periodic"]),
        delay=st.integers(0, 30),
        bandwidth=st.sampled_from([None, 8.0, 16.0]),
        ttl=st.one_of(st.none(), st.integers(1, 200)),
        period=st.integers(1, 40),
        open_s=st.integers(1, 40),
        offset=st.integers(0, 40),
        spans=st.lists(st.tuples(st.integers(0, 30), st.integers(1, 30)), max_size=4),
    )
    def setup(
        self,
        kind: str,
        delay: int,
        bandwidth: float | None,
        ttl: int | None,
        period: int,
        open_s: int,
        offset: int,
        spans: list[tuple[int, int]],
    ) -> None:
        self.kind = kind
        self.intervals: list[tuple[int, int]] = []
        cursor = 0
        for gap, length in spans:
            self.intervals.append((cursor + gap, cursor + gap + length))
            cursor += gap + length
        self.period, self.open_s, self.offset = period, min(open_s, period), offset
        self.delay, self.bandwidth, self.ttl = delay, bandwidth, ttl
        self.line = DelayLine(self._spec(), RUN_START)
        self.queue = DueQueue()

    # --- the model ----------------------------------------------------------------------

    def _spec(self) -> LineSpec:
        window: AlwaysOpen | Intervals | Periodic
        if self.kind == "always":
            window = AlwaysOpen()
        elif self.kind == "intervals":
            window = Intervals(tuple((float(a), float(b)) for a, b in self.intervals))
        else:
            window = Periodic(float(self.period), float(self.open_s), float(self.offset))
        return LineSpec(float(self.delay), window, self.bandwidth, self.ttl)

    def _model_open(self, t: int) -> bool:
        if self.kind == "always":
            return True
        if self.kind == "intervals":
            return any(a <= t < b for a, b in self.intervals)
        return t >= self.offset and (t - self.offset) % self.period < self.open_s

    def _model_send(self, size: int) -> ModelMessage:
        self.keys += 1
        t = max(self.now, self.model_free)
        while t <= self.now + HORIZON and not self._model_open(t):
            t += 1
        tx = size * 8 // int(self.bandwidth) if self.bandwidth else 0
        due = t + tx + self.delay
        if t > self.now + HORIZON or (self.ttl is not None and due > self.now + self.ttl):
            return ModelMessage(self.keys, self.now, None, None)
        due = max(due, self.model_last_due)
        self.model_free, self.model_last_due = t + tx, due
        return ModelMessage(self.keys, self.now, t, due)

    # --- rules --------------------------------------------------------------------------

    @rule(size=st.sampled_from([0, 2, 4, 8]))
    def send(self, size: int) -> None:
        expected = self._model_send(size)
        slot = self.line.send(RUN_START + self.now, size)
        if expected.due is None:
            assert slot.expired, (expected, slot)
            return
        assert not slot.expired, (expected, slot)
        assert slot.departed == RUN_START + expected.departed, (expected, slot)
        assert slot.due == RUN_START + expected.due, (expected, slot)
        self.model.append(expected)
        self.stored[expected.key] = slot
        self.queue.push(slot.due, expected.key)

    @rule(dt=st.integers(0, 60))
    def advance(self, dt: int) -> None:
        self.now += dt
        got = self.queue.pop_due(RUN_START + self.now)
        want = [m.key for m in self.model if m.due is not None and m.due <= self.now]
        want = [k for k in want if k not in self.arrived]
        # in due order, ties in sending order: the order of sending, since dues never decrease
        assert got == sorted(want), (got, want)
        self.arrived.extend(got)
        for key in got:
            del self.stored[key]

    @precondition(lambda self: self.kind == "intervals")
    @rule(gap=st.integers(0, 50), length=st.integers(1, 50))
    def open_window(self, gap: int, length: int) -> None:
        start = max([self.now] + [b for _, b in self.intervals]) + gap
        self.intervals.append((start, start + length))
        self.line = self.line.with_spec(self._spec())

    @precondition(lambda self: self.kind == "intervals")
    @rule()
    def close_window(self) -> None:
        kept = []
        for a, b in self.intervals:
            if a <= self.now < b:
                if a < self.now:
                    kept.append((a, self.now))
            else:
                kept.append((a, b))
        self.intervals = kept
        self.line = self.line.with_spec(self._spec())

    @rule()
    def restart(self) -> None:
        """Rebuild the line and its queue from the stored (absolute) slots alone."""
        slots = [self.stored[k] for k in sorted(self.stored)]
        self.line = DelayLine.restore(self._spec(), RUN_START, slots)
        self.queue = DueQueue()
        for key in sorted(self.stored):
            due = self.stored[key].due
            assert due is not None
            self.queue.push(due, key)

    @invariant()
    def nothing_arrives_early_or_twice(self) -> None:
        if not hasattr(self, "line"):
            return
        assert len(self.arrived) == len(set(self.arrived))
        by_key = {m.key: m for m in self.model}
        for key in self.arrived:
            due = by_key[key].due
            assert due is not None and due <= self.now


TestLineMachine = LineMachine.TestCase
TestLineMachine.settings = hyp_settings(max_examples=150, stateful_step_count=40, deadline=None)
