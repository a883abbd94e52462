"""The rover's command pool: priorities 0..100, preemption, five statuses; no I/O, no clock.

Every command is Pending until it runs; the highest priority runs (Active), the earliest
first among equals, and one that preempted others comes before them. A command submitted above
the Active one's priority preempts it: the Active one becomes Preempted and resumes when
everything above it is done, or, when the newcomer says `preempt="cancel"`, it and everything
below the newcomer waiting are Cancelled (a priority-100 stop). A finished command is Complete;
one that failed, was refused or was stopped is Cancelled. Each status change is returned as a
`Change`, which the daemon publishes as a `pool_changed` event.
"""

from __future__ import annotations

import itertools
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Literal

from rover_agent.msgs import PoolEntry, PoolStatus, Script

Preempt = Literal["resume", "cancel"]
WAITING: tuple[PoolStatus, ...] = ("pending", "preempted")


@dataclass
class PoolCommand:
    """A command in the pool; `order` breaks ties between equal priorities (earlier first)."""

    id: str
    script: Script
    priority: int
    preempt: Preempt
    status: PoolStatus = "pending"
    order: int = 0
    kind: str = "script"

    def entry(self) -> PoolEntry:
        return PoolEntry(
            command_id=self.id, kind=self.kind, priority=self.priority, status=self.status
        )


@dataclass(frozen=True)
class Change:
    command: PoolCommand
    status: PoolStatus
    reason: str = ""


@dataclass
class CommandPool:
    """The commands a rover holds, newest `history` finished ones kept for its status."""

    history: int = 50
    commands: OrderedDict[str, PoolCommand] = field(default_factory=OrderedDict)
    _orders: itertools.count[int] = field(default_factory=itertools.count)

    @property
    def active(self) -> PoolCommand | None:
        return next((c for c in self.commands.values() if c.status == "active"), None)

    def entries(self) -> list[PoolEntry]:
        return [command.entry() for command in self.commands.values()]

    def waiting(self) -> list[PoolCommand]:
        return [c for c in self.commands.values() if c.status in WAITING]

    def submit(self, script: Script) -> list[Change]:
        """Add a script as Pending; it runs at once if nothing at or above its priority does."""
        command = PoolCommand(
            script.id, script, script.priority, script.preempt, order=next(self._orders)
        )
        self.commands[command.id] = command
        changes = [Change(command, "pending")]
        active = self.active
        if active is not None and command.priority > active.priority:
            if command.preempt == "cancel":
                why = f"cancelled by {command.id} (priority {command.priority})"
                for other in [active, *self.waiting()]:
                    if other is not command and other.priority < command.priority:
                        changes.append(self._set(other, "cancelled", why))
            else:
                changes.append(self._set(active, "preempted", f"preempted by {command.id}"))
        changes.extend(self._activate_next())
        self._forget_old()
        return changes

    def finish(self, command_id: str, ok: bool, reason: str = "") -> list[Change]:
        """The Active command is done (Complete) or failed (Cancelled); the next one runs."""
        command = self.commands.get(command_id)
        if command is None or command.status in ("complete", "cancelled"):
            return []
        changes = [self._set(command, "complete" if ok else "cancelled", reason)]
        changes.extend(self._activate_next())
        self._forget_old()
        return changes

    def cancel_all(self, reason: str) -> list[Change]:
        """Cancel everything not finished (an emergency stop, a shutdown)."""
        changes = [
            self._set(c, "cancelled", reason)
            for c in list(self.commands.values())
            if c.status in ("active", *WAITING)
        ]
        self._forget_old()
        return changes

    def _activate_next(self) -> list[Change]:
        if self.active is not None:
            return []
        waiting = self.waiting()
        if not waiting:
            return []
        best = max(waiting, key=lambda c: (c.priority, -c.order))
        return [self._set(best, "active")]

    def _set(self, command: PoolCommand, status: PoolStatus, reason: str = "") -> Change:
        command.status = status
        return Change(command, status, reason)

    def _forget_old(self) -> None:
        done = [i for i, c in self.commands.items() if c.status in ("complete", "cancelled")]
        for command_id in done[: max(0, len(done) - self.history)]:
            del self.commands[command_id]
