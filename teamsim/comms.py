"""Communication each tick: link graphs, revision merges, picture transfers (2.4.2-2.4.3).

Status and commands travel over HF (falling back to UHF, then optical), the maps over UHF
(falling back to optical), pictures over optical, or, where no optical link exists, over the
rovers' WiFi at its 11 Mbps (section 2.4.7: possible, but slow), wherever the UHF band
reaches; the receiver's WiFi is shared by everyone sending to it. A merge of a data set
from i into j needs the set's size in bits to cross the i -> j edge of its channel while the
edge lasts; on the radios each agent gets its group's share of the airtime, while optical
beams, being directional, all send at once (section 2.2.2).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from teamsim.agent import Agent
from teamsim.commands import ACTIVE
from teamsim.geometry import line_cells
from teamsim.radio import airtime_share, link_rates
from teamsim.revisions import (
    Revision,
    merge_grid_revisions,
    merge_pool_revisions,
    merge_status_revisions,
    random_id,
)
from teamsim.world import World

ROUTES = {
    "status": ("hf", "uhf", "optical"),
    "pool": ("hf", "uhf", "optical"),
    "occ": ("uhf", "optical"),
    "img": ("uhf", "optical"),
}
MERGES: dict[str, Any] = {
    "status": merge_status_revisions,
    "pool": merge_pool_revisions,
    "occ": merge_grid_revisions,
    "img": merge_grid_revisions,
}


# Counters in ``World.usage``, each per mission, for the ablations to show that a variant
# removes something the baseline used (a direct edge only: a merge may also arrive
# relayed through a third agent, so these are upper bounds on what removal costs):
USAGE = {
    "status_merges_hf_sole": "status or command merges over an HF edge with no UHF or "
    "optical edge beside it",
    "map_merges_uhf_sole": "map merges over a UHF edge with no optical edge beside it",
    "map_merges_uhf_sole_to_base": "of those, merges into the base",
    "picture_optical_s": "sender-seconds of pictures moving over optical edges",
    "picture_smoke_s": "of those, over an edge whose line of sight crosses smoke",
    "picture_smoke_mb": "pictures [MB] moved over such edges",
}


def _count(w: World, key: str, amount: float = 1.0) -> None:
    w.usage[key] = w.usage.get(key, 0.0) + amount


def publish_status(w: World, agent: Agent) -> None:
    """Write the agent's own entry of its status table (a new revision)."""
    agent.seq += 1
    active = agent.active
    entry = {
        "name": agent.name,
        "kind": agent.kind,
        "time_s": w.time_s,
        "seq": agent.seq,
        "x": agent.x,
        "y": agent.y,
        "heading": agent.heading,
        "battery": agent.energy_fraction(),
        "storage_mb": agent.storage_mb,
        "active_kind": active.kind if active is not None else None,
        "active_id": active.id if active is not None else None,
        "revisions": {"occ": agent.occ.id, "img": agent.img.id, "pool": agent.pool.id},
    }
    table = dict(agent.status.data)
    table[agent.name] = entry
    agent.status = Revision(random_id(agent.rng), table)


def rebuild_links(w: World) -> None:
    """Recompute every channel's directed rate matrix and airtime shares."""
    b = w.building
    cells = [a.cell(b) for a in w.agents]
    live = {c: f for c, f in w.channels.items() if c not in w.config.disabled_channels}
    radios = {c: [c in a.spec.radios for a in w.agents] for c in live}
    rates = link_rates(cells, radios, live, b.resolution_m)
    for name in w.channels:
        w.rates[name] = rates.get(name, np.zeros((len(cells), len(cells))))
        if name == "optical":
            # directional beams do not interfere: every optical link may send at once
            # (sections 2.2.2 and 2.3.4); only the radios take turns within a group
            w.shares[name] = np.ones(len(cells))
        else:
            w.shares[name] = airtime_share(w.rates[name])
    w.routes = {ds: _route_table(w, route) for ds, route in ROUTES.items()}


def _route_table(w: World, route: tuple[str, ...]) -> list[list[tuple[float, str, bool]]]:
    """Per pair (i, j): the rate a data set moves at (its route's first channel with an
    edge, times the sender's airtime share), that channel, and whether it was the only
    edge among all three. Rates and shares change only here, so ``exchange`` reads this
    table every tick instead of searching the matrices."""
    n = len(w.agents)
    table = []
    for i in range(n):
        row = []
        for j in range(n):
            rate, used = 0.0, ""
            for ch in route:
                r = float(w.rates[ch][i, j])
                if r > 0:
                    rate, used = r * float(w.shares[ch][i]), ch
                    break
            sole = used != "" and not any(
                w.rates[c][i, j] > 0 for c in ("hf", "uhf", "optical") if c != used and c in route
            )
            row.append((rate, used, sole))
        table.append(row)
    return table


