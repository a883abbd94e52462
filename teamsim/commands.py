"""The command pool (tables 2.2 and 2.3): commands, statuses, preemption, merging.

Every command names the agent that should act on it and carries a priority 0..100. An agent
acts on its highest-priority live command (ties: the older first); when a higher one
arrives, the active one becomes Preempted; when it finishes, the next highest resumes.
Pools merge like a grow-only map: for each command id the record with the greater
(terminal, version, writer) wins, which is commutative, associative and idempotent.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

KINDS = ("transmit", "receive", "transfer", "goto", "explore", "mule", "image")
PENDING, ACTIVE, PREEMPTED, COMPLETE, CANCELLED = (
    "pending",
    "active",
    "preempted",
    "complete",
    "cancelled",
)
STATUSES = (PENDING, ACTIVE, PREEMPTED, COMPLETE, CANCELLED)
TERMINAL = (COMPLETE, CANCELLED)

Pool = dict[str, "Command"]


@dataclass(frozen=True)
class Command:
    """One command; ``version`` and ``writer`` order the changes of its status."""

    id: str
    kind: str
    agent: str
    priority: int
    issuer: str
    created_s: float
    params: dict[str, Any] = field(default_factory=dict)
    status: str = PENDING
    version: int = 0
    writer: str = ""
    note: str = ""

    @property
    def live(self) -> bool:
        return self.status not in TERMINAL

    def order_key(self) -> tuple[bool, int, str]:
        return (self.status in TERMINAL, self.version, self.writer)

    def to_json(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "kind": self.kind,
            "agent": self.agent,
            "priority": self.priority,
            "issuer": self.issuer,
            "created_s": self.created_s,
            "params": dict(self.params),
            "status": self.status,
            "note": self.note,
        }


def new_command(
    cid: str, kind: str, agent: str, priority: int, issuer: str, now: float, **params: Any
) -> Command:
    if kind not in KINDS:
        raise ValueError(f"kind: expected one of {', '.join(KINDS)}, got {kind!r}")
    if not 0 <= priority <= 100:
        raise ValueError(f"priority: expected 0..100, got {priority}")
    return Command(cid, kind, agent, int(priority), issuer, now, dict(params), writer=issuer)


def set_status(cmd: Command, status: str, writer: str, note: str = "") -> Command:
    """The command with a new status, one version later (terminal statuses are final)."""
    if not cmd.live or cmd.status == status:
        return cmd
    return replace(
        cmd, status=status, version=cmd.version + 1, writer=writer, note=note or cmd.note
    )


def merge_pools(a: Pool, b: Pool) -> Pool:
    """Join of two pools: per id, the later record; keys in (created, id) order."""
    out: Pool = {}
    for cid in set(a) | set(b):
        x, y = a.get(cid), b.get(cid)
        if x is None or (y is not None and y.order_key() > x.order_key()):
            out[cid] = y  # type: ignore[assignment]
        else:
            out[cid] = x
    return dict(sorted(out.items(), key=lambda kv: (kv[1].created_s, kv[0])))


def live_for(pool: Pool, agent: str) -> list[Command]:
    """Live commands addressed to ``agent``, best first (priority, then oldest)."""
    mine = [c for c in pool.values() if c.agent == agent and c.live]
    return sorted(mine, key=lambda c: (-c.priority, c.created_s, c.id))


def activate(pool: Pool, agent: str) -> tuple[Pool, Command | None]:
    """Apply preemption for ``agent``: its best live command becomes Active, any other
    Active one becomes Preempted. Returns the new pool and the active command.

    Commands with ``params["background"]`` (a mule's Transmit: send while you work) run
    beside the active one and take no part in preemption."""
    ranked = [c for c in live_for(pool, agent) if not c.params.get("background")]
    if not ranked:
        return pool, None
    best = ranked[0]
    out = dict(pool)
    for c in ranked[1:]:
        if c.status == ACTIVE:
            out[c.id] = set_status(c, PREEMPTED, agent)
    if best.status != ACTIVE:
        best = set_status(best, ACTIVE, agent)
        out[best.id] = best
    return out, best


def finish(pool: Pool, cid: str, agent: str, status: str = COMPLETE, note: str = "") -> Pool:
    out = dict(pool)
    out[cid] = set_status(pool[cid], status, agent, note)
    return out
