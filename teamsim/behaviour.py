"""What an agent does each tick: acting on its active command (section 2.4.4).

Goto drives to a pose (recharging there if asked); Explore and Image pursue frontiers of
the occupancy and imaging-progress grids; Transfer goes to the base and unloads pictures;
Mule flies to a rover, asks it to Transmit over the optical link, and brings the pictures
home; Transmit holds a rover still while a mule collects; Receive holds an agent while
another unloads to it.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from teamsim.agent import Agent, move_along, passable, spend_energy, turn_toward
from teamsim.building import LOW, UNKNOWN, WALL
from teamsim.commands import ACTIVE, CANCELLED, COMPLETE, Command, activate, finish, live_for
from teamsim.comms import picture_link
from teamsim.frontier import (
    DistanceFn,
    Pose,
    choose,
    drop_specks,
    frontiers,
    heading_change,
    imaging_frontier,
    occupancy_frontier,
)
from teamsim.planner import distance_field, extract_path
from teamsim.world import World


def navigate(w: World, agent: Agent, goal: tuple[int, int], dt: float) -> str:
    """Drive toward ``goal``: 'arrived', 'moving' or 'unreachable' (on the known map)."""
    b = w.building
    if agent.cell(b) == goal:
        return "arrived"
    nav = agent.nav
    if nav.goal != goal or not nav.path:
        f = w.field(agent.mobility, agent.occ, agent.cell(b), agent.name)
        path = extract_path(f, goal)
        if not path:
            return "unreachable"
        nav.goal, nav.path = goal, path[1:]
        nav.chosen_s, nav.best_left, nav.progress_s = w.time_s, math.inf, w.time_s
    moved = move_along(agent, b, dt, lambda: w.sense(agent))
    agent.memo["moved"] = moved > 0
    left = len(nav.path)
    if left < nav.best_left:
        nav.best_left, nav.progress_s = left, w.time_s
    return "arrived" if agent.cell(b) == goal else "moving"


def hold(w: World, agent: Agent) -> None:
    agent.nav.path = []
    agent.nav.goal = None


def _finish(w: World, agent: Agent, cmd: Command, status: str = COMPLETE, note: str = "") -> None:
    agent.set_pool(finish(agent.pool.data, cmd.id, agent.name, status, note))
    w.note(event=status, agent=agent.name, command=cmd.id, kind=cmd.kind, note=note)
    hold(w, agent)
    agent.memo.pop("task", None)


def frontier_mask(
    w: World,
    agent: Agent,
    imaging: bool,
    blacklist: list[tuple[int, int]],
    window: tuple[slice, slice] | None = None,
) -> np.ndarray:
    """The agent's frontier cells (over ``window`` only, if given), without specks and
    without cells near ``blacklist``ed goals."""
    ex = w.config.exploration
    sl = window or (slice(None), slice(None))
    known = agent.occ.data[sl]
    ok = passable(known, agent.mobility)
    if imaging:
        imaged = agent.img.data[sl]
        todo = (ok & ~imaged) | (known == UNKNOWN)
        mask = drop_specks(imaging_frontier(known, ok, imaged), todo, ex.speck_cells)
    else:
        mask = occupancy_frontier(known, ok)
    k = max(1, int(ex.blacklist_radius_m / w.building.resolution_m))
    r0, c0 = sl[0].start or 0, sl[1].start or 0
    for r, c in blacklist:
        rows = slice(max(0, r - k - r0), max(0, r + k + 1 - r0))
        mask[rows, max(0, c - k - c0) : max(0, c + k + 1 - c0)] = False
    return mask


def _is_frontier(
    w: World, agent: Agent, imaging: bool, blacklist: list[tuple[int, int]], cell: tuple[int, int]
) -> bool:
    """Is ``cell`` a frontier cell? Decided on the 5x5 window around it (the reach of the
    speck test), which gives the same answer as the whole grid at a fraction of the cost."""
    r, c = cell
    window = (slice(r - 2, r + 3), slice(c - 2, c + 3))
    return bool(frontier_mask(w, agent, imaging, blacklist, window)[2, 2])


def explore(w: World, agent: Agent, cmd: Command, dt: float, imaging: bool) -> None:
    """Frontier exploration of the occupancy grid, or of the imaging grid when ``imaging``."""
    ex = w.config.exploration
    nav = agent.nav
    listed = list(nav.blacklist)  # the goals given up before this tick
    goal = agent.memo.get("goal")
    # a goal stays valid by the grid it was chosen on (see ``_mapping_first``)
    on_images = imaging and not agent.memo.get("goal_on_grid")
    valid = goal is not None and _is_frontier(w, agent, on_images, listed, goal)
    stalled = goal is not None and w.time_s - nav.progress_s > ex.stall_timeout_s
    if stalled and goal is not None:
        nav.blacklist.append(goal)
    recent = bool(nav.path) and w.time_s - nav.chosen_s < ex.replan_interval_s
    if stalled or not (valid or recent):
        goal, on_grid = None, False
        if imaging and _mapping_first(w, agent):
            goal = _select(w, agent, frontier_mask(w, agent, False, listed), cmd.kind)
            on_grid = goal is not None
        if goal is None:
            goal = _select(w, agent, frontier_mask(w, agent, imaging, listed), cmd.kind)
        agent.memo["goal_on_grid"] = on_grid
        if goal is None:
            _finish(w, agent, cmd, COMPLETE, "no frontier left")
            return
        nav.goal, nav.path = None, []
        agent.memo["goal"] = goal
        valid = True  # chosen from this tick's frontier
    assert goal is not None
    state = navigate(w, agent, goal, dt)
    if state == "unreachable":
        nav.blacklist.append(goal)
        agent.memo.pop("goal", None)
    elif state == "arrived" and valid:
        # too close to record it: look around, then give the cell up
        looks = agent.memo.get("looks", 0) + 1
        agent.memo["looks"] = looks
        turn_toward(agent, agent.heading + math.pi / 2, dt, lambda: w.sense(agent))
        if looks > 4:
            nav.blacklist.append(goal)
            agent.memo["looks"] = 0


def _mapping_first(w: World, agent: Agent) -> bool:
    """Does this imaging rover take unknown floor before floor it knows but has not yet
    pictured?

    Section 2.4.2: "The first priority of exploration is to develop the occupancy grid
    [...] The fastest agents are initially dedicated to this task", and once it is known
    they "collect images themselves (if possible)". With no faster agent on the team (no
    drone: cases 1 and 2) the rovers are the fastest, so they map first, camera on. Until
    the floor the rover knows covers ``complete_fraction`` of A, the table's rule for a
    complete grid (the wall cells along the floor's edge come long after the floor).
    Cached per map revision: asked at every replan."""
    if not w.config.exploration.grid_first_when_fastest:
        return False
    memo = agent.memo.get("mapping_first")
    if memo is None or memo[0] != agent.occ.id:
        kinds = w.config.kinds
        mine = agent.spec.locomotion.speed_mps
        faster = any(
            kinds[st["kind"]].locomotion.speed_mps > mine for st in agent.status.data.values()
        )
        known = int(passable(agent.occ.data, "ground").sum())
        grid_done = known >= w.config.complete_fraction * w.search_area_cells
        memo = (agent.occ.id, not faster and not grid_done)
        agent.memo["mapping_first"] = memo
    return bool(memo[1])


def _select(w: World, agent: Agent, mask: np.ndarray, kind: str) -> tuple[int, int] | None:
    b, ex = w.building, w.config.exploration
    here = agent.cell(b)
    candidates = frontiers(mask, here, b.resolution_m, ex.max_frontier_len_m)
    if not candidates:
        return None
    mine = w.field(agent.mobility, agent.occ, here, agent.name)
    others: list[tuple[Pose, DistanceFn]] = []
    for name, st in agent.status.data.items():
        if not ex.skip_others or name == agent.name or st.get("active_kind") != kind:
            continue
        other = w.by_name[name]
        pose = Pose(b.cell(st["x"], st["y"]), st["heading"])
        others.append((pose, functools.partial(_field_for, w, agent, other.mobility)))
    best = choose(candidates, Pose(here, agent.heading), mine, others, ex, b.resolution_m)
    if best is not None:
        # what the choice cost against the nearest goal on offer (read by ``teamsim.tail``)
        nearest = min(float(mine[f.goal]) for f in candidates)
        agent.memo["pick"] = {
            "t": w.time_s,
            "goal": best.goal,
            "d_m": float(mine[best.goal]) * b.resolution_m,
            "nearest_m": nearest * b.resolution_m,
            "turn_rad": heading_change(Pose(here, agent.heading), best.goal),
        }
    return None if best is None else best.goal


def _field_for(w: World, agent: Agent, mobility: str, pose: Pose) -> np.ndarray:
    return w.field(mobility, agent.occ, pose.cell, agent.name)


# at a frontier with no way on for this long [s] (it looks about, nothing opens), an agent
# gives a goto up
GOTO_PATIENCE_S = 30.0
# looks about at a frontier cell that shows nothing new before the cell is given up
GOTO_LOOKS = 4


def goto(w: World, agent: Agent, cmd: Command, dt: float) -> None:
    b = w.building
    goal = w.base.cell(b) if cmd.params.get("home") else b.cell(cmd.params["x"], cmd.params["y"])
    if cmd.params.get("recall") and agent.memo.get("recalled") != cmd.id:
        agent.memo["recalled"] = cmd.id
        pool = agent.pool.data
        for c in live_for(pool, agent.name):
            if c.id != cmd.id and c.priority < cmd.priority:
                pool = finish(pool, c.id, agent.name, CANCELLED, "recalled")
        agent.set_pool(pool)
    reach = w.field(agent.mobility, agent.occ, agent.cell(b))
    if np.isfinite(reach[goal]):
        agent.memo.pop("goto_way", None)
        state = navigate(w, agent, goal, dt)
        if state == "unreachable":
            _finish(w, agent, cmd, CANCELLED, "goal not reachable on the known map")
        elif state == "arrived":
            if cmd.params.get("recharge"):
                cap = agent.spec.battery.capacity_wh
                charge = agent.spec.battery.recharge_w * dt / 3600
                agent.energy_wh = min(cap, agent.energy_wh + charge)
                if agent.energy_wh < cap - 1e-6:
                    return
            _finish(w, agent, cmd)
        return
    _goto_beyond_the_map(w, agent, cmd, goal, reach, dt)


def _goto_beyond_the_map(
    w: World, agent: Agent, cmd: Command, goal: tuple[int, int], reach: np.ndarray, dt: float
) -> None:
    """A goal beyond the agent's map: drive to the frontier cell on the way there, look, and
    go on as the map opens, until the goal is on the map or no way to it is left.

    "On the way" assumes the unknown is open (the free-space assumption of planners that
    explore toward a goal): the frontier cell ``f`` that minimises the known way to ``f``
    plus the way from ``f`` to the goal through cells not known to be walls. The old rule,
    the reachable cell nearest the goal as the crow flies, often lay behind a wall from it:
    the rover waited there, saw nothing new, and gave the goto up (a goto a person clicks
    mostly lies in rooms a rover without a drone has not seen). The agent drives only on
    its known map; the unknown is only assumed for choosing where to go next."""
    b = w.building
    way = agent.memo.get("goto_way")
    if way is None or way["id"] != cmd.id:
        way = {"id": cmd.id, "target": None, "given_up": [], "looks": 0, "since": w.time_s}
        agent.memo["goto_way"] = way
    target = way["target"]
    known = agent.occ.data
    if target is None or agent.cell(b) == target or not _touches_unknown(known, target):
        if target is not None and agent.cell(b) == target:
            if _touches_unknown(known, target) and way["looks"] < GOTO_LOOKS:
                # at the frontier cell: look about before giving it up
                way["looks"] += 1
                turn_toward(agent, agent.heading + math.pi / 2, dt, lambda: w.sense(agent))
                return
            way["given_up"].append(target)
        target = _frontier_toward(w, agent, goal, reach, way["given_up"])
        way.update(target=target, looks=0)
        if target is None:
            _finish(w, agent, cmd, CANCELLED, f"goal not reachable: {_why_not(agent, goal)}")
            return
    state = navigate(w, agent, target, dt)
    if agent.memo.get("moved"):
        way["since"] = w.time_s
    if state == "unreachable":
        way["given_up"].append(target)
        way["target"] = None
    if w.time_s - way["since"] > GOTO_PATIENCE_S:
        _finish(w, agent, cmd, CANCELLED, "goal not reachable: no way found beyond the map")


def _why_not(agent: Agent, goal: tuple[int, int]) -> str:
    code = agent.occ.data[goal]
    drone = agent.mobility != "ground"
    if code == WALL:
        return "it is a wall"
    if code == LOW and drone:
        return "it is a low passage, which a drone cannot fly through"
    if drone:
        return "known walls and low passages (no way for a drone) close every way to it"
    return "known walls close every way to it"


def _open_or_unknown(known: np.ndarray, mobility: str) -> np.ndarray:
    return passable(known, mobility) | (known == UNKNOWN)


def _touches_unknown(known: np.ndarray, cell: tuple[int, int]) -> bool:
    """Has ``cell`` an unknown 4-neighbour (is it still a frontier cell)?"""
    r, c = cell
    return any(known[r + dr, c + dc] == UNKNOWN for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1)))


def _frontier_toward(
    w: World,
    agent: Agent,
    goal: tuple[int, int],
    reach: np.ndarray,
    given_up: list[tuple[int, int]],
) -> tuple[int, int] | None:
    """The reachable frontier cell on the shortest way to ``goal`` if the unknown is open,
    skipping cells ``given_up``; None when no such way is left."""
    b = w.building
    known = agent.occ.data
    open_ = _open_or_unknown(known, agent.mobility)
    if not open_[goal]:
        return None
    k = b.pad
    rest = np.full(known.shape, np.inf)  # the way from each cell to the goal [cells]
    rest[k:-k, k:-k] = distance_field(open_[k:-k, k:-k], (goal[0] - k, goal[1] - k))
    cost = reach + rest
    cost[~occupancy_frontier(known, passable(known, agent.mobility))] = np.inf
    r = max(1, int(w.config.exploration.blacklist_radius_m / b.resolution_m))
    for gr, gc in given_up:
        cost[max(0, gr - r) : gr + r + 1, max(0, gc - r) : gc + r + 1] = np.inf
    best = np.unravel_index(int(np.argmin(cost)), cost.shape)
    if not np.isfinite(cost[best]):
        return None
    return int(best[0]), int(best[1])


def transfer(w: World, agent: Agent, cmd: Command, dt: float) -> None:
    """Go home and stay until every picture is with the base."""
    if agent.storage_mb <= 1e-6:
        _finish(w, agent, cmd)
        return
    state = navigate(w, agent, w.base.cell(w.building), dt)
    if state == "arrived":
        waited = agent.memo.setdefault("unload_since", w.time_s)
        linked = picture_link(w, agent.index, w.base.index) is not None
        if w.time_s - waited > w.config.mission.transmit_timeout_s and not linked:
            agent.memo["unload_failed"] = True
            _finish(w, agent, cmd, CANCELLED, "no optical or WiFi link to the base")
    else:
        agent.memo.pop("unload_since", None)


def _link(w: World, a: Agent, b: Agent, channel: str = "optical") -> bool:
    rates = w.rates.get(channel)
    return rates is not None and bool(rates[a.index, b.index] > 0)


def transmit(w: World, agent: Agent, cmd: Command, dt: float) -> None:
    """Send pictures to a mule (holding still unless in the background); the mule
    completes the command, the sender gives up once the mule stays out of range."""
    if not cmd.params.get("background"):
        hold(w, agent)
    mule = w.by_name.get(str(cmd.params.get("to")))
    key = f"tx:{cmd.id}"
    if mule is not None and _link(w, agent, mule):
        agent.memo[key] = w.time_s
    since = agent.memo.setdefault(key, w.time_s)
    if w.time_s - since > w.config.mission.transmit_timeout_s:
        _finish(w, agent, cmd, CANCELLED, "mule out of optical range")


def receive(w: World, agent: Agent, cmd: Command, dt: float) -> None:
    hold(w, agent)
    sender = agent.status.data.get(str(cmd.params.get("from")))
    started = agent.memo.setdefault(f"rx:{cmd.id}", w.time_s)
    if sender is not None and sender["storage_mb"] <= w.config.mission.mule_done_mb:
        _finish(w, agent, cmd)
    elif w.time_s - started > w.config.mission.transmit_timeout_s:
        _finish(w, agent, cmd, CANCELLED, "nothing received")


def mule(w: World, agent: Agent, cmd: Command, dt: float) -> None:
    """Collect a rover's pictures over the optical link, then bring them to the base."""
    m, b = w.config.mission, w.building
    target = w.by_name.get(str(cmd.params.get("target")))
    seen = agent.status.data.get(target.name) if target else None
    if target is None or seen is None:
        _finish(w, agent, cmd, CANCELLED, "unknown target")
        return
    task = agent.memo.setdefault("task", {"id": cmd.id, "since": w.time_s, "tx": None})
    if task["id"] != cmd.id:
        task.update(id=cmd.id, since=w.time_s, tx=None)
    full = agent.storage_mb >= 0.95 * agent.spec.storage_mb
    if _link(w, target, agent):
        if task["tx"] is None:
            task["tx"] = w.issue(
                agent, "transmit", target.name, cmd.priority, to=agent.name, background=True
            )
        if seen["storage_mb"] <= m.mule_done_mb or full:
            agent.set_pool(finish(agent.pool.data, task["tx"], agent.name, COMPLETE))
            _finish(w, agent, cmd)
            # collect, return to the base, then the next rover (section 2.4.4)
            w.issue(agent, "transfer", agent.name, cmd.priority + 1)
            return
        if w.distance_m(agent, target) > 1.5:
            navigate(w, agent, _reachable_near(w, agent, b.cell(seen["x"], seen["y"])), dt)
        else:
            hold(w, agent)
        return
    if w.time_s - task["since"] > m.mule_search_timeout_s:
        _finish(w, agent, cmd, CANCELLED, "rover not reached")
        return
    navigate(w, agent, _reachable_near(w, agent, b.cell(seen["x"], seen["y"])), dt)


def _reachable_near(w: World, agent: Agent, cell: tuple[int, int]) -> tuple[int, int]:
    """``cell`` if the agent can get there on its map, else the nearest cell it can."""
    f = w.field(agent.mobility, agent.occ, agent.cell(w.building), agent.name)
    if np.isfinite(f[cell]):
        return cell
    rows, cols = np.nonzero(np.isfinite(f))
    k = int(np.argmin((rows - cell[0]) ** 2 + (cols - cell[1]) ** 2))
    return int(rows[k]), int(cols[k])


EXECUTORS = {
    "goto": goto,
    "transfer": transfer,
    "transmit": transmit,
    "receive": receive,
    "mule": mule,
}


def act(w: World, agent: Agent, dt: float) -> None:
    """One tick of a mobile agent: battery watch, preemption, then its active command."""
    _watch_battery(w, agent)
    pool, active = activate(agent.pool.data, agent.name)
    agent.set_pool(pool)
    if active is not None and (agent.active is None or agent.active.id != active.id):
        hold(w, agent)
        agent.memo.pop("goal", None)
    agent.active = active
    _background(w, agent, dt)
    agent.memo["camera_on"] = active is not None and active.kind == "image"
    agent.memo["moved"] = False
    if active is None:
        hold(w, agent)
        if agent.storage_mb > 1e-6 and not agent.memo.get("unload_failed"):
            # idle with pictures (say, after a recall): take them home
            w.issue(agent, "transfer", agent.name, w.config.mission.priority_goto)
    elif active.kind in ("explore", "image"):
        if active.kind == "image" and agent.storage_mb >= agent.spec.storage_mb:
            _finish(w, agent, active, COMPLETE, "storage full")
        else:
            explore(w, agent, active, dt, imaging=active.kind == "image")
        if agent.memo.get("camera_on") and agent.spec.camera is not None:
            mb = agent.spec.camera.data_rate_mbs * dt
            agent.storage_mb += mb
            agent.recorded_mb += mb
    else:
        EXECUTORS[active.kind](w, agent, active, dt)
    if active is not None and active.kind == "image" and not agent.pool.data[active.id].live:
        w.issue(agent, "transfer", agent.name, w.config.mission.priority_goto)
    spend_energy(agent, dt, bool(agent.memo.get("moved")))


def _background(w: World, agent: Agent, dt: float) -> None:
    """Run the background commands (Transmit to a mule) beside the active one."""
    for c in live_for(agent.pool.data, agent.name):
        if not c.params.get("background"):
            continue
        if c.status != ACTIVE:
            agent.set_pool(finish(agent.pool.data, c.id, agent.name, ACTIVE))
            c = agent.pool.data[c.id]
        transmit(w, agent, c, dt)


def _watch_battery(w: World, agent: Agent) -> None:
    if agent.mobility == "fixed":
        return
    spec = agent.spec
    trip_s = w.distance_m(agent, w.base) * 1.5 / agent.speed_mps + 30.0
    need = (
        trip_s * spec.locomotion.move_power_w / 3600
        + spec.battery.reserve_fraction * spec.battery.capacity_wh
    )
    if agent.energy_wh >= need:
        return
    for c in live_for(agent.pool.data, agent.name):
        if c.kind == "goto" and c.params.get("recharge"):
            return
    w.issue(
        agent, "goto", agent.name, w.config.mission.priority_low_battery, home=True, recharge=True
    )