def _size_bits(w: World, ds: str, agent: Agent) -> float:
    p = w.config.payloads
    if ds == "status":
        return 8 * p.status_bytes_per_agent * len(agent.status.data)
    if ds == "pool":
        return 8 * p.command_bytes * max(1, len(agent.pool.data))
    if ds == "occ":
        return 8 * p.occupancy_bytes_per_cell * float(np.count_nonzero(agent.occ.data))
    return 8 * p.imaging_bytes_per_cell * float(np.count_nonzero(agent.img.data))


def exchange(w: World, progress: dict[tuple[int, int, str], float], dt: float) -> None:
    """Advance every transfer one tick and apply the merges that completed."""
    for ds in ROUTES:
        table = w.routes[ds]
        for i, src in enumerate(w.agents):
            for j, dst in enumerate(w.agents):
                if i == j:
                    continue
                key = (i, j, ds)
                if getattr(src, ds).id == getattr(dst, ds).id:
                    progress.pop(key, None)
                    continue
                rate, used, sole = table[i][j]
                if rate <= 0:
                    progress.pop(key, None)
                    continue
                sent = progress.get(key, 0.0) + rate * dt
                if sent >= _size_bits(w, ds, src):
                    setattr(dst, ds, MERGES[ds](getattr(dst, ds), getattr(src, ds)))
                    progress.pop(key, None)
                    if sole:
                        _count_merge(w, ds, used, j)
                else:
                    progress[key] = sent


def _count_merge(w: World, ds: str, used: str, j: int) -> None:
    """A merge into agent j over ``used``, the only edge of the data set's route."""
    if ds in ("status", "pool") and used == "hf":
        _count(w, "status_merges_hf_sole")
    elif ds in ("occ", "img") and used == "uhf":
        _count(w, "map_merges_uhf_sole")
        if w.agents[j] is w.base:
            _count(w, "map_merges_uhf_sole_to_base")


def _may_send(w: World, src: Agent, dst: Agent) -> bool:
    """Pictures go to the base when the holder is transferring (it came home to unload),
    or to the mule the holder is transmitting to."""
    c = src.active
    if dst is w.base:
        return c is not None and c.status == ACTIVE and c.kind == "transfer"
    return any(
        t.kind == "transmit" and t.status == ACTIVE and t.params.get("to") == dst.name
        for t in src.pool.data.values()
        if t.agent == src.name
    )


def picture_link(w: World, i: int, j: int) -> str | None:
    """The way pictures go from agent i to j: 'optical', 'wifi' (no optical edge, but the
    UHF band reaches) or None."""
    if w.rates["optical"][i, j] > 0:
        return "optical"
    if w.config.mission.wifi_picture_bps > 0 and w.rates["uhf"][i, j] > 0:
        return "wifi"
    return None


def move_pictures(w: World, dt: float) -> None:
    """Pictures [MB] over the links allowed by ``_may_send``: optical at the edge's rate and
    airtime share, WiFi at its fixed rate split among the senders to one receiver."""
    rates, shares = w.rates["optical"], w.shares["optical"]
    sends = []
    for i, src in enumerate(w.agents):
        if src is w.base or src.storage_mb <= 0:
            continue
        for j, dst in enumerate(w.agents):
            if i != j and _may_send(w, src, dst):
                way = picture_link(w, i, j)
                if way is not None:
                    sends.append((i, j, way))
    wifi = [j for _, j, way in sends if way == "wifi"]
    wifi_senders = np.bincount(wifi, minlength=len(w.agents))
    for i, j, way in sends:
        src, dst = w.agents[i], w.agents[j]
        if way == "optical":
            bps = rates[i, j] * shares[i]
        else:
            bps = w.config.mission.wifi_picture_bps / wifi_senders[j]
        room = dst.spec.storage_mb - dst.storage_mb if dst is not w.base else np.inf
        mb = min(src.storage_mb, bps * dt / 8e6, room)
        if mb <= 0:
            continue
        if way == "optical":
            _count(w, "picture_optical_s", dt)
            rows, cols = line_cells(src.cell(w.building), dst.cell(w.building))
            if w.building.smoke[rows, cols].any():
                _count(w, "picture_smoke_s", dt)
                _count(w, "picture_smoke_mb", mb)
        src.storage_mb -= mb
        if dst is w.base:
            w.base_mb += mb
            w.base_received_mb += mb
        else:
            dst.storage_mb += mb
