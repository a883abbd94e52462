"""The base's part of the mission flow (section 2.4.4), and the commands a user adds.

At the start the base sends each agent to a frontier it sees (Goto), then to work: drones
Explore, ground rovers Image. Once a drone has no occupancy frontier left and the base's own
occupancy grid is complete by the table's rule (section 2.4.4: mules follow the end of
exploration), the base
sends it as a data mule to each rover that holds enough pictures, again and again, until the
rovers come home. Everything the base decides goes into its own command pool; the agents learn of
it only through merges.
"""

from __future__ import annotations

from typing import Any

from teamsim.agent import Agent, passable
from teamsim.frontier import frontiers, occupancy_frontier
from teamsim.world import World

USER_KINDS = ("recall", "mule", "explore", "image", "goto", "transfer", "cancel")


def coordinate(w: World, base: Agent) -> None:
    m = w.config.mission
    if not base.memo.get("dispatched"):
        base.memo["dispatched"] = True
        _dispatch(w, base)
        return
    if m.recall_when_imaged and not base.memo.get("recalled") and _imaging_complete(w, base):
        # section 2.4.4: the rovers come home "when recalled by the Base if it determines
        # the imaging is complete", by the same rule as the table's imaging column
        base.memo["recalled"] = True
        for st in base.status.data.values():
            if st["kind"] == "ugv" and st.get("active_kind") == "image":
                w.issue(base, "goto", st["name"], m.priority_recall, home=True, recall=True)
    drones = [a for a in w.agents if a.kind == "uav"]
    if not drones or not m.mules or (m.mule_after_occupancy and not _grid_complete(w, base)):
        return
    pool = base.pool.data
    for drone in drones:
        mine = [c for c in pool.values() if c.agent == drone.name]
        explored = any(c.kind == "explore" and not c.live for c in mine) and not any(
            c.kind == "explore" and c.live for c in mine
        )
        if not explored:
            continue
        for name, st in base.status.data.items():
            if st["kind"] != "ugv" or st["storage_mb"] < m.mule_min_mb:
                continue
            if st.get("active_kind") not in ("image", "transmit"):
                continue
            pending = any(
                c.kind == "mule" and c.live and c.params.get("target") == name
                for c in pool.values()
            )
            if not pending:
                w.issue(base, "mule", drone.name, m.priority_mule, target=name)
                pool = base.pool.data


def _grid_complete(w: World, base: Agent) -> bool:
    """Is the base's occupancy grid complete by the rule the table's column uses: the floor
    it knows covers ``complete_fraction`` of A, the area to be searched?

    The paper's occupancy column and its mule trigger are one event (section 2.4.4: mules
    once exploration is done; table 2.6, case 3: grid at 600 s, first pictures at 750 s).
    The base is told A, as eq. 2.5 takes it, not where that floor lies. A stricter "no
    frontier cell left" waits for every wall cell along the floor's edge to be sighted,
    which comes hundreds of seconds after the floor itself is known (case 3, seed 3: floor
    known at 726 s, last wall cell at 933 s). Cached per revision: asked every tick."""
    memo = base.memo.get("grid_complete")
    if memo is None or memo[0] != base.occ.id:
        known = int(passable(base.occ.data, "ground").sum())
        done = known >= w.config.complete_fraction * w.search_area_cells
        memo = (base.occ.id, done)
        base.memo["grid_complete"] = memo
    return bool(memo[1])


def _imaging_complete(w: World, base: Agent) -> bool:
    """Do the pictures the base knows of cover ``complete_fraction`` of A? (Its imaging
    grid as merged so far; cached per revision.)"""
    memo = base.memo.get("imaging_complete")
    if memo is None or memo[0] != base.img.id:
        imaged = int((base.img.data & passable(base.occ.data, "ground")).sum())
        memo = (base.img.id, imaged >= w.config.complete_fraction * w.search_area_cells)
        base.memo["imaging_complete"] = memo
    return bool(memo[1])


