"""What each operation takes: its arguments, their range checks against the limits, an
example for messages, and the nearest operation to a misspelt (or differently named) one."""

from __future__ import annotations

import difflib
import re
from collections.abc import Callable
from dataclasses import dataclass

from rover_agent.script.lexer import NUMBER
from rover_agent.script.limits import ScriptLimits
from rover_agent.script.program import CLASSES, format_number

Check = Callable[[float, ScriptLimits], str | None]


@dataclass(frozen=True)
class Arg:
    """A numeric argument: what it is (for messages) and its range check."""

    what: str
    check: Check


def _magnitude(limit: str, unit: str) -> Check:
    def check(value: float, limits: ScriptLimits) -> str | None:
        bound = getattr(limits, limit)
        if abs(value) > bound:
            shown = f"±{format_number(bound)} {unit}"
            return f"{format_number(value)} {unit} is beyond the limit of {shown}"
        return None

    return check


def _positive(limit: str, unit: str, hint: str) -> Check:
    def check(value: float, limits: ScriptLimits) -> str | None:
        if value <= 0:
            return f"must be more than 0 {unit}{hint}, got {format_number(value)}"
        bound = getattr(limits, limit)
        if value > bound:
            shown = f"{format_number(bound)} {unit}"
            return f"{format_number(value)} {unit} is more than the limit of {shown}"
        return None

    return check


def _face(value: float, limits: ScriptLimits) -> str | None:
    return None if -360 <= value <= 360 else f"heading must be within -360..360, got {value:g}"


def _wait(value: float, limits: ScriptLimits) -> str | None:
    if value < 0:
        return f"cannot wait a negative time, got {format_number(value)}"
    if value > limits.max_wait_s:
        return f"{format_number(value)} s is more than the limit of {limits.max_wait_s:g} s"
    return None


ARGS: dict[str, tuple[Arg, ...]] = {
    "forward": (Arg("a distance in metres", _positive("max_distance_m", "m", "; use 'back'")),),
    "back": (Arg("a distance in metres", _positive("max_distance_m", "m", "; use 'forward'")),),
    "turn": (Arg("an angle in degrees", _magnitude("max_turn_deg", "degrees")),),
    "goto": (
        Arg("an x coordinate in metres", _magnitude("max_coordinate_m", "m")),
        Arg("a y coordinate in metres", _magnitude("max_coordinate_m", "m")),
    ),
    "face": (Arg("a heading in degrees", _face),),
    "speed": (Arg("a speed in metres per second", _positive("max_speed_mps", "m/s", "")),),
    "wait": (Arg("a duration in seconds", _wait),),
    "scan": (),
}
EXAMPLES = {
    "forward": "forward 1.5",
    "back": "back 0.5",
    "turn": "turn 90",
    "goto": "goto 2 3.5",
    "face": "face 180",
    "speed": "speed 0.2",
    "wait": "wait 5",
}
KEYWORDS = (*CLASSES, "repeat")
DECIMAL_COMMA = re.compile(r"[+-]?[0-9]+,[0-9]+")

# words students reach for that difflib cannot find from the spelling alone
SYNONYMS = {
    "move": "forward",
    "drive": "forward",
    "go": "forward",
    "ahead": "forward",
    "reverse": "back",
    "rotate": "turn",
    "left": "turn",
    "right": "turn",
    "heading": "face",
    "pause": "wait",
    "sleep": "wait",
    "delay": "wait",
    "photo": "capture",
    "picture": "capture",
    "snap": "capture",
    "image": "capture",
    "localize": "scan",
    "localise": "scan",
    "loop": "repeat",
    "times": "repeat",
    "for": "repeat",
    "while": "repeat",
    "velocity": "speed",
}


def suggest(word: str) -> str | None:
    """The operation nearest to a misspelt one, if any is close."""
    if word.lower() in SYNONYMS:
        return SYNONYMS[word.lower()]
    matches = difflib.get_close_matches(word.lower(), KEYWORDS, n=1, cutoff=0.6)
    return matches[0] if matches else None


def number_hint(text: str) -> str:
    """A hint for the usual near-numbers: a decimal comma, a unit written after the number."""
    if DECIMAL_COMMA.fullmatch(text):
        return f"; write decimals with a point: '{text.replace(',', '.')}'"
    prefix = NUMBER.match(text)
    if prefix and prefix.end() < len(text):
        return f"; write the number alone ('{prefix.group()}'): units are m, degrees and s"
    return ""
