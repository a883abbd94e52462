"""Channels: transmissivity and noise maps, received power, capacity, link graphs.

Received power (eq. 2.1): ``P_rx = P_tx / d^2 * prod(M[c] for c in supercover)``.
Capacity (eq. 2.2, Shannon-Hartley): ``BR = B log2(1 + P_rx / P_N)``, with ``P_N`` the
channel's noise floor plus the noise map at the receiver. A directed edge exists where the
capacity reaches the channel's minimum rate; one agent per connected group transmits at a
time, so each member of a group of k gets 1/k of the airtime (the radios; optical beams
do not interfere, section 2.2.2, and ``comms`` gives them all the time).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from teamsim.building import LOW, WALL, Building
from teamsim.config import ChannelParams, NoiseSource, Transmissivity
from teamsim.geometry import line_cells, line_product, products_from


def received_power(
    p_tx_w: float, transmissivity: float, distance_m: float, floor_m: float
) -> float:
    """Eq. 2.1 [W]; distances under ``floor_m`` count as ``floor_m`` (same cell)."""
    d = max(distance_m, floor_m)
    return p_tx_w * transmissivity / (d * d)


def capacity_bps(bandwidth_hz: float, p_rx_w: float, p_noise_w: float) -> float:
    """Eq. 2.2: Shannon-Hartley capacity [bit/s]."""
    return bandwidth_hz * math.log2(1.0 + p_rx_w / p_noise_w)


def transmissivity_map(building: Building, t: Transmissivity) -> np.ndarray:
    """Per-cell transmissivity (H, W) in [0, 1] for one channel."""
    m = np.ones(building.code.shape, dtype=np.float64)
    m[building.smoke] = t.smoke
    m[building.code == LOW] = t.low
    m[building.code == WALL] = t.wall
    return m


@lru_cache(maxsize=64)
def _noise_cached(key: bytes, shape: tuple[int, int], res: float, sources: tuple) -> np.ndarray:
    grid = np.frombuffer(key, dtype=np.float64).reshape(shape)
    noise = np.zeros(shape, dtype=np.float64)
    rows, cols = np.indices(shape)
    for (r, c), power in sources:
        through = products_from(grid, (r, c))
        d2 = np.maximum(((rows - r) ** 2 + (cols - c) ** 2) * res * res, res * res)
        noise += power * through / d2
    return noise


def noise_map(
    building: Building,
    m: np.ndarray,
    sources: tuple[NoiseSource, ...] | list[NoiseSource],
    channel: str,
    cropped: bool = False,
) -> np.ndarray:
    """Received noise [W] at every cell of ``m`` from the sources on ``channel`` (fig. 2.4).

    ``cropped``: ``m`` is the floor without the sensor margin."""
    off = building.pad if cropped else 0
    mine = tuple(
        ((r - off, c - off), s.power_w)
        for s in sources
        if channel in s.channels
        for r, c in [building.cell(s.x, s.y)]
    )
    if not mine:
        return np.zeros(m.shape, dtype=np.float64)
    return _noise_cached(m.tobytes(), m.shape, building.resolution_m, mine)


class ChannelField:
    """Everything needed to price a link on one channel.

    The received noise is evaluated lazily, at the cells where receivers stand (eq. 2.1
    from each source), and cached; ``noise_map`` draws the whole map for plots.
    """

    def __init__(
        self,
        name: str,
        params: ChannelParams,
        transmissivity: np.ndarray,
        sources: tuple[tuple[tuple[int, int], float], ...],
        res_m: float,
    ) -> None:
        self.name = name
        self.params = params
        self.transmissivity = transmissivity
        self.sources = sources
        self.res_m = res_m
        self._noise: dict[tuple[int, int], float] = {}

    def noise_at(self, cell: tuple[int, int]) -> float:
        """Noise [W] from every source received at ``cell`` (without the floor)."""
        hit = self._noise.get(cell)
        if hit is None:
            hit = 0.0
            for src, power in self.sources:
                through = line_product(self.transmissivity, src, cell)
                d = math.hypot(src[0] - cell[0], src[1] - cell[1]) * self.res_m
                hit += received_power(power, through, d, self.res_m)
            self._noise[cell] = hit
        return hit


def channel_field(
    building: Building,
    name: str,
    params: ChannelParams,
    t: Transmissivity,
    sources: list[NoiseSource],
) -> ChannelField:
    m = transmissivity_map(building, t)
    mine = tuple((building.cell(s.x, s.y), s.power_w) for s in sources if name in s.channels)
    return ChannelField(name, params, m, mine, building.resolution_m)


def link_rates(
    cells: list[tuple[int, int]],
    radios: dict[str, list[bool]],
    fields: dict[str, ChannelField],
    res_m: float,
) -> dict[str, np.ndarray]:
    """Directed capacity matrices (n, n) [bit/s] per channel: 0 where no edge.

    ``rates[ch][i, j]`` is what j hears from i; the noise is j's, so links can be one-way.
    The supercover of each pair is gathered once for every channel.
    """
    n = len(cells)
    names = list(fields)
    maps = [fields[c].transmissivity for c in names]
    out = {c: np.zeros((n, n), dtype=np.float64) for c in names}
    for i in range(n):
        for j in range(i + 1, n):
            if cells[i] == cells[j]:
                through = [float(m[cells[i]]) for m in maps]
            else:
                rows, cols = line_cells(cells[i], cells[j])
                through = [float(np.prod(m[rows, cols])) for m in maps]
            d = math.hypot(cells[i][0] - cells[j][0], cells[i][1] - cells[j][1]) * res_m
            for k, c in enumerate(names):
                if through[k] <= 0.0 or not (radios[c][i] and radios[c][j]):
                    continue
                p = fields[c].params
                p_rx = received_power(p.tx_power_w, float(through[k]), d, res_m)
                for a, b in ((i, j), (j, i)):
                    noise = p.noise_floor_w + fields[c].noise_at(cells[b])
                    rate = capacity_bps(p.bandwidth_hz, p_rx, noise)
                    if rate >= p.min_rate_bps:
                        out[c][a, b] = rate
    return out


def groups(rates: np.ndarray) -> np.ndarray:
    """Label (n,) of each agent's connected group, ignoring edge direction."""
    n = rates.shape[0]
    label = np.arange(n)
    linked = (rates > 0) | (rates.T > 0)
    changed = True
    while changed:
        changed = False
        for i in range(n):
            for j in range(n):
                if linked[i, j] and label[j] < label[i]:
                    label[i] = label[j]
                    changed = True
    return label


def airtime_share(rates: np.ndarray) -> np.ndarray:
    """Fraction (n,) of time each agent may transmit: 1 / size of its group."""
    label = groups(rates)
    sizes = np.bincount(label, minlength=label.size)
    return 1.0 / sizes[label]
