"""The typed program a script parses into, its expansion into steps, and its canonical text.

Operations are frozen dataclasses in script units (metres, degrees, seconds, m/s). Each carries
its source `line` and `column`, which are left out of equality: a program printed back by
`Program.format()` and parsed again equals the original even though its lines moved.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, cast

from rover_agent.msgs import Script, ScriptOp, ScriptStep
from rover_agent.script.errors import ScriptError, ScriptIssue
from rover_agent.script.limits import ScriptLimits


@dataclass(frozen=True)
class Forward:
    """Drive straight ahead `distance_m` [m] (> 0)."""

    distance_m: float
    line: int = field(default=0, compare=False)
    column: int = field(default=0, compare=False)


@dataclass(frozen=True)
class Back:
    """Drive straight backwards `distance_m` [m] (> 0)."""

    distance_m: float
    line: int = field(default=0, compare=False)
    column: int = field(default=0, compare=False)


@dataclass(frozen=True)
class Turn:
    """Turn in place by `angle_deg` [deg], left (counter-clockwise) positive."""

    angle_deg: float
    line: int = field(default=0, compare=False)
    column: int = field(default=0, compare=False)


@dataclass(frozen=True)
class Goto:
    """Turn towards the yard point (x_m, y_m) [m] and drive straight to it."""

    x_m: float
    y_m: float
    line: int = field(default=0, compare=False)
    column: int = field(default=0, compare=False)


@dataclass(frozen=True)
class Face:
    """Turn in place, the shorter way, to the absolute heading `heading_deg` [deg from east]."""

    heading_deg: float
    line: int = field(default=0, compare=False)
    column: int = field(default=0, compare=False)


@dataclass(frozen=True)
class Speed:
    """Drive the following moves at `speed_mps` [m/s] (> 0)."""

    speed_mps: float
    line: int = field(default=0, compare=False)
    column: int = field(default=0, compare=False)


@dataclass(frozen=True)
class Wait:
    """Stand still for `duration_s` [s] (>= 0)."""

    duration_s: float
    line: int = field(default=0, compare=False)
    column: int = field(default=0, compare=False)


@dataclass(frozen=True)
class Capture:
    """Take a picture with `camera` (None: the rover's default camera)."""

    camera: str | None = None
    line: int = field(default=0, compare=False)
    column: int = field(default=0, compare=False)


@dataclass(frozen=True)
class Scan:
    """Turn in place until localized."""

    line: int = field(default=0, compare=False)
    column: int = field(default=0, compare=False)


Operation = Forward | Back | Turn | Goto | Face | Speed | Wait | Capture | Scan


@dataclass(frozen=True)
class Repeat:
    """Run `body` `count` times (count >= 0)."""

    count: int
    body: tuple[Statement, ...]
    line: int = field(default=0, compare=False)
    column: int = field(default=0, compare=False)


Statement = Operation | Repeat

# operation name <-> class and the names of its numeric arguments, in script order
OPERATION_NAMES: dict[type, str] = {
    Forward: "forward",
    Back: "back",
    Turn: "turn",
    Goto: "goto",
    Face: "face",
    Speed: "speed",
    Wait: "wait",
    Capture: "capture",
    Scan: "scan",
}
NUMERIC_FIELDS: dict[str, tuple[str, ...]] = {
    "forward": ("distance_m",),
    "back": ("distance_m",),
    "turn": ("angle_deg",),
    "goto": ("x_m", "y_m"),
    "face": ("heading_deg",),
    "speed": ("speed_mps",),
    "wait": ("duration_s",),
    "capture": (),
    "scan": (),
}
CLASSES: dict[str, type] = {name: cls for cls, name in OPERATION_NAMES.items()}


@dataclass(frozen=True)
class Step:
    """One step of the expanded program: its 0-based `index`, source `line` and operation."""

    index: int
    line: int
    operation: Operation

    @property
    def op(self) -> str:
        return OPERATION_NAMES[type(self.operation)]

    @property
    def args(self) -> tuple[float, ...]:
        """The numeric arguments in script order (units as in the script)."""
        return tuple(float(getattr(self.operation, name)) for name in NUMERIC_FIELDS[self.op])

    @property
    def camera(self) -> str:
        """The camera of a `capture` ("" for the default or another operation)."""
        return (self.operation.camera or "") if isinstance(self.operation, Capture) else ""


def format_number(value: float) -> str:
    """The shortest text that parses back to exactly `value` ("90", "0.25", "1e-07")."""
    if value.is_integer() and abs(value) < 1e15:
        return str(int(value))
    return repr(value)


@dataclass(frozen=True)
class Program:
    """A parsed script: top-level statements and, when parsed, the source text (not compared)."""

    body: tuple[Statement, ...]
    source: str = field(default="", compare=False, repr=False)

    def expand(self) -> list[Step]:
        """The flat list of steps, every `repeat` unrolled, each with its source line."""
        steps: list[Step] = []
        _expand_into(self.body, steps)
        return steps

    def step_count(self) -> int:
        """len(self.expand()) without building the list."""
        return sum(statement_size(statement) for statement in self.body)

    def format(self) -> str:
        """The canonical text: one operation a line, two-space indents, no comments."""
        lines: list[str] = []
        _format_into(self.body, 0, lines)
        return "".join(f"{text}\n" for text in lines)

    def relined(self) -> Program:
        """This program with the lines and columns of `format()`'s text, and it as source."""
        counter = [0]
        body = _reline(self.body, 0, counter)
        return Program(body, source=self.format())

    def to_message(self, message_id: str) -> dict[str, Any]:
        """The `marsyard_msgs/Script` message in rosbridge JSON form.

        The text travels with its expansion: `{"id", "text", "steps": [{"index", "line",
        "op", "args", "camera"}]}`; a program built in code (no source) sends `format()`.
        """
        program = self if self.source else self.relined()
        steps = [
            ScriptStep(
                index=s.index,
                line=s.line,
                op=cast(ScriptOp, s.op),
                args=list(s.args),
                camera=s.camera,
            )
            for s in program.expand()
        ]
        return Script(id=message_id, text=program.source, steps=steps).to_ros()

    @classmethod
    def from_message(cls, message: Any, limits: ScriptLimits | None = None) -> Program:
        """Parse a `marsyard_msgs/Script` message; its text is checked against `limits` again
        and its steps must be the text's expansion (ScriptError otherwise)."""
        from rover_agent.script.parser import parse_script  # the parser builds Programs

        script = Script.from_ros(message)
        program = parse_script(script.text, limits or ScriptLimits())
        expected = program.expand()
        if len(expected) != len(script.steps):
            issue = ScriptIssue(
                1, 1, f"message has {len(script.steps)} steps, its text {len(expected)}"
            )
            raise ScriptError([issue])
        for step, sent in zip(expected, script.steps, strict=True):
            ours = (step.index, step.line, step.op, list(step.args), step.camera)
            if ours != (sent.index, sent.line, sent.op, sent.args, sent.camera):
                issue = ScriptIssue(
                    max(step.line, 1), 1, f"message step {sent.index} does not match its text"
                )
                raise ScriptError([issue])
        return program


def statement_size(statement: Statement) -> int:
    """Number of steps a statement expands to."""
    if isinstance(statement, Repeat):
        return statement.count * sum(statement_size(inner) for inner in statement.body)
    return 1


def _expand_into(body: tuple[Statement, ...], steps: list[Step]) -> None:
    for statement in body:
        if isinstance(statement, Repeat):
            for _ in range(statement.count):
                _expand_into(statement.body, steps)
        else:
            steps.append(Step(len(steps), statement.line, statement))


def _operation_text(operation: Operation) -> str:
    name = OPERATION_NAMES[type(operation)]
    if isinstance(operation, Capture):
        return f"capture {operation.camera}" if operation.camera else "capture"
    numbers = [format_number(float(getattr(operation, f))) for f in NUMERIC_FIELDS[name]]
    return " ".join([name, *numbers])


def _format_into(body: tuple[Statement, ...], depth: int, lines: list[str]) -> None:
    indent = "  " * depth
    for statement in body:
        if isinstance(statement, Repeat):
            lines.append(f"{indent}repeat {statement.count} {{")
            _format_into(statement.body, depth + 1, lines)
            lines.append(f"{indent}}}")
        else:
            lines.append(indent + _operation_text(statement))


def _reline(body: tuple[Statement, ...], depth: int, counter: list[int]) -> tuple[Statement, ...]:
    out: list[Statement] = []
    for statement in body:
        counter[0] += 1
        line, column = counter[0], 2 * depth + 1
        if isinstance(statement, Repeat):
            inner = _reline(statement.body, depth + 1, counter)
            counter[0] += 1  # the closing brace
            out.append(replace(statement, body=inner, line=line, column=column))
        else:
            out.append(replace(statement, line=line, column=column))
    return tuple(out)
