"""Where every default in ``defaults.json`` comes from: the paper (table or section),
derived from it (how), or invented (why this value). ``teamsim params`` prints it.

Nothing here is fitted to table 2.6 cell by cell. The floor's size is derived from eq. 2.5
(see ``floor_area_m2``); the free parameters were set before the table was measured, and
none has been calibrated against it since.
"""

from __future__ import annotations

import math
from typing import Any

PAPER, DERIVED, INVENTED = "paper", "derived", "invented"

# eq. 2.4 and 2.5 with table 2.5's UGV range sensor and table 2.6's case-1 occupancy time
UGV_RANGE = {"v_mps": 0.3, "r_m": 1.0, "theta_rad": math.pi / 2}
CASE1_OCCUPANCY_S = 2000.0


def exploration_rate(v_mps: float, r_m: float, theta_rad: float) -> float:
    """Eq. 2.4: the best-case rate [m^2/s] at which one agent explores a map."""
    return v_mps * r_m * theta_rad / (2 * math.pi)


def floor_area_m2() -> float:
    """Eq. 2.5 solved for the area: one UGV alone (case 1) exploring at its eq.-2.4 rate
    for the paper's case-1 occupancy time. About 150 m^2 of floor a rover can reach."""
    return exploration_rate(**UGV_RANGE) * CASE1_OCCUPANCY_S


