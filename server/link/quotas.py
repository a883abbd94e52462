"""What one person and one run may have the link hold: commands per second, bytes in flight,
open sockets, telemetry on its way down. No I/O; the hub asks before it stores a command and
tells when one settles.

A socket's own rate limit (`link_commands_per_s`) stops one tab; these stop ten: the rate
and the bytes of commands stored but not yet delivered are counted per person over all
their sockets, and per run over all its viewers. A command counts from the moment it is
stored until it is delivered or expires (on a run's end at the latest). What a person may
store is also bounded in bytes a second (`link_user_stored_bytes_per_s`): commands that are
delivered at once leave nothing in flight, yet each is a row, and the rate in messages alone
let one person add 700 frames of 64 KB (45 MB) to the database in 10 s.

A rover's stored events are counted per rover, in events and in bytes a second: a rover that
reconnects starts no new burst.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass

from server.core.settings import Settings
from server.link.errors import LinkLimit
from server.link.protocol import RateLimiter


@dataclass(frozen=True)
class Charge:
    """One message's share of the bytes in flight: a stored command's of its sender's and its
    run's, or (`telemetry`) a picture's or pose's of its run's downlink."""

    user_id: int | None
    run_id: int
    size: int
    telemetry: bool = False


class Quotas:
    def __init__(self, settings: Settings, clock: Callable[[], float]) -> None:
        self.settings = settings
        self.clock = clock
        self._user_rate: dict[int, RateLimiter] = {}
        self._run_rate: dict[int, RateLimiter] = {}
        self._user_stored: dict[int, RateLimiter] = {}
        self._rover_events: dict[int, tuple[RateLimiter, RateLimiter]] = {}
        self.user_bytes: Counter[int] = Counter()
        self.run_bytes: Counter[int] = Counter()
        self.user_sockets: Counter[int] = Counter()
        self.run_sockets: Counter[int] = Counter()
        self.telemetry_bytes: Counter[int] = Counter()

    def charge(self, user_id: int | None, run_id: int, size: int) -> Charge:
        """Admit one command (raises LinkLimit saying which bound it passed)."""
        refused = self._admit(user_id, run_id, size, take=True)
        if refused is not None:
            raise LinkLimit(refused)
        if user_id is not None:
            self.user_bytes[user_id] += size
        self.run_bytes[run_id] += size
        return Charge(user_id, run_id, size)

    def refusal(self, user_id: int | None, run_id: int, size: int) -> str | None:
        """Why a command of `size` bytes would be refused now (None: `charge` would admit
        it), taking nothing. Asked before a command is validated and encoded: a flood past
        these limits costs a look-up a frame, not a parse."""
        return self._admit(user_id, run_id, size, take=False)

    def _admit(self, user_id: int | None, run_id: int, size: int, *, take: bool) -> str | None:
        s = self.settings
        now = self.clock()
        if user_id is not None and self.user_bytes[user_id] + size > s.link_user_bytes_in_flight:
            return (
                f"limit: your commands on their way hold {s.link_user_bytes_in_flight} "
                "bytes already; wait for some to arrive"
            )
        if self.run_bytes[run_id] + size > s.link_run_bytes_in_flight:
            return (
                f"limit: this run's commands on their way hold {s.link_run_bytes_in_flight} "
                "bytes already; wait for some to arrive"
            )
        if user_id is not None:
            limiter = self._user_rate.get(user_id)
            if limiter is None:
                limiter = self._user_rate[user_id] = RateLimiter(
                    s.link_user_commands_per_s, s.link_user_command_burst
                )
            if not (limiter.allow(now) if take else limiter.holds(now)):
                return (
                    f"rate limit: at most {s.link_user_commands_per_s:g} commands a second "
                    "over all your connections; this one was not sent"
                )
        run_limiter = self._run_rate.get(run_id)
        if run_limiter is None:
            run_limiter = self._run_rate[run_id] = RateLimiter(
                s.link_run_commands_per_s, s.link_run_command_burst
            )
        if not (run_limiter.allow(now) if take else run_limiter.holds(now)):
            return (
                f"rate limit: at most {s.link_run_commands_per_s:g} commands a second on this "
                "run; this one was not sent"
            )
        if user_id is not None:
            stored = self._user_stored.get(user_id)
            if stored is None:
                stored = self._user_stored[user_id] = RateLimiter(
                    s.link_user_stored_bytes_per_s, s.link_user_stored_bytes_burst
                )
            if not (stored.allow(now, size) if take else stored.holds(now, size)):
                return (
                    f"rate limit: at most {s.link_user_stored_bytes_per_s:g} bytes of commands "
                    "a second over all your connections; this one was not sent"
                )
        return None

    def allow_event(self, rover_id: int, size: int) -> str | None:
        """Admit one event of `size` bytes from the rover; or say which limit it passed."""
        s = self.settings
        limiters = self._rover_events.get(rover_id)
        if limiters is None:
            limiters = self._rover_events[rover_id] = (
                RateLimiter(s.link_rover_events_per_s, s.link_rover_event_burst),
                RateLimiter(s.link_rover_event_bytes_per_s, s.link_rover_event_bytes_burst),
            )
        if size > s.link_rover_event_bytes_burst:
            return f"an event holds at most {s.link_rover_event_bytes_burst:g} bytes"
        count, size_rate = limiters
        now = self.clock()
        if not count.allow(now):
            return f"at most {s.link_rover_events_per_s:g} events a second"
        if not size_rate.allow(now, size):
            return f"at most {s.link_rover_event_bytes_per_s:g} bytes of events a second"
        return None

    def forget_run(self, run_id: int) -> None:
        """The ended run is dropped from this process (`Hub._drop`): its command rate goes
        too, or a server would keep one for every run that ever took a command. (An ended
        run takes no commands; if it is read again, a new one starts full.)"""
        self._run_rate.pop(run_id, None)

    def charge_telemetry(self, run_id: int, size: int) -> Charge | None:
        """Telemetry on its way down a delayed line is held in memory: past the run's budget
        a frame is thinned (None), as a slow viewer's are; newer ones follow."""
        if self.telemetry_bytes[run_id] + size > self.settings.link_run_telemetry_bytes_in_flight:
            return None
        self.telemetry_bytes[run_id] += size
        return Charge(None, run_id, size, telemetry=True)

    def settle(self, charge: Charge) -> None:
        """The message arrived or expired: its bytes are free again."""
        if charge.telemetry:
            _take(self.telemetry_bytes, charge.run_id, charge.size)
            return
        if charge.user_id is not None:
            _take(self.user_bytes, charge.user_id, charge.size)
        _take(self.run_bytes, charge.run_id, charge.size)

    def open_socket(self, user_id: int, run_id: int) -> str | None:
        """Count a new viewer socket in; or say which bound it would pass."""
        s = self.settings
        if self.user_sockets[user_id] >= s.link_user_sockets:
            return f"at most {s.link_user_sockets} open connections per person"
        if self.run_sockets[run_id] >= s.link_run_sockets:
            return f"at most {s.link_run_sockets} open connections per run"
        self.user_sockets[user_id] += 1
        self.run_sockets[run_id] += 1
        return None

    def close_socket(self, user_id: int, run_id: int) -> None:
        _take(self.user_sockets, user_id, 1)
        _take(self.run_sockets, run_id, 1)


def _take(counter: Counter[int], key: int, amount: int) -> None:
    left = counter[key] - amount
    if left > 0:
        counter[key] = left
    else:
        del counter[key]
