"""Landmark memory in the rover frame: propagated by odometry, pruned, merged with new sightings.

Each entry is an Observation (position and covariance in the rover frame, candidate identities)
with its age. When the rover moves `distance` [m] along an arc turning by `turn` [rad], a
remembered point p becomes

    p' = R(-turn) (p - c),    c = distance (cos(turn / 2), sin(turn / 2))

(the chord c of the arc, then the frame's rotation; the dissertation's eqs. 5.5-5.6 shift after
rotating and in the wrong axis). Its covariance becomes F C F^T + G Q G^T with F = dp'/dp,
G = dp'/d(distance, turn) and Q the odometry's variance (`OdometryNoise`, the same model the
Kalman filter predicts with), so it only grows until the point is
seen again. Entries whose largest standard deviation passes `max_std` are dropped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from .detection import Observation
from .jsonconf import dataclass_from_dict, dataclass_to_dict
from .odometry import OdometryNoise


@dataclass(frozen=True)
class MemoryParams:
    max_std: float = 0.35  # drop an entry whose largest standard deviation passes this [m]
    max_age: float = 20.0  # drop an entry not seen for this long [s]
    merge_chi2: float = 9.21  # a new sighting this close (2 dof, 99 %) replaces an old one,
    merge_distance: float = 0.25  # and so does one this close [m], plus merge_fraction
    merge_fraction: float = 0.08  # of the range (same-coloured balls stand metres apart)
    capacity: int = 16


def propagate_point(
    p: np.ndarray, distance: float, turn: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A rover-frame point (2,) after the rover's motion, with F = dp'/dp and G = dp'/du."""
    c, s = math.cos(turn), math.sin(turn)
    back = np.array([[c, s], [-s, c]])  # R(-turn)
    half_c, half_s = math.cos(turn / 2.0), math.sin(turn / 2.0)
    chord = distance * np.array([half_c, half_s])
    shifted = p - chord
    moved = back @ shifted
    d_back = np.array([[-s, c], [-c, -s]])  # d R(-turn) / d turn
    g_distance = -back @ np.array([half_c, half_s])
    g_turn = d_back @ shifted - back @ (distance * 0.5 * np.array([-half_s, half_c]))
    return moved, back, np.column_stack([g_distance, g_turn])


@dataclass(frozen=True)
class Entry:
    """A remembered sighting and the time since it was last seen [s]."""

    observation: Observation
    age: float = 0.0
    fresh: bool = True  # seen in the latest frame


class LandmarkMemory:
    """The remembered sightings; see the module docstring."""

    def __init__(self, params: MemoryParams, noise: OdometryNoise | None = None) -> None:
        self.params = params
        self.noise = noise or OdometryNoise()
        self.entries: list[Entry] = []

    def propagate(self, distance: float, turn: float, dt: float) -> None:
        """Move every entry by the rover's motion (distance [m], turn [rad]) over dt [s]."""
        q = self.noise.covariance(distance, turn, dt)
        moved = []
        for entry in self.entries:
            obs = entry.observation
            position, f, g = propagate_point(obs.position, distance, turn)
            cov = f @ obs.covariance @ f.T + g @ q @ g.T
            new = replace(obs, x=float(position[0]), y=float(position[1]), cov=_cov_tuple(cov))
            moved.append(Entry(new, entry.age + dt, entry.fresh))
        self.entries = moved
        self.prune()

    def add(self, observations: list[Observation]) -> None:
        """Merge a frame's sightings: each replaces the closest matching old entry, else is new."""
        p = self.params
        old = [replace(entry, fresh=False) for entry in self.entries]
        used: set[int] = set()
        for obs in observations:
            best, best_d2 = -1, p.merge_chi2
            for i, entry in enumerate(old):
                if i in used or not _share_identity(entry.observation, obs):
                    continue
                gap = obs.position - entry.observation.position
                d2 = float(
                    gap @ np.linalg.solve(obs.covariance + entry.observation.covariance, gap)
                )
                near = p.merge_distance + p.merge_fraction * float(np.linalg.norm(obs.position))
                if float(np.linalg.norm(gap)) < near:
                    d2 = min(d2, p.merge_chi2 * float(np.linalg.norm(gap)) / near)
                if d2 < best_d2:
                    best, best_d2 = i, d2
            if best >= 0:
                used.add(best)
                merged = _merge_candidates(old[best].observation.candidates, obs.candidates)
                old[best] = Entry(replace(obs, candidates=merged), 0.0, True)
            else:
                old.append(Entry(obs, 0.0, True))
        self.entries = old
        self.prune()

    def prune(self) -> None:
        """Drop entries too uncertain or too old; keep at most `capacity`, the least uncertain."""
        p = self.params
        kept = [
            e
            for e in self.entries
            if e.age <= p.max_age and _largest_std(e.observation) <= p.max_std
        ]
        kept.sort(key=lambda e: float(np.trace(e.observation.covariance)))
        self.entries = kept[: p.capacity]

    def best(self, count: int) -> list[Entry]:
        """Up to `count` remembered entries, least uncertain first."""
        return self.entries[:count]

    def to_dict(self) -> dict[str, Any]:
        return {
            "params": dataclass_to_dict(self.params),
            "noise": dataclass_to_dict(self.noise),
            "entries": [
                {"observation": e.observation.to_dict(), "age": e.age, "fresh": e.fresh}
                for e in self.entries
            ],
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "<memory>") -> LandmarkMemory:
        memory = cls(
            dataclass_from_dict(MemoryParams, data["params"], source, "params"),
            dataclass_from_dict(OdometryNoise, data["noise"], source, "noise"),
        )
        memory.entries = [
            Entry(Observation.from_dict(e["observation"]), float(e["age"]), bool(e["fresh"]))
            for e in data["entries"]
        ]
        return memory


def _cov_tuple(cov: np.ndarray) -> tuple[tuple[float, float], tuple[float, float]]:
    sym = 0.5 * (cov + cov.T)
    return ((float(sym[0, 0]), float(sym[0, 1])), (float(sym[1, 0]), float(sym[1, 1])))


def _largest_std(obs: Observation) -> float:
    return math.sqrt(max(float(np.linalg.eigvalsh(obs.covariance)[-1]), 0.0))


def _share_identity(a: Observation, b: Observation) -> bool:
    return a.kind == b.kind and bool({n for n, _ in a.candidates} & {n for n, _ in b.candidates})


def _merge_candidates(
    old: tuple[tuple[str, float], ...], new: tuple[tuple[str, float], ...], keep: int = 3
) -> tuple[tuple[str, float], ...]:
    """Certainties of the union, weighted 0.6 new and 0.4 old, best `keep`, summing to 1."""
    weights: dict[str, float] = {}
    for name, p in old:
        weights[name] = weights.get(name, 0.0) + 0.4 * p
    for name, p in new:
        weights[name] = weights.get(name, 0.0) + 0.6 * p
    ranked = sorted(weights.items(), key=lambda item: (-item[1], item[0]))[:keep]
    total = sum(p for _, p in ranked)
    return tuple((name, p / total) for name, p in ranked)