def _dispatch(w: World, base: Agent) -> None:
    """Send every agent the base hears to a frontier, then to explore or image."""
    m, b = w.config.mission, w.building
    here = base.cell(b)
    known = base.occ.data
    goals = frontiers(occupancy_frontier(known, passable(known, "air")), here, b.resolution_m, 1.0)
    goals.sort(key=lambda f: (f.goal[0] - here[0]) ** 2 + (f.goal[1] - here[1]) ** 2)
    team = [w.by_name[n] for n in base.status.data if n != base.name]
    for k, agent in enumerate(team):
        if goals:
            x, y = b.centre(goals[(len(goals) - 1 - k) % len(goals)].goal)
            w.issue(base, "goto", agent.name, m.priority_goto, x=x, y=y)
        if agent.kind == "uav":
            w.issue(base, "explore", agent.name, m.priority_explore)
        elif agent.kind == "ugv":
            w.issue(base, "image", agent.name, m.priority_image)


def user_command(w: World, kind: str, priority: int | None, params: dict[str, Any]) -> list[str]:
    """A command a student or teacher adds to the base's pool; returns the command ids.

    kinds: recall (``agent`` or every agent: go home, dropping lower-priority work), mule
    (``target`` rover, optional ``agent`` drone), explore / image (``agent``), goto
    (``agent``, ``x``, ``y`` [m]), transfer (``agent``), cancel (``command`` id).
    """
    m, base = w.config.mission, w.base
    if kind not in USER_KINDS:
        raise ValueError(f"kind: expected one of {', '.join(USER_KINDS)}, got {kind!r}")
    mobile = [a.name for a in w.agents if a is not base]
    if kind == "cancel":
        cid = str(params.get("command", ""))
        if cid not in base.pool.data:
            raise ValueError(f"command: no command {cid!r} in the base's pool")
        from teamsim.commands import CANCELLED, finish

        base.set_pool(finish(base.pool.data, cid, base.name, CANCELLED, "cancelled by user"))
        return [cid]
    default = {"recall": m.priority_recall, "mule": m.priority_mule}.get(kind, 80)
    prio = default if priority is None else int(priority)
    if kind == "mule":
        target = params.get("target")
        if target not in mobile or w.by_name[str(target)].kind != "ugv":
            raise ValueError(f"target: expected a ground rover, got {target!r}")
        drones = [a.name for a in w.agents if a.kind == "uav"]
        agent = params.get("agent", drones[0] if drones else None)
        if agent not in drones:
            raise ValueError("agent: this team has no drone to send as a mule")
        return [w.issue(base, "mule", str(agent), prio, target=str(target))]
    names = mobile if kind == "recall" and "agent" not in params else [params.get("agent")]
    for name in names:
        if name not in mobile:
            raise ValueError(f"agent: expected one of {', '.join(mobile)}, got {name!r}")
        if kind == "image" and w.by_name[str(name)].spec.camera is None:
            raise ValueError(f"agent: {name} has no camera to image with")
    ids = []
    for name in names:
        assert isinstance(name, str)
        if kind == "recall":
            ids.append(w.issue(base, "goto", name, prio, home=True, recall=True))
        elif kind == "goto":
            height, width = w.building.floor_shape
            extent = {"x": width * w.building.resolution_m, "y": height * w.building.resolution_m}
            for key in ("x", "y"):
                value = params.get(key)
                if isinstance(value, bool) or not isinstance(value, int | float):
                    raise ValueError(f"{key}: expected a number [m]")
                if not 0 <= value < extent[key]:
                    raise ValueError(
                        f"{key}: expected 0 to {extent[key]:g} m (the floor), got {value}"
                    )
            ids.append(
                w.issue(base, "goto", name, prio, x=float(params["x"]), y=float(params["y"]))
            )
        else:
            ids.append(w.issue(base, kind, name, prio))
    return ids
