"""Received power and capacity against hand computations; link graphs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from teamsim.building import from_rows
from teamsim.config import ChannelParams
from teamsim.radio import (
    ChannelField,
    airtime_share,
    capacity_bps,
    groups,
    link_rates,
    received_power,
)

ROWS = [
    "..........",
    "....#.....",
    "..........",
]


def test_received_power_is_tx_over_d_squared_times_transmissivity() -> None:
    assert received_power(2.0, 0.5, 4.0, 0.25) == pytest.approx(2.0 * 0.5 / 16.0)
    assert received_power(1.0, 1.0, 0.0, 0.5) == pytest.approx(4.0)  # same cell: floor distance


def test_capacity_is_shannon_hartley() -> None:
    assert capacity_bps(1e6, 3e-6, 1e-6) == pytest.approx(2e6)  # log2(1 + 3) = 2
    assert capacity_bps(4000.0, 1.0, 1.0) == pytest.approx(4000.0)


def field(building, wall_t: float, noise_sources=()) -> ChannelField:
    m = np.ones(building.code.shape)
    m[building.code == 3] = wall_t
    return ChannelField("x", ChannelParams(1e6, 1.0, 1e-3, 1e5), m, tuple(noise_sources), 1.0)


def test_link_rates_follow_eq_2_1_and_2_2_and_walls_block() -> None:
    b = from_rows(ROWS, 1.0, pad=1)
    a, c, d = (b.cell(0.5, 1.5)), (b.cell(3.5, 1.5)), (b.cell(6.5, 1.5))  # d behind the wall
    clear = field(b, 0.0)
    rates = link_rates([a, c, d], {"x": [True] * 3}, {"x": clear}, 1.0)["x"]
    want = 1e6 * math.log2(1 + (1.0 / 9.0) / 1e-3)
    assert rates[0, 1] == pytest.approx(want) and rates[1, 0] == pytest.approx(want)
    assert rates[0, 2] == 0 and rates[1, 2] == 0, "the wall blocks"
    half = field(b, 0.5)
    rates = link_rates([a, d], {"x": [True, True]}, {"x": half}, 1.0)["x"]
    assert rates[0, 1] == pytest.approx(1e6 * math.log2(1 + 0.5 / 36.0 / 1e-3))


def test_noise_at_the_receiver_makes_a_link_one_way() -> None:
    b = from_rows(ROWS, 1.0, pad=1)
    a, c = b.cell(0.5, 0.5), b.cell(9.5, 0.5)
    loud = field(b, 0.0, noise_sources=[((c[0], c[1] + 0), 0.5)])
    rates = link_rates([a, c], {"x": [True, True]}, {"x": loud}, 1.0)["x"]
    assert rates[1, 0] > 0 and rates[0, 1] == 0


def test_groups_share_airtime() -> None:
    rates = np.zeros((4, 4))
    rates[0, 1] = 5.0
    rates[2, 1] = 1.0
    assert list(groups(rates)) == [0, 0, 0, 3]
    assert list(airtime_share(rates)) == pytest.approx([1 / 3, 1 / 3, 1 / 3, 1.0])
