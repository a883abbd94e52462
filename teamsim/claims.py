"""The ablations and the paper's qualitative claim each one tests.

Each claim is the paper's, put in our words with the section it is made in (the project
takes facts from the dissertation, never its sentences). ``metric`` is the table column the
claim speaks of; ``expect`` is "later" (the variant makes it later than the baseline) or
"completes" (every run of the variant still finishes the mission).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from teamsim.configload import deep_merge

Transform = Callable[[dict[str, Any]], dict[str, Any]]


@dataclass(frozen=True)
class Variant:
    transform: Transform
    section: str = ""
    claim: str = ""
    metric: str = ""
    expect: str = ""  # "later", "completes" or "" for the baseline
    # ``World.usage`` counters showing what the variant takes away (baseline beside variant)
    exercise: tuple[str, ...] = ()


def _jammer(data: dict[str, Any]) -> dict[str, Any]:
    """A strong in-band source on HF and UHF in the middle of the floor (invented: 10 mW,
    a thousand times the machinery noise, enough to silence both bands nearby)."""
    b = data["building"]
    jam = {"x": b["width_m"] / 2, "y": b["height_m"] / 2, "channels": ["hf", "uhf"],
           "power_w": 1e-2}  # fmt: skip
    return deep_merge(data, {"noise_sources": [*data["noise_sources"], jam]})


def _smoke(data: dict[str, Any]) -> dict[str, Any]:
    """Five smoke rooms instead of one, and denser smoke (invented: 0.7 per cell)."""
    return deep_merge(
        data, {"building": {"smoke_rooms": 5}, "transmissivity": {"optical": {"smoke": 0.7}}}
    )


def _smoke_at_entrance(data: dict[str, Any]) -> dict[str, Any]:
    """The corridor's first 6 m from the entrance filled with smoke as dense (0.7 per cell),
    the rooms as in the baseline (invented: smoke where the pictures are handed over, by
    the base, so that the claim is tested where optical links carry them)."""
    return deep_merge(
        data,
        {"building": {"smoke_entrance_m": 6.0}, "transmissivity": {"optical": {"smoke": 0.7}}},
    )


def _off(**part: Any) -> Transform:
    return lambda d: deep_merge(d, part)


VARIANTS: dict[str, Variant] = {
    "baseline": Variant(lambda d: d),
    "no HF": Variant(
        _off(disabled_channels=["hf"]),
        "2.4.7 (HF: Status and Commands)",
        "HF matters most: without it poses and commands reach the base only at check-ins, "
        "agents duplicate work and the drone can hardly find rovers to mule, so the "
        "pictures reach the base later",
        "all_images_to_base_s",
        "later",
        ("status_merges_hf_sole",),
    ),
    "no UHF": Variant(
        _off(disabled_channels=["uhf"]),
        "2.4.7 (UHF: Map Sharing)",
        "without UHF the maps are shared only over optical links in line of sight, so "
        "synchronising the occupancy grid with the base takes longer",
        "occupancy_grid_s",
        "later",
        ("map_merges_uhf_sole", "map_merges_uhf_sole_to_base"),
    ),
    "no optical": Variant(
        _off(disabled_channels=["optical"]),
        "2.4.7 (OW: Image Transfer)",
        "without optical the pictures can still go over 11 Mbps WiFi, so the mission "
        "completes, but the transfer alone takes far longer (about 106 min for 7 GB)",
        "all_images_to_base_s",
        "later",
        ("picture_optical_s",),
    ),
    "no mules": Variant(
        _off(mission={"mules": False}),
        "2.4.6 (Effect of Adding UAV Agents), 2.5",
        "the drone as a data mule brings pictures to the base much sooner than rovers "
        "coming home at the end",
        "first_images_to_base_s",
        "later",
    ),
    "no skip rule": Variant(
        _off(exploration={"skip_others": False}),
        "2.4.5",
        "leaving a frontier to another agent that reaches it more cheaply avoids "
        "duplicated exploration, so imaging finishes sooner",
        "imaging_complete_s",
        "later",
    ),
    "smoke": Variant(
        _smoke,
        "2.2.2 (Optical Wireless)",
        "smoke, fog or dust in the air jams optical links and cuts their usable "
        "bandwidth, so pictures reach the base later",
        "all_images_to_base_s",
        "later",
        ("picture_optical_s", "picture_smoke_s", "picture_smoke_mb"),
    ),
    "smoke at base": Variant(
        _smoke_at_entrance,
        "2.2.2 (Optical Wireless)",
        "smoke, fog or dust in the air jams optical links and cuts their usable "
        "bandwidth, so pictures reach the base later (tested with the smoke where the "
        "pictures are handed over)",
        "all_images_to_base_s",
        "later",
        ("picture_optical_s", "picture_smoke_s", "picture_smoke_mb"),
    ),
    "jamming": Variant(
        _jammer,
        "2.2.2 (Radio Frequency), 2.6 (Reliability)",
        "with the radios jammed the optical channel still lets the mission complete",
        "map_3d_complete_s",
        "completes",
    ),
}
