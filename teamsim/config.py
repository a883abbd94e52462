"""Simulation parameters as frozen dataclasses, loaded from ``defaults.json``.

Where each default comes from (the paper, derived from it, or invented and why) is listed
by ``teamsim.provenance`` and printed by ``teamsim params``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from teamsim.configload import ConfigError, build, deep_merge

CHANNELS = ("hf", "uhf", "optical")
KINDS = ("base", "ugv", "uav")
__all__ = ["CHANNELS", "KINDS", "ConfigError", "SimConfig", "default_dict", "load_config"]


@dataclass(frozen=True)
class ChannelParams:
    """One radio or optical channel (Shannon-Hartley, eq. 2.2)."""

    bandwidth_hz: float
    tx_power_w: float
    noise_floor_w: float
    min_rate_bps: float

    def validate(self) -> str | None:
        for name in ("bandwidth_hz", "tx_power_w", "noise_floor_w"):
            if getattr(self, name) <= 0:
                return f"{name}: must be positive"
        return None


@dataclass(frozen=True)
class Transmissivity:
    """Fraction of power a cell lets through (0 blocks, 1 is clear air)."""

    wall: float
    low: float
    smoke: float

    def validate(self) -> str | None:
        for name in ("wall", "low", "smoke"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                return f"{name}: must lie in [0, 1]"
        return None


@dataclass(frozen=True)
class NoiseSource:
    """A source of in-band noise (machinery, fire, a jammer) at (x, y) [m]."""

    x: float
    y: float
    channels: tuple[str, ...]
    power_w: float

    def validate(self) -> str | None:
        bad = [c for c in self.channels if c not in CHANNELS]
        return f"channels: unknown channel {bad[0]!r}" if bad else None


@dataclass(frozen=True)
class BuildingParams:
    """The floor: generated from a seed, or read from a JSON or image file."""

    width_m: float
    height_m: float
    resolution_m: float
    seed: int
    corridor_width_m: float
    min_room_width_m: float
    max_room_width_m: float
    door_width_m: float
    low_passage_width_m: float
    ground_only_rooms: int
    smoke_rooms: int
    smoke_entrance_m: float = 0.0
    file: str | None = None


@dataclass(frozen=True)
class Locomotion:
    speed_mps: float
    turn_rate_rps: float
    move_power_w: float
    idle_power_w: float
    mobility: str  # "ground" passes low passages, "air" does not, "fixed" never moves

    def validate(self) -> str | None:
        if self.mobility not in ("ground", "air", "fixed"):
            return f"mobility: expected ground, air or fixed, got {self.mobility!r}"
        return None


@dataclass(frozen=True)
class Battery:
    capacity_wh: float
    reserve_fraction: float
    recharge_w: float


@dataclass(frozen=True)
class Sensor:
    """A range sensor or camera: reach [m] and field of view [rad] (table 2.5)."""

    range_m: float
    fov_rad: float
    data_rate_mbs: float = 0.0  # MB of video recorded per second while imaging


@dataclass(frozen=True)
class AgentKind:
    locomotion: Locomotion
    battery: Battery
    storage_mb: float
    radios: tuple[str, ...]
    ranger: Sensor | None = None
    camera: Sensor | None = None

    def validate(self) -> str | None:
        bad = [c for c in self.radios if c not in CHANNELS]
        return f"radios: unknown channel {bad[0]!r}" if bad else None


@dataclass(frozen=True)
class AgentSpec:
    name: str
    kind: str

    def validate(self) -> str | None:
        return None if self.kind in KINDS else f"kind: expected one of {KINDS}, got {self.kind!r}"


@dataclass(frozen=True)
class Exploration:
    """Frontier cost C = Wd d + Wl l + Wt dtheta (eq. 2.3, table 2.4)."""

    w_distance: float
    w_length: float
    w_heading: float
    max_frontier_len_m: float
    speck_cells: int
    replan_interval_s: float  # the least time a goal is held; held on while still a frontier
    stall_timeout_s: float
    blacklist_radius_m: float
    skip_others: bool = True  # leave a frontier to an agent that reaches it more cheaply
    # section 2.4.2 read literally: the fastest agents map first, so a rover with no faster
    # teammate takes unknown floor before known floor not yet pictured (off: see docs)
    grid_first_when_fastest: bool = False
    # eq. 2.3's theta toward the point this far along the planned path; 0 (the default):
    # toward the goal's straight bearing (the other reading; see docs)
    heading_reach_m: float = 0.0


@dataclass(frozen=True)
class Cloud:
    """Block processing of pictures into the 3D map (section 2.5, 3.3)."""

    uplink_mbps: float
    block_mb: float
    block_process_s: float
    instances: int
    paper_processing_s: float = 1000.0  # the paper's rule: map done this long after first data


@dataclass(frozen=True)
class Payloads:
    """Sizes of what the agents exchange, to turn link rates into transfer times."""

    status_bytes_per_agent: float
    command_bytes: float
    occupancy_bytes_per_cell: float
    imaging_bytes_per_cell: float


@dataclass(frozen=True)
class Mission:
    priority_goto: int
    priority_explore: int
    priority_image: int
    priority_mule: int
    priority_recall: int
    priority_low_battery: int
    mule_min_mb: float
    mule_done_mb: float
    transmit_timeout_s: float
    mule_search_timeout_s: float
    start_spread_m: float
    speed_jitter: float
    wifi_picture_bps: float = 11e6  # pictures over WiFi where no optical link exists (2.4.7)
    mules: bool = True  # may the base send drones as data mules
    mule_after_occupancy: bool = True  # mules only once the base's grid is complete (2.4.4)
    recall_when_imaged: bool = True  # the base recalls the rovers once imaging is done (2.4.4)


@dataclass(frozen=True)
class SimConfig:
    case: str
    tick_s: float
    max_time_s: float
    record_interval_s: float
    link_interval_s: float
    complete_fraction: float
    channels: dict[str, ChannelParams]
    transmissivity: dict[str, Transmissivity]
    noise_sources: tuple[NoiseSource, ...]
    building: BuildingParams
    kinds: dict[str, AgentKind]
    team: tuple[AgentSpec, ...]
    exploration: Exploration
    cloud: Cloud
    payloads: Payloads
    mission: Mission
    disabled_channels: tuple[str, ...] = ()

    def validate(self) -> str | None:
        for group in ("channels", "transmissivity"):
            missing = [c for c in CHANNELS if c not in getattr(self, group)]
            if missing:
                return f"{group}.{missing[0]}: missing field"
        missing_kinds = [k for k in KINDS if k not in self.kinds]
        if missing_kinds:
            return f"kinds.{missing_kinds[0]}: missing field"
        if sum(1 for a in self.team if a.kind == "base") != 1:
            return "team: needs exactly one agent of kind base"
        names = [a.name for a in self.team]
        if len(set(names)) != len(names):
            return "team: agent names must be unique"
        if self.tick_s <= 0:
            return "tick_s: must be positive"
        return None


def default_dict() -> dict[str, Any]:
    """The shipped defaults as a plain dict (with every case under ``cases``)."""
    text = resources.files("teamsim").joinpath("defaults.json").read_text()
    data: dict[str, Any] = json.loads(text)
    return data


def load_config(
    case: int | str = 3,
    overrides: dict[str, Any] | None = None,
    path: str | Path | None = None,
) -> SimConfig:
    """The configuration of mission ``case``: defaults, then a JSON file, then overrides."""
    data = default_dict()
    if path is not None:
        data = deep_merge(data, json.loads(Path(path).read_text()))
    if overrides:
        data = deep_merge(data, overrides)
    return config_from_dict(data, case)


def config_from_dict(data: dict[str, Any], case: int | str | None = None) -> SimConfig:
    """Build a config from a full dict; ``case`` (or the dict's own ``case``, when it has
    no ``team``) picks the team from ``cases``."""
    data = dict(data)
    if case is None and "team" not in data and "case" in data:
        case = data["case"]
    cases = data.pop("cases", None)
    if case is not None:
        if not isinstance(cases, dict) or str(case) not in cases:
            known = sorted(cases) if isinstance(cases, dict) else []
            raise ConfigError(f"cases.{case}: unknown case (known: {', '.join(known)})")
        data["case"] = str(case)
        data["team"] = cases[str(case)]
    return build(SimConfig, data, "config")
