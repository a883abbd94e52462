"""The driving interface: build a mission from a config and a seed, step it, look at it.

    sim = Simulation(load_config(3), seed=1)
    sim.run(600.0)              # or sim.step() tick by tick
    sim.add_base_command("recall", 90, agent="ugv1")
    state = sim.snapshot()      # JSON-serialisable, well under 64 KB
    result = sim.result()       # the table's five columns and the series

Deterministic for a seed: every random choice comes from generators seeded by it.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from teamsim import behaviour, comms, coordinator
from teamsim.agent import Agent
from teamsim.building import FREE, load
from teamsim.cloud import CloudState
from teamsim.config import SimConfig, config_from_dict
from teamsim.metrics import BLOCKS, Recorder
from teamsim.radio import channel_field
from teamsim.revisions import Revision, random_id
from teamsim.snapshot import build_snapshot
from teamsim.world import World, empty_occupancy


class Simulation:
    def __init__(
        self, config: SimConfig | dict[str, Any], seed: int = 0, base_dir: Path | None = None
    ) -> None:
        self.config = config if isinstance(config, SimConfig) else config_from_dict(config)
        cfg = self.config
        self.seed = seed
        rng = np.random.default_rng(seed)
        reach = max(
            (s.range_m for k in cfg.kinds.values() for s in (k.ranger, k.camera) if s is not None),
            default=1.0,
        )
        pad = math.ceil(reach / cfg.building.resolution_m) + 2
        b = load(cfg.building, pad, base_dir)
        channels = {
            name: channel_field(
                b, name, cfg.channels[name], cfg.transmissivity[name], list(cfg.noise_sources)
            )
            for name in ("hf", "uhf", "optical")
        }
        agents = [
            self._make_agent(spec.name, spec.kind, k, b, rng) for k, spec in enumerate(cfg.team)
        ]
        target = b.reachable()
        self.world = World(
            cfg,
            b,
            agents,
            channels,
            rng,
            CloudState(cfg.cloud),
            target,
            np.zeros(b.code.shape, bool),
        )
        self.recorder = Recorder()
        self._progress: dict[tuple[int, int, str], float] = {}
        self._next_links = 0.0
        self._next_record = 0.0
        self._idle_since: float | None = None
        self.end_reason: str | None = None
        self.unreachable = b.unreachable_report()
        for a in agents:
            self.world.sense(a)
            comms.publish_status(self.world, a)
        for a in agents:  # everyone starts in range of the base and knows the team
            table: dict[str, Any] = {}
            for other in agents:
                table.update(other.status.data)
            a.status = Revision(random_id(a.rng), table)

    def _make_agent(
        self, name: str, kind: str, index: int, b: Any, rng: np.random.Generator
    ) -> Agent:
        cfg = self.config
        spec = cfg.kinds[kind]
        bx, by = b.centre(b.base_cell)
        x, y = bx, by
        if spec.locomotion.mobility != "fixed":
            for _ in range(100):
                spread = cfg.mission.start_spread_m
                cx, cy = bx + rng.uniform(0, spread), by + rng.uniform(-spread, spread)
                if b.code[b.cell(cx, cy)] == FREE:
                    x, y = cx, cy
                    break
        jitter = 1.0 + cfg.mission.speed_jitter * rng.uniform(-1.0, 1.0)
        arng = np.random.default_rng(rng.integers(0, 2**63))
        return Agent(
            name=name,
            kind=kind,
            spec=spec,
            index=index,
            x=x,
            y=y,
            heading=0.0,
            speed_mps=max(1e-6, spec.locomotion.speed_mps * jitter),
            energy_wh=spec.battery.capacity_wh,
            rng=arng,
            occ=Revision(random_id(arng), empty_occupancy(b.code.shape)),
            img=Revision(random_id(arng), np.zeros(b.code.shape, dtype=bool)),
            status=Revision(random_id(arng), {}),
            pool=Revision(random_id(arng), {}),
        )

    # -- the driving interface ---------------------------------------------------------------

    @property
    def time_s(self) -> float:
        return self.world.time_s

    @property
    def done(self) -> bool:
        return self.end_reason is not None

    def step(self) -> None:
        """Advance one tick."""
        if self.done:
            return
        w, cfg = self.world, self.config
        dt = cfg.tick_s
        for a in w.agents:
            comms.publish_status(w, a)
        if w.time_s >= self._next_links:
            comms.rebuild_links(w)
            self._next_links = w.time_s + cfg.link_interval_s
        comms.exchange(w, self._progress, dt)
        comms.move_pictures(w, dt)
        coordinator.coordinate(w, w.base)
        for a in w.agents:
            if a is not w.base:
                behaviour.act(w, a, dt)
        moved = w.cloud.upload(w.base_mb, dt, w.time_s + dt)  # arrived by the tick's end
        w.base_mb -= moved
        w.time_s += dt
        final = self.recorder.milestones["all_images_to_base_s"] is not None and w.base_mb < 1e-9
        w.cloud.step(w.time_s, final)
        self.recorder.check(w)
        if w.time_s >= self._next_record:
            self.recorder.sample(w)
            self._next_record = w.time_s + cfg.record_interval_s
        self._check_end()

    def _check_end(self) -> None:
        w = self.world
        ms = self.recorder.milestones
        if ms["map_3d_complete_s"] is not None and ms[BLOCKS] is not None:
            self.end_reason = "3D map complete"
        elif w.time_s >= self.config.max_time_s:
            self.end_reason = "time limit reached"
        else:
            busy = any(a.active is not None for a in w.agents if a is not w.base)
            # the cloud still "processing" by the paper's rule: not idle
            due = ms["all_images_to_base_s"] is not None and ms["map_3d_complete_s"] is None
            if busy or due or not w.cloud.idle() or w.base_mb > 0:
                self._idle_since = None
            elif self._idle_since is None:
                self._idle_since = w.time_s
            elif w.time_s - self._idle_since > 120.0:
                self.end_reason = "team idle: nothing left it can do"
        if self.end_reason is not None:
            self.recorder.sample(w)

    def run(self, until_s: float | None = None) -> dict[str, Any]:
        """Step until ``until_s`` [s] of simulated time (or the end); returns ``result()``."""
        while not self.done and (until_s is None or self.time_s < until_s - 1e-9):
            self.step()
        return self.result()

    def add_base_command(self, kind: str, priority: int | None = None, **params: Any) -> list[str]:
        """Add a command to the base's pool (it reaches the others through merges only).

        Raises ValueError naming the bad field."""
        return coordinator.user_command(self.world, kind, priority, params)

    def snapshot(self) -> dict[str, Any]:
        return build_snapshot(self)

    def result(self) -> dict[str, Any]:
        w = self.world
        return {
            "case": self.config.case,
            "seed": self.seed,
            "time_s": w.time_s,
            "done": self.done,
            "end_reason": self.end_reason,
            "metrics": dict(self.recorder.milestones),
            "unreachable": self.unreachable,
            "recorded_mb": sum(a.recorded_mb for a in w.agents),
            "base_received_mb": w.base_received_mb,
            "usage": {k: float(w.usage.get(k, 0.0)) for k in comms.USAGE},
            "series": self.recorder.series,
            "links": self.recorder.links,
            "events": w.events,
        }
