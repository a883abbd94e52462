"""A verdict on one objective: pending, then met (when, the evidence) or failed (why), once."""

from __future__ import annotations

import enum
from collections.abc import Iterable
from dataclasses import dataclass, field


class Status(enum.StrEnum):
    pending = "pending"
    met = "met"
    failed = "failed"


@dataclass
class Verdict:
    index: int
    kind: str
    title: str
    status: Status = Status.pending
    at: float | None = None  # when it was decided [s since the epoch]
    evidence: list[str] = field(default_factory=list)
    reason: str | None = None

    def meet(self, at: float, evidence: Iterable[str]) -> None:
        if self.status is Status.pending:
            self.status, self.at, self.evidence = Status.met, at, list(evidence)

    def fail(self, at: float, reason: str, evidence: Iterable[str] = ()) -> None:
        if self.status is Status.pending:
            self.status, self.at, self.reason = Status.failed, at, reason
            self.evidence = list(evidence)
