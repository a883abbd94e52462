"""The `.msg` definitions of every type the link carries, one source for rosapi, MCAP and docs.

The files live beside this module in `msgdefs/<package>/<Type>.msg` and are read as package
data. `definition(type)` gives one file's text; `full_text(type)` the ROS 1 "full text" that
rosapi and bag files carry: the type's own text, then for each type it uses (depth first, each
once) a line of 80 `=`, `MSG: pkg/Type` and that type's text, as genmsg writes it.
`MissingDefinition` names a type the project has no file for (it is never invented).
"""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass
from importlib import resources

PRIMITIVES = frozenset(
    {
        "bool",
        "byte",
        "char",
        "int8",
        "uint8",
        "int16",
        "uint16",
        "int32",
        "uint32",
        "int64",
        "uint64",
        "float32",
        "float64",
        "string",
        "time",
        "duration",
    }
)
SEPARATOR = "=" * 80
TYPE_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*/[A-Za-z][A-Za-z0-9_]*$")
_LINE = re.compile(r"^\s*([A-Za-z][A-Za-z0-9_/]*)(\[(\d*)\])?\s+([A-Za-z][A-Za-z0-9_]*)\s*(=.*)?$")


class MissingDefinition(LookupError):
    """The project has no `.msg` file for this type."""

    def __init__(self, ros_type: str) -> None:
        super().__init__(f"no message definition for {ros_type!r}")
        self.ros_type = ros_type


def _folder() -> resources.abc.Traversable:
    return resources.files("rover_agent") / "msgdefs"


@functools.cache
def known_types() -> tuple[str, ...]:
    """Every type with a definition, as `pkg/Type`, sorted."""
    names = []
    for package in _folder().iterdir():
        if package.is_dir():
            names += [
                f"{package.name}/{item.name[:-4]}"
                for item in package.iterdir()
                if item.name.endswith(".msg")
            ]
    return tuple(sorted(names))


@functools.cache
def definition(ros_type: str) -> str:
    """The text of one `.msg` file (raises MissingDefinition)."""
    if not TYPE_NAME.match(ros_type) or ros_type not in known_types():
        raise MissingDefinition(ros_type)
    package, name = ros_type.split("/")
    return (_folder() / package / f"{name}.msg").read_text(encoding="utf-8")


def resolve(field_type: str, package: str) -> str:
    """A field's type as `pkg/Type`: `Header` is std_msgs', a bare name is the same package's."""
    if "/" in field_type:
        return field_type
    if field_type == "Header":
        return "std_msgs/Header"
    return f"{package}/{field_type}"


@dataclass(frozen=True)
class Field:
    """A field: its type (`pkg/Type` or a primitive), name, and array length (-1: not an
    array, 0: of any length, N: exactly N)."""

    type: str
    name: str
    array_length: int = -1


@dataclass(frozen=True)
class Constant:
    type: str
    name: str
    value: str


@functools.cache
def parse(ros_type: str) -> tuple[tuple[Field, ...], tuple[Constant, ...]]:
    """The fields and constants of one definition, in order."""
    package = ros_type.split("/")[0]
    fields: list[Field] = []
    constants: list[Constant] = []
    for line in definition(ros_type).splitlines():
        raw_constant = re.match(r"^\s*string\s+([A-Za-z][A-Za-z0-9_]*)\s*=(.*)$", line)
        if raw_constant is not None:  # a string constant keeps its '#' and spaces
            constants.append(Constant("string", raw_constant.group(1), raw_constant.group(2)))
            continue
        match = _LINE.match(line.split("#", 1)[0])
        if match is None:
            continue
        base, array, length, name, value = match.groups()
        if value is not None:
            constants.append(Constant(base, name, value[1:].strip()))
            continue
        kind = base if base in PRIMITIVES else resolve(base, package)
        fields.append(Field(kind, name, -1 if array is None else int(length or 0)))
    return tuple(fields), tuple(constants)


def dependencies(ros_type: str) -> list[str]:
    """The message types `ros_type`'s fields use, directly: in order of first use."""
    found: list[str] = []
    for field in parse(ros_type)[0]:
        if field.type not in PRIMITIVES and field.type not in found:
            found.append(field.type)
    return found


@functools.cache
def all_dependencies(ros_type: str) -> tuple[str, ...]:
    """Every type `ros_type` uses, depth first, each once (genmsg's order)."""
    order: list[str] = []

    def visit(name: str) -> None:
        for used in dependencies(name):
            if used not in order:
                order.append(used)
                visit(used)

    visit(ros_type)
    return tuple(order)


@functools.cache
def full_text(ros_type: str) -> str:
    """The ROS 1 full text of a type (raises MissingDefinition for it or a type it uses)."""
    text = definition(ros_type) + "\n"
    for used in all_dependencies(ros_type):
        text += f"{SEPARATOR}\nMSG: {used}\n{definition(used)}\n"
    return text[:-1]  # genmsg drops the last newline it added
