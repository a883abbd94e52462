"""Limits a script must respect, so that only bounded moves ever reach a rover.

The server and the rover each hold a `ScriptLimits` (the rover's may be stricter); both are
JSON a person can read and edit, e.g. `{"max_speed_mps": 0.3, "max_repeat": 100}` (missing
keys keep their defaults).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, fields
from typing import Any

MAX_NESTING = 100


class LimitsError(ValueError):
    """A limits document is malformed; the message names the field."""


@dataclass(frozen=True)
class ScriptLimits:
    """Bounds on a script's size and on each operation's arguments.

    max_bytes:        script text length [bytes of UTF-8]
    max_lines:        number of lines
    max_repeat:       largest `repeat N` count
    max_nesting:      deepest nesting of `repeat` blocks (1 = no repeat inside a repeat)
    max_steps:        total steps once every repeat is expanded
    max_distance_m:   one `forward` / `back` [m]
    max_turn_deg:     one `turn` [deg], either way
    max_coordinate_m: |X| and |Y| of a `goto` [m]
    max_speed_mps:    `speed` [m/s]
    max_wait_s:       one `wait` [s]
    max_camera_name:  characters in a `capture` camera name
    max_issues:       errors reported before the parser stops looking for more
    """

    max_bytes: int = 64 * 1024
    max_lines: int = 5000
    max_repeat: int = 1000
    max_nesting: int = 4
    max_steps: int = 2_000  # the Script message carries every step: about 75 bytes each
    max_distance_m: float = 20.0
    max_turn_deg: float = 1080.0
    max_coordinate_m: float = 1000.0
    max_speed_mps: float = 1.0
    max_wait_s: float = 3600.0
    max_camera_name: int = 64
    max_issues: int = 100

    def __post_init__(self) -> None:
        for item in fields(self):
            value = getattr(self, item.name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise LimitsError(f"{item.name}: expected a number, got {value!r}")
            if item.type == "int" and not isinstance(value, int):
                raise LimitsError(f"{item.name}: expected a whole number, got {value!r}")
            if not math.isfinite(value) or value <= 0:
                raise LimitsError(f"{item.name}: must be a positive finite number, got {value!r}")
        if self.max_nesting > MAX_NESTING:
            # the parser recurses once per level
            raise LimitsError(f"max_nesting: at most {MAX_NESTING}, got {self.max_nesting}")

    @classmethod
    def from_dict(cls, document: Any) -> ScriptLimits:
        """Limits from a JSON object; unknown keys are refused, missing keys keep defaults."""
        if not isinstance(document, dict):
            raise LimitsError("limits: expected a JSON object")
        known = {item.name for item in fields(cls)}
        for key in document:
            if key not in known:
                raise LimitsError(f"{key}: unknown limit; known: {', '.join(sorted(known))}")
        return cls(**document)

    @classmethod
    def from_json(cls, text: str) -> ScriptLimits:
        try:
            document = json.loads(text)
        except json.JSONDecodeError as error:
            raise LimitsError(f"limits: invalid JSON at line {error.lineno}") from error
        return cls.from_dict(document)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2)
