"""The shared state of a running mission: the building, the agents, the links, the clock.

Behaviours and communications read and change it through the helpers here: sensing,
cached distance fields, issuing commands into an agent's own pool.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from teamsim.agent import Agent, passable
from teamsim.building import FREE, LOW, UNKNOWN, WALL, Building
from teamsim.cloud import CloudState
from teamsim.commands import new_command
from teamsim.config import SimConfig
from teamsim.planner import distance_field
from teamsim.radio import ChannelField
from teamsim.revisions import Revision, random_id
from teamsim.sensors import footprints, visible


@dataclass
class World:
    config: SimConfig
    building: Building
    agents: list[Agent]
    channels: dict[str, ChannelField]
    rng: np.random.Generator
    cloud: CloudState
    target: np.ndarray  # floor the rovers can reach: what must be mapped and imaged
    imaged_truth: np.ndarray
    time_s: float = 0.0
    rates: dict[str, np.ndarray] = field(default_factory=dict)
    shares: dict[str, np.ndarray] = field(default_factory=dict)
    # per data set, per pair: (rate [bit/s], channel, only edge?), from ``comms.rebuild_links``
    routes: dict[str, list[list[tuple[float, str, bool]]]] = field(default_factory=dict)
    base_mb: float = 0.0  # pictures at the base, not yet uploaded
    base_received_mb: float = 0.0
    events: list[dict[str, Any]] = field(default_factory=list)
    # how much of the mission leaned on each channel where nothing else reached (see
    # ``comms.USAGE``): what an ablation removing it could change at most
    usage: dict[str, float] = field(default_factory=dict)
    field_reuse_s: float = 3.0
    _fields: dict[tuple[str, str, tuple[int, int]], tuple[float, np.ndarray]] = field(
        default_factory=dict
    )
    _recent: dict[tuple[str, str, tuple[int, int]], tuple[float, np.ndarray]] = field(
        default_factory=dict
    )

    def __post_init__(self) -> None:
        code = self.building.code
        self._transparent = {
            "ground": (code != WALL).ravel(),
            "air": (code == FREE).ravel(),
            "fixed": (code != WALL).ravel(),
        }
        self._truth_flat = code.ravel()
        self._floor_flat = ((code == FREE) | (code == LOW)).ravel()
        self.by_name = {a.name: a for a in self.agents}
        self.base = next(a for a in self.agents if a.kind == "base")
        # A of eq. 2.5, the area to be searched [cells]: the base is told its size (the
        # building is seen from outside), never where the floor lies
        self.search_area_cells = max(1, int(self.target.sum()))

    # -- sensing -------------------------------------------------------------------------

    def sense(self, agent: Agent) -> None:
        """Update the agent's occupancy (ranger) and imaging (camera) grids from its pose."""
        b = self.building
        width = b.code.shape[1]
        r, c = agent.cell(b)
        flat = r * width + c
        transparent = self._transparent[agent.mobility]
        ranger, camera = agent.spec.ranger, agent.spec.camera
        if ranger is not None:
            prints = footprints(ranger.range_m / b.resolution_m, ranger.fov_rad, width)
            seen = visible(prints, transparent, flat, agent.heading)
            known = agent.occ.data.ravel()
            truth = self._truth_flat[seen]
            if np.any(known[seen] != truth):
                grid = agent.occ.data.copy()
                grid.ravel()[seen] = truth
                agent.occ = Revision(random_id(agent.rng), grid)
        if camera is not None and agent.memo.get("camera_on"):
            prints = footprints(camera.range_m / b.resolution_m, camera.fov_rad, width)
            seen = visible(prints, transparent, flat, agent.heading)
            seen = seen[self._floor_flat[seen]]
            if not agent.img.data.ravel()[seen].all():
                grid = agent.img.data.copy()
                grid.ravel()[seen] = True
                agent.img = Revision(random_id(agent.rng), grid)
                self.imaged_truth.ravel()[seen] = True

    # -- planning ------------------------------------------------------------------------

    def field(
        self, mobility: str, occ: Revision[np.ndarray], cell: tuple[int, int], owner: str = ""
    ) -> np.ndarray:
        """Distance field [cells] from ``cell`` on the map ``occ`` (``owner``'s map).

        Cached per map revision; a field from the same cell on an older map of the same
        owner is reused for ``field_reuse_s`` (that map only grows, so it errs by leaving new
        cells unreached). Another agent's map may not know the cell's surroundings at all.
        Planning runs on the floor plus a one-cell rim, not on the sensor margin.
        """
        key = (mobility, occ.id, cell)
        hit = self._fields.get(key)
        if hit is None:
            hit = self._recent.get((owner, mobility, cell))
            if hit is not None and self.time_s - hit[0] <= self.field_reuse_s:
                return hit[1]
        else:
            return hit[1]
        k = self.building.pad - 1
        crop = passable(occ.data, mobility)[k:-k, k:-k]
        f = np.full(occ.data.shape, np.inf)
        f[k:-k, k:-k] = distance_field(crop, (cell[0] - k, cell[1] - k))
        if len(self._fields) > 64:
            self._fields.clear()
            self._recent.clear()
        self._fields[key] = (self.time_s, f)
        self._recent[(owner, mobility, cell)] = (self.time_s, f)
        return f

    # -- commands ------------------------------------------------------------------------

    def issue(self, issuer: Agent, kind: str, agent: str, priority: int, **params: Any) -> str:
        """Add a command to ``issuer``'s pool; merges carry it to ``agent``."""
        cid = random_id(self.rng)[:12]
        cmd = new_command(cid, kind, agent, priority, issuer.name, self.time_s, **params)
        pool = dict(issuer.pool.data)
        pool[cid] = cmd
        issuer.set_pool(pool)
        self.events.append({"t": self.time_s, "event": "issued", "command": cmd.to_json()})
        return cid

    def note(self, **event: Any) -> None:
        self.events.append({"t": self.time_s, **event})

    # -- geometry helpers ----------------------------------------------------------------

    def distance_m(self, a: Agent, b: Agent) -> float:
        return math.hypot(a.x - b.x, a.y - b.y)


def empty_occupancy(shape: tuple[int, int]) -> np.ndarray:
    return np.full(shape, UNKNOWN, dtype=np.int8)
