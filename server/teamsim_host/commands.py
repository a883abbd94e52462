"""What a student or teacher may ask of a team mission, checked before it reaches the worker.

`check_command(msg)` turns a `/teamsim/command` message (marsyard_msgs/TeamCommand) into the
worker's input line, or raises `CommandRefused` naming the field. The worker checks the rest
against the team it simulates (agent names, a drone to send as a mule) and says so itself.

    {"kind": "recall", "priority": 90, "agent"?: "ugv1"}       every agent home, or one
    {"kind": "mule", "priority": 70, "target": "ugv1", "agent"?: "uav1"}
    {"kind": "explore" | "image" | "transfer", "priority"?: P, "agent": "uav1"}
    {"kind": "goto", "agent": "ugv2", "x": 4.0, "y": 3.5}       [m]
    {"kind": "cancel", "command": "1a0ad24273b2"}              a command of the base's pool

`MissionParams.from_params(mission.params)` reads the mission's `{"case", "seed", "speed"?,
"interval_s"?}` the same way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

COMMAND_KINDS = ("recall", "mule", "explore", "image", "transfer", "goto", "cancel")
# per kind: the fields it needs, and those it may have besides kind and priority
REQUIRED: dict[str, tuple[str, ...]] = {
    "recall": (),
    "mule": ("target",),
    "explore": ("agent",),
    "image": ("agent",),
    "transfer": ("agent",),
    "goto": ("agent", "x", "y"),
    "cancel": ("command",),
}
OPTIONAL: dict[str, tuple[str, ...]] = {"recall": ("agent",), "mule": ("agent",)}
NAME_FIELDS = ("agent", "target", "command")
MAX_NAME = 64
MAX_COORD_M = 10_000.0


class CommandRefused(ValueError):
    """A command that cannot be taken: `field` is what is wrong, `reason` says how."""

    def __init__(self, field: str, reason: str) -> None:
        super().__init__(f"{field}: {reason}")
        self.field = field
        self.reason = reason


def _integer(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _number(value: Any) -> bool:
    return (_integer(value) or isinstance(value, float)) and math.isfinite(value)


def check_command(msg: Any) -> dict[str, Any]:
    """The worker's line (`{"op": "command", "kind", "priority"?, ...}`) for a valid command.

    Raises CommandRefused naming the first field that is missing, unknown or out of range.
    """
    if not isinstance(msg, dict):
        raise CommandRefused("msg", "expected an object with kind and priority")
    kind = msg.get("kind")
    if not isinstance(kind, str) or kind not in COMMAND_KINDS:
        raise CommandRefused("kind", f"expected one of {', '.join(COMMAND_KINDS)}, got {kind!r}")
    line: dict[str, Any] = {"op": "command", "kind": kind}
    priority = msg.get("priority")
    if priority is not None:
        if not _integer(priority) or not 0 <= priority <= 100:
            raise CommandRefused("priority", f"expected an integer 0..100, got {priority!r}")
        line["priority"] = priority
    allowed = {"kind", "priority", *REQUIRED[kind], *OPTIONAL.get(kind, ())}
    unknown = sorted(str(key) for key in set(msg) - allowed)
    if unknown:
        raise CommandRefused(unknown[0], f"not a field of a {kind} command")
    for key in REQUIRED[kind]:
        if msg.get(key) is None:
            raise CommandRefused(key, f"required for a {kind} command")
    for key in NAME_FIELDS:
        value = msg.get(key)
        if value is None:
            continue
        if not isinstance(value, str) or not 0 < len(value) <= MAX_NAME:
            raise CommandRefused(key, f"expected a name of 1 to {MAX_NAME} characters")
        line[key] = value
    for key in ("x", "y"):
        value = msg.get(key)
        if value is None:
            continue
        if not _number(value) or abs(value) > MAX_COORD_M:
            raise CommandRefused(key, f"expected a number of metres, got {value!r}")
        line[key] = float(value)
    return line


@dataclass(frozen=True)
class MissionParams:
    """How a run's simulation is made: `case` (team), `seed`, `speed` [simulated s per s],
    `interval_s` [simulated s between snapshots]."""

    case: str = "3"
    seed: int = 1
    speed: float = 10.0
    interval_s: float = 5.0

    MAX_SPEED = 1000.0

    @classmethod
    def from_params(cls, params: dict[str, Any] | None) -> MissionParams:
        """Raises CommandRefused (field `params.X`) for a value the worker cannot take."""
        params = params or {}
        case = params.get("case", cls.case)
        if not (_integer(case) or isinstance(case, str)) or not str(case).isalnum():
            raise CommandRefused("params.case", f"expected a case number, got {case!r}")
        seed = params.get("seed", cls.seed)
        if not _integer(seed) or not 0 <= seed < 2**63:
            raise CommandRefused("params.seed", f"expected a whole number >= 0, got {seed!r}")
        speed = params.get("speed", cls.speed)
        if not _number(speed) or not 0 < speed <= cls.MAX_SPEED:
            raise CommandRefused(
                "params.speed", f"expected a number in (0, {cls.MAX_SPEED:g}], got {speed!r}"
            )
        interval = params.get("interval_s", cls.interval_s)
        if not _number(interval) or not 0.5 <= interval <= 600:
            raise CommandRefused(
                "params.interval_s", f"expected 0.5 to 600 simulated seconds, got {interval!r}"
            )
        return cls(str(case), int(seed), float(speed), float(interval))

    def argv(self) -> list[str]:
        """The worker's command-line arguments."""
        return [
            "--case", self.case,
            "--seed", str(self.seed),
            "--speed", repr(self.speed),
            "--interval", repr(self.interval_s),
        ]  # fmt: skip
