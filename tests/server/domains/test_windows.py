"""Communication windows: when a message sent at t may depart."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from server.missions.windows import IntervalWindow, PeriodicWindow, departure_s


def test_always_open() -> None:
    assert departure_s(None, 12.5) == 12.5


def test_intervals() -> None:
    window = IntervalWindow(intervals=[(10, 20), (30, 40)])
    assert departure_s(window, 0) == 10
    assert departure_s(window, 15) == 15
    assert departure_s(window, 20) == 30  # a window is closed at its end
    assert departure_s(window, 41) is None


def test_periodic() -> None:
    window = PeriodicWindow(period_s=100, open_s=30, offset_s=50)
    assert departure_s(window, 0) == 50
    assert departure_s(window, 60) == 60
    assert departure_s(window, 80) == 150
    assert departure_s(window, 179.5) == 179.5


@given(
    period=st.floats(1, 1e4),
    fraction=st.floats(0.01, 1),
    offset=st.floats(0, 1e4),
    t=st.floats(0, 1e5),
)
def test_periodic_departs_at_the_first_open_instant(
    period: float, fraction: float, offset: float, t: float
) -> None:
    window = PeriodicWindow(period_s=period, open_s=period * fraction, offset_s=offset)
    departure = departure_s(window, t)
    assert departure is not None and departure >= t
    phase = (departure - offset) % period
    # open at departure (up to rounding at the edge of a span)
    assert departure >= offset
    assert phase < window.open_s + 1e-6 * period or abs(phase - period) < 1e-6 * period
    # and closed all the way from t to it
    if departure > t:
        assert t < offset or (t - offset) % period >= window.open_s
