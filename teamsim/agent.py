"""An agent: its body (pose, battery, storage), its knowledge (four revisions) and motion.

Agents are points on the grid that follow paths of cells; they turn toward the next cell at
their turn rate and drive only once roughly facing it. Sensing happens at sub-steps short
enough that a range sensor or camera never skips a cell as the agent moves or turns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from teamsim.building import FREE, LOW, Building
from teamsim.commands import Command, Pool
from teamsim.config import AgentKind
from teamsim.geometry import wrap_angle
from teamsim.revisions import Revision, StatusTable, random_id


@dataclass
class Nav:
    """Where an agent is heading and how it is getting on."""

    goal: tuple[int, int] | None = None
    path: list[tuple[int, int]] = field(default_factory=list)
    chosen_s: float = 0.0
    best_left: float = math.inf
    progress_s: float = 0.0
    blacklist: list[tuple[int, int]] = field(default_factory=list)


@dataclass
class Agent:
    name: str
    kind: str
    spec: AgentKind
    index: int
    x: float
    y: float
    heading: float
    speed_mps: float
    energy_wh: float
    rng: np.random.Generator
    occ: Revision[np.ndarray]
    img: Revision[np.ndarray]
    status: Revision[StatusTable]
    pool: Revision[Pool]
    storage_mb: float = 0.0
    recorded_mb: float = 0.0
    seq: int = 0
    nav: Nav = field(default_factory=Nav)
    active: Command | None = None
    memo: dict[str, Any] = field(default_factory=dict)

    @property
    def mobility(self) -> str:
        return self.spec.locomotion.mobility

    def cell(self, b: Building) -> tuple[int, int]:
        return b.cell(self.x, self.y)

    def set_pool(self, pool: Pool) -> None:
        if pool is not self.pool.data and pool != self.pool.data:
            self.pool = Revision(random_id(self.rng), pool)

    def energy_fraction(self) -> float:
        return self.energy_wh / self.spec.battery.capacity_wh


def passable(known: np.ndarray, mobility: str) -> np.ndarray:
    """Cells an agent of ``mobility`` may plan through on a known map (unknown: never)."""
    if mobility == "ground":
        return (known == FREE) | (known == LOW)
    return known == FREE


def move_along(agent: Agent, b: Building, dt: float, sense: Any) -> float:
    """Follow ``agent.nav.path`` for ``dt`` seconds, calling ``sense()`` at each sub-step.

    Returns the distance travelled [m].
    """
    loco = agent.spec.locomotion
    res = b.resolution_m
    travelled = 0.0
    time_left = dt
    # sub-steps: at most half a cell of travel or a sixth of a turn-second each
    max_step_m = 0.5 * res * 2
    while time_left > 1e-9 and agent.nav.path:
        target = b.centre(agent.nav.path[0])
        dx, dy = target[0] - agent.x, target[1] - agent.y
        dist = math.hypot(dx, dy)
        if dist < 1e-6:
            agent.nav.path.pop(0)
            continue
        want = math.atan2(dy, dx)
        err = wrap_angle(want - agent.heading)
        if abs(err) > math.pi / 4:
            turn = min(abs(err), loco.turn_rate_rps * time_left, 0.35)
            agent.heading = wrap_angle(agent.heading + math.copysign(turn, err))
            time_left -= turn / loco.turn_rate_rps
            sense()
            continue
        agent.heading = want
        step = min(dist, agent.speed_mps * time_left, max_step_m)
        agent.x += dx / dist * step
        agent.y += dy / dist * step
        travelled += step
        time_left -= step / agent.speed_mps
        if step >= dist - 1e-9:
            agent.nav.path.pop(0)
        sense()
    return travelled


def turn_toward(agent: Agent, bearing: float, dt: float, sense: Any) -> None:
    """Rotate in place toward ``bearing`` [rad] (used to look at a frontier)."""
    loco = agent.spec.locomotion
    if loco.turn_rate_rps <= 0:
        return
    err = wrap_angle(bearing - agent.heading)
    budget = loco.turn_rate_rps * dt
    while abs(err) > 1e-3 and budget > 1e-9:
        turn = min(abs(err), budget, 0.35)
        agent.heading = wrap_angle(agent.heading + math.copysign(turn, err))
        budget -= turn
        err = wrap_angle(bearing - agent.heading)
        sense()


def spend_energy(agent: Agent, dt: float, moving: bool) -> None:
    loco = agent.spec.locomotion
    power = loco.move_power_w if moving else loco.idle_power_w
    agent.energy_wh = max(0.0, agent.energy_wh - power * dt / 3600.0)