_RADIO = "the paper gives no radio figures; chosen so that "
_MISSION = "not in the paper; a mission-flow choice: "
SOURCES: dict[str, tuple[str, str]] = {
    "tick_s": (INVENTED, "1 s steps: a rover moves 0.3 m, about one grid cell, per tick"),
    "max_time_s": (
        INVENTED,
        "a limit only; long enough for the slowest ablation (no optical, pictures over WiFi)",
    ),
    "record_interval_s": (INVENTED, "sampling of the progress plots, not a model figure"),
    "link_interval_s": (INVENTED, "link graphs rebuilt every 2 s (rovers move < 1 m)"),
    "complete_fraction": (
        INVENTED,
        "97 % of the reachable floor counts as complete, so that "
        "specks at the edge of a sensor's cone do not decide a column; the base uses the "
        "same rule (against A, eq. 2.5) to decide that the grid or the imaging is complete",
    ),
    "channels.hf.bandwidth_hz": (INVENTED, _RADIO + "HF is low-rate (table 2.1)"),
    "channels.hf.tx_power_w": (INVENTED, _RADIO + "HF reaches the whole floor (table 2.1)"),
    "channels.hf.noise_floor_w": (INVENTED, _RADIO + "HF reaches the whole floor"),
    "channels.hf.min_rate_bps": (INVENTED, _RADIO + "status and commands (a few kB) fit"),
    "channels.uhf.bandwidth_hz": (INVENTED, _RADIO + "UHF is medium-rate (table 2.1)"),
    "channels.uhf.tx_power_w": (INVENTED, _RADIO + "UHF spans a few rooms through walls"),
    "channels.uhf.noise_floor_w": (INVENTED, _RADIO + "UHF spans a few rooms through walls"),
    "channels.uhf.min_rate_bps": (INVENTED, _RADIO + "a map merge takes seconds, not minutes"),
    "channels.optical.bandwidth_hz": (INVENTED, _RADIO + "optical is high-rate (table 2.1)"),
    "channels.optical.tx_power_w": (INVENTED, _RADIO + "optical spans a few metres"),
    "channels.optical.noise_floor_w": (INVENTED, _RADIO + "optical spans a few metres"),
    "channels.optical.min_rate_bps": (INVENTED, _RADIO + "optical reaches a few metres only"),
    "transmissivity.hf.wall": (
        INVENTED,
        "section 2.3.1 says RF walls attenuate without blocking; HF penetrates best (2.2.2)",
    ),
    "transmissivity.hf.low": (INVENTED, "rubble attenuates a little"),
    "transmissivity.hf.smoke": (PAPER, "section 2.2.2: smoke affects optical links; RF passes"),
    "transmissivity.uhf.wall": (INVENTED, "section 2.2.2: UHF penetrates walls poorly"),
    "transmissivity.uhf.low": (INVENTED, "rubble attenuates"),
    "transmissivity.uhf.smoke": (PAPER, "section 2.2.2: smoke affects optical links; RF passes"),
    "transmissivity.optical.wall": (PAPER, "section 2.3.1: walls are 0 for optical"),
    "transmissivity.optical.low": (INVENTED, "rubble half-blocks a line of sight"),
    "transmissivity.optical.smoke": (
        INVENTED,
        "section 2.3.1 puts smoke between 0 and 1; 0.85 per 25 cm cell",
    ),
    "noise_sources[0].x": (INVENTED, "machinery far from the base (figure 2.4 has RF noise)"),
    "noise_sources[0].y": (INVENTED, "machinery far from the base"),
    "noise_sources[0].channels": (INVENTED, "machinery disturbs the radios"),
    "noise_sources[0].power_w": (INVENTED, "ten times the radio noise floor"),
    "noise_sources[1].x": (INVENTED, "a fire near the entrance (optical noise)"),
    "noise_sources[1].y": (INVENTED, "a fire near the entrance"),
    "noise_sources[1].channels": (INVENTED, "light disturbs optical links only"),
    "noise_sources[1].power_w": (INVENTED, "ten times the optical noise floor"),
    "building.width_m": (
        DERIVED,
        "with height_m: the generated floor's reachable area is "
        "eq. 2.5's A = R t = 0.075 m^2/s x 2000 s = 150 m^2 (R from eq. 2.4 "
        "with table 2.5's UGV range sensor, t table 2.6's case-1 occupancy)",
    ),
    "building.height_m": (DERIVED, "see width_m; the 3:2 floor of the earlier default kept"),
    "building.resolution_m": (INVENTED, "25 cm cells: a quarter of the UGV sensors' 1 m"),
    "building.seed": (INVENTED, "one fixed floor, so seeds vary the mission, not the plan"),
    "building.corridor_width_m": (
        INVENTED,
        "an office corridor (section 2.4.6: rooms and hallways)",
    ),
    "building.min_room_width_m": (INVENTED, "small office rooms"),
    "building.max_room_width_m": (INVENTED, "small office rooms"),
    "building.door_width_m": (INVENTED, "a door"),
    "building.low_passage_width_m": (INVENTED, "a crawl space under rubble"),
    "building.ground_only_rooms": (
        PAPER,
        "section 2.1: narrow passages or blocked hallways "
        "keep drones out of areas small rovers can reach",
    ),
    "building.smoke_rooms": (PAPER, "section 2.3.1 / figure 2.3(b): one partly opaque area"),
    "building.smoke_entrance_m": (
        INVENTED,
        "0: no smoke by the base; the 'smoke at the entrance' ablation fills the corridor's "
        "first 6 m, where the pictures are handed over",
    ),
    "building.file": (INVENTED, "none: the generated floor"),
    "kinds.base.locomotion.speed_mps": (PAPER, "section 2.4.4: the base does not move"),
    "kinds.base.locomotion.turn_rate_rps": (PAPER, "the base does not move"),
    "kinds.base.locomotion.move_power_w": (INVENTED, "the base does not move"),
    "kinds.base.locomotion.idle_power_w": (INVENTED, "the base is mains-powered"),
    "kinds.base.locomotion.mobility": (PAPER, "the base does not move"),
    "kinds.base.battery.capacity_wh": (INVENTED, "never the limit"),
    "kinds.base.battery.reserve_fraction": (INVENTED, "never the limit"),
    "kinds.base.battery.recharge_w": (INVENTED, "never the limit"),
    "kinds.base.storage_mb": (INVENTED, "section 2.1: the server has the storage"),
    "kinds.base.radios": (PAPER, "section 2.4.4: every agent has HF, UHF and optical"),
    "kinds.base.ranger.range_m": (INVENTED, "the base scans its surroundings (2.4.4)"),
    "kinds.base.ranger.fov_rad": (INVENTED, "a full turn"),
    "kinds.ugv.locomotion.speed_mps": (PAPER, "table 2.5"),
    "kinds.ugv.locomotion.turn_rate_rps": (INVENTED, "a small rover turns in place"),
    "kinds.ugv.locomotion.move_power_w": (INVENTED, "batteries never limit a UGV mission"),
    "kinds.ugv.locomotion.idle_power_w": (INVENTED, "batteries never limit a UGV mission"),
    "kinds.ugv.locomotion.mobility": (PAPER, "section 2.1: rovers pass under obstacles"),
    "kinds.ugv.battery.capacity_wh": (INVENTED, "hours of driving: never the limit"),
    "kinds.ugv.battery.reserve_fraction": (INVENTED, "a margin to get home"),
    "kinds.ugv.battery.recharge_w": (INVENTED, "half an hour to recharge"),
    "kinds.ugv.storage_mb": (INVENTED, "more than a mission's video (section 2.4.7: 7 GB)"),
    "kinds.ugv.radios": (PAPER, "section 2.4.4"),
    "kinds.ugv.ranger.range_m": (
        PAPER,
        "table 2.5: r_range = 1 m, the camera's r_images too; the text calls the sensor a "
        "laser range finder (2.2) or scanner (2.4.5) and gives no other reach (docs)",
    ),
    "kinds.ugv.ranger.fov_rad": (PAPER, "table 2.5"),
    "kinds.ugv.camera.range_m": (PAPER, "table 2.5"),
    "kinds.ugv.camera.fov_rad": (PAPER, "table 2.5"),
    "kinds.ugv.camera.data_rate_mbs": (PAPER, "section 2.4.7: 3.3 MB/s"),
    "kinds.uav.locomotion.speed_mps": (PAPER, "table 2.5"),
    "kinds.uav.locomotion.turn_rate_rps": (INVENTED, "a quadcopter yaws quickly"),
    "kinds.uav.locomotion.move_power_w": (INVENTED, "a small quadcopter's draw"),
    "kinds.uav.locomotion.idle_power_w": (INVENTED, "hovering costs nearly as much"),
    "kinds.uav.locomotion.mobility": (
        PAPER,
        "section 2.1: drones fly but not through narrow passages",
    ),
    "kinds.uav.battery.capacity_wh": (
        INVENTED,
        "about 30 minutes of flight (section 2.1: battery limits the UAV)",
    ),
    "kinds.uav.battery.reserve_fraction": (INVENTED, "a margin to get home"),
    "kinds.uav.battery.recharge_w": (INVENTED, "six minutes to recharge"),
    "kinds.uav.storage_mb": (INVENTED, "room for two rovers' pictures between trips"),
    "kinds.uav.radios": (PAPER, "section 2.4.4"),
    "kinds.uav.ranger.range_m": (PAPER, "table 2.5"),
    "kinds.uav.ranger.fov_rad": (PAPER, "table 2.5"),
    "cases.1": (PAPER, "section 2.5: base and one UGV"),
    "cases.2": (PAPER, "section 2.5: base and two UGVs"),
    "cases.3": (PAPER, "section 2.5: base, one UAV and two UGVs"),
    "exploration.w_distance": (PAPER, "table 2.4"),
    "exploration.w_length": (PAPER, "table 2.4"),
    "exploration.w_heading": (PAPER, "table 2.4"),
    "exploration.max_frontier_len_m": (
        INVENTED,
        "section 2.4.5 splits long contours without a figure; 2 m, about a room's door-to-wall",
    ),
    "exploration.speck_cells": (
        INVENTED,
        "section 2.4.5 notes frontiers too close to record; "
        "specks under 4 cells are not worth a trip",
    ),
    "exploration.replan_interval_s": (
        INVENTED,
        "a goal is kept while it is still a frontier cell; once it is not, the next is chosen "
        "2 s after it at the earliest (re-choosing every 2 s whatever the goal's state "
        "livelocks a lone rover under table 2.4's turn weight: docs, round 25)",
    ),
    "exploration.stall_timeout_s": (INVENTED, "give a goal up after 40 s without progress"),
    "exploration.blacklist_radius_m": (INVENTED, "cells near a given-up goal given up too"),
    "exploration.grid_first_when_fastest": (
        INVENTED,
        "off: section 2.4.2's 'the fastest agents are initially dedicated' to the grid, read "
        "for rovers with no drone, was measured (10 seeds, docs): case 1 grid +40% -> +15%, "
        "but case 2 then images before case 3 on 7 of 10 seeds",
    ),
    "exploration.heading_reach_m": (
        INVENTED,
        "0: eq. 2.3's theta as the turn to the goal's straight bearing; theta along the "
        "planned path (1 m or 3 m on) was measured (10 seeds, docs): every case 17-44% "
        "faster than table 2.6 on this floor, which would need re-deriving",
    ),
    "cloud.uplink_mbps": (INVENTED, "the base's uplink is not the limit (section 2.4.4)"),
    "cloud.block_mb": (PAPER, "section 2.5: 50 MB blocks"),
    "cloud.block_process_s": (PAPER, "section 2.5: about 300 s per block"),
    "cloud.instances": (PAPER, "section 2.5: a cluster of 50"),
    "cloud.paper_processing_s": (PAPER, "section 2.5: 1000 s from the first data at the cloud"),
    "payloads.status_bytes_per_agent": (INVENTED, "a pose, battery and ids"),
    "payloads.command_bytes": (INVENTED, "a command record"),
    "payloads.occupancy_bytes_per_cell": (INVENTED, "a compressed grid: 2 bits a cell"),
    "payloads.imaging_bytes_per_cell": (INVENTED, "a compressed bitmap"),
    "mission.priority_goto": (INVENTED, _MISSION + "a goto ranks above work"),
    "mission.priority_explore": (INVENTED, _MISSION + "exploring and imaging rank equal"),
    "mission.priority_image": (INVENTED, _MISSION + "exploring and imaging rank equal"),
    "mission.priority_mule": (INVENTED, _MISSION + "muling pre-empts imaging"),
    "mission.priority_recall": (INVENTED, _MISSION + "a user's recall pre-empts work"),
    "mission.priority_low_battery": (INVENTED, _MISSION + "a flat battery pre-empts all"),
    "mission.mule_min_mb": (INVENTED, _MISSION + "no trip for less than ~90 s of video"),
    "mission.mule_done_mb": (INVENTED, _MISSION + "a rover counts as emptied"),
    "mission.transmit_timeout_s": (INVENTED, _MISSION + "give a lost link up after 90 s"),
    "mission.mule_search_timeout_s": (INVENTED, _MISSION + "give a rover not found up"),
    "mission.start_spread_m": (INVENTED, "rovers start within a metre of the base (2.4.4)"),
    "mission.speed_jitter": (INVENTED, "+-5 % speed per agent, so that seeds differ"),
    "mission.wifi_picture_bps": (PAPER, "section 2.4.7: the testbed rovers' WiFi, 11 Mbps"),
    "mission.mules": (PAPER, "section 2.4.4: the base sends drones as data mules"),
    "mission.mule_after_occupancy": (
        PAPER,
        "section 2.4.4: mules once exploration is done; done by the table's own rule (the "
        "base's known floor covers complete_fraction of A), since in table 2.6 the grid "
        "column and the mules' start are one event",
    ),
    "mission.recall_when_imaged": (
        PAPER,
        "section 2.4.4: rovers return when recalled by the base once it determines the "
        "imaging is complete (its imaging grid covers complete_fraction of A)",
    ),
}


def leaves(data: Any, path: str = "") -> list[tuple[str, Any]]:
    """(dotted path, value) of every parameter; a case's team is one parameter."""
    if isinstance(data, dict) and not path.startswith("cases."):
        return [kv for k, v in data.items() for kv in leaves(v, f"{path}.{k}" if path else k)]
    if path == "noise_sources" and isinstance(data, list):
        return [kv for i, v in enumerate(data) for kv in leaves(v, f"{path}[{i}]")]
    return [(path, data)]


def provenance(data: dict[str, Any]) -> list[dict[str, Any]]:
    """Each parameter of ``data`` (the defaults' shape) with its source; a parameter the
    table does not know is listed as 'unlisted' (the test keeps there being none)."""
    rows = []
    for path, value in leaves(data):
        kind, why = SOURCES.get(path, ("unlisted", "no source recorded"))
        rows.append({"parameter": path, "value": value, "source": kind, "how": why})
    return rows
