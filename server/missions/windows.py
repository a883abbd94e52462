"""Communication windows of a delay line, and when a message sent at t may depart.

A window is either a list of intervals or a period with an open span, in seconds from the
run's start (up and down lines have their own, as around a solar conjunction):

    {"intervals": [[open_s, close_s], ...]}            sorted, non-overlapping, open < close
    {"period_s": P, "open_s": O, "offset_s": F}        open in [F + kP, F + kP + O), k = 0, 1, ..

`None` means always open.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    field_validator,
    model_validator,
)

# a day's worth of seconds is the longest delay; windows may plan a year ahead
HORIZON_S = 366 * 86400.0
MAX_INTERVALS = 10_000

Seconds = Annotated[float, Field(ge=0, le=HORIZON_S, allow_inf_nan=False)]


class IntervalWindow(BaseModel):
    model_config = ConfigDict(extra="forbid")
    intervals: list[tuple[Seconds, Seconds]] = Field(max_length=MAX_INTERVALS)

    @field_validator("intervals")
    @classmethod
    def _sorted_and_disjoint(cls, value: list[tuple[float, float]]) -> list[tuple[float, float]]:
        previous_close = -math.inf
        for i, (open_s, close_s) in enumerate(value):
            if close_s <= open_s:
                raise ValueError(f"interval {i}: close_s must be greater than open_s")
            if open_s < previous_close:
                raise ValueError(f"interval {i}: intervals must be sorted and not overlap")
            previous_close = close_s
        return value


class PeriodicWindow(BaseModel):
    model_config = ConfigDict(extra="forbid")
    period_s: float = Field(gt=0, le=HORIZON_S, allow_inf_nan=False)
    open_s: float = Field(gt=0, le=HORIZON_S, allow_inf_nan=False)
    offset_s: float = Field(default=0.0, ge=0, le=HORIZON_S, allow_inf_nan=False)

    @model_validator(mode="after")
    def _open_within_period(self) -> PeriodicWindow:
        if self.open_s > self.period_s:
            raise ValueError("open_s must be at most period_s")
        return self


def _window_tag(value: Any) -> Literal["intervals", "periodic"]:
    if isinstance(value, dict):
        return "intervals" if "intervals" in value else "periodic"
    # not hasattr: a pydantic model's __getattr__ builds an error for each field it lacks
    return "intervals" if isinstance(value, IntervalWindow) else "periodic"


Window = Annotated[
    Annotated[IntervalWindow, Tag("intervals")] | Annotated[PeriodicWindow, Tag("periodic")],
    Discriminator(_window_tag),
]


class Windows(BaseModel):
    """Windows of the up (Earth to rover) and down lines; a missing one is always open."""

    model_config = ConfigDict(extra="forbid")
    up: Window | None = None
    down: Window | None = None


def departure_s(window: IntervalWindow | PeriodicWindow | None, t: float) -> float | None:
    """The first instant >= t [s from the run's start] at which the window is open, or None
    if it never opens again."""
    if window is None:
        return t
    if isinstance(window, PeriodicWindow):
        if t < window.offset_s:
            return window.offset_s
        phase = (t - window.offset_s) % window.period_s
        if phase < window.open_s:
            return t
        return t + (window.period_s - phase)
    for open_s, close_s in window.intervals:
        if t < close_s:
            return max(t, open_s)
    return None
