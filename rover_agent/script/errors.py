"""Script errors: every problem found in a script, each with its 1-based line and column."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True, order=True)
class ScriptIssue:
    """One problem in a script: where (1-based line and column, in characters) and what."""

    line: int
    column: int
    message: str

    def to_dict(self) -> dict[str, Any]:
        """The JSON shape the server answers with: `{"line", "column", "message"}`."""
        return {"line": self.line, "column": self.column, "message": self.message}

    def __str__(self) -> str:
        return f"line {self.line}, column {self.column}: {self.message}"


class ScriptError(ValueError):
    """A script was refused; `.issues` lists every problem found, in source order."""

    def __init__(self, issues: list[ScriptIssue]) -> None:
        if not issues:
            raise ValueError("a ScriptError needs at least one issue")
        self.issues = sorted(issues)
        super().__init__("; ".join(str(issue) for issue in self.issues))

    def to_detail(self) -> list[dict[str, Any]]:
        """The issues as JSON, e.g. for a 422 answer's `detail`."""
        return [issue.to_dict() for issue in self.issues]
