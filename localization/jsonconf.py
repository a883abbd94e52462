"""Frozen dataclasses to and from JSON, with errors that name the file and the field.

Every tuning block of the localizer is a frozen dataclass whose fields have defaults. A JSON
object may give any subset of the fields; an unknown field, or a value of the wrong type, is an
error naming the source (a file path or a label) and the dotted field path, e.g.
``tuning.json: matcher.gate_chi2: expected a number, got 'high'``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import types
import typing
from typing import Any, TypeVar

T = TypeVar("T")


class ConfigError(ValueError):
    """A configuration document is malformed; the message names the source and the field."""

    def __init__(self, source: str, field: str, problem: str) -> None:
        super().__init__(f"{source}: {field}: {problem}" if field else f"{source}: {problem}")
        self.source = source
        self.field = field
        self.problem = problem


def read_json_file(path: str | os.PathLike[str]) -> Any:
    """Parse a JSON file; a missing file or a syntax error is a ConfigError naming the file."""
    source = os.fspath(path)
    try:
        with open(source, encoding="utf-8") as handle:
            return json.load(handle)
    except OSError as error:
        raise ConfigError(source, "", f"cannot read: {error.strerror}") from error
    except json.JSONDecodeError as error:
        raise ConfigError(
            source, "", f"invalid JSON at line {error.lineno} column {error.colno}"
        ) from error


def _convert(value: Any, hint: Any, source: str, field: str) -> Any:
    """Check `value` against the type `hint` and convert lists to tuples."""
    origin = typing.get_origin(hint)
    if dataclasses.is_dataclass(hint) and isinstance(hint, type):
        return dataclass_from_dict(hint, value, source, field)
    if origin in (typing.Union, types.UnionType):
        arguments = typing.get_args(hint)
        if value is None and type(None) in arguments:
            return None
        errors = []
        for argument in arguments:
            if argument is type(None):
                continue
            try:
                return _convert(value, argument, source, field)
            except ConfigError as error:
                errors.append(error.problem)
        raise ConfigError(source, field, "; ".join(errors))
    if origin is tuple:
        arguments = typing.get_args(hint)
        if not isinstance(value, list | tuple):
            raise ConfigError(source, field, f"expected a list, got {value!r}")
        if len(arguments) == 2 and arguments[1] is Ellipsis:
            return tuple(
                _convert(item, arguments[0], source, f"{field}[{index}]")
                for index, item in enumerate(value)
            )
        if len(value) != len(arguments):
            raise ConfigError(source, field, f"expected {len(arguments)} items, got {len(value)}")
        return tuple(
            _convert(item, argument, source, f"{field}[{index}]")
            for index, (item, argument) in enumerate(zip(value, arguments, strict=True))
        )
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(source, field, f"expected a number, got {value!r}")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(source, field, f"expected an integer, got {value!r}")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(source, field, f"expected true or false, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(source, field, f"expected a string, got {value!r}")
        return value
    return value


def dataclass_from_dict(cls: type[T], data: Any, source: str, prefix: str = "") -> T:
    """Build the frozen dataclass `cls` from a JSON object, defaults filling absent fields.

    Raises ConfigError naming `source` and the dotted field path on an unknown field, a missing
    field without a default, or a value of the wrong type.
    """
    if not isinstance(data, dict):
        raise ConfigError(source, prefix, f"expected an object, got {data!r}")
    hints = typing.get_type_hints(cls)
    fields = {field.name: field for field in dataclasses.fields(cls)}  # type: ignore[arg-type]
    for name in data:
        if name not in fields:
            raise ConfigError(source, _join(prefix, name), "unknown field")
    values = {}
    for name, field in fields.items():
        path = _join(prefix, name)
        if name in data:
            values[name] = _convert(data[name], hints[name], source, path)
        elif field.default is dataclasses.MISSING and field.default_factory is dataclasses.MISSING:
            raise ConfigError(source, path, "missing")
    try:
        return cls(**values)
    except ValueError as error:
        raise ConfigError(source, prefix or cls.__name__, str(error)) from error


def dataclass_to_dict(instance: Any) -> dict[str, Any]:
    """The JSON object of a dataclass (tuples become lists), the inverse of dataclass_from_dict."""
    return _plain(dataclasses.asdict(instance))


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {key: _plain(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(item) for item in value]
    return value


def _join(prefix: str, name: str) -> str:
    return f"{prefix}.{name}" if prefix else name
