"""A goto a person adds to the base's pool is carried out, even to a place the rover has not
mapped yet (the bugs: a rover without a drone refused almost every such goto at once, "goal
not reachable on the known map", so a click on the map seemed to do nothing; then it drove to
the reachable cell nearest the goal as the crow flies, which mostly lay behind a wall from
it, waited there seeing nothing new, and gave the goto up)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from teamsim.building import WALL
from teamsim.config import load_config
from teamsim.geometry import supercover
from teamsim.simulation import Simulation


def _rover_goto(case: str, seed: int, at_s: float, x: float, y: float) -> tuple[Simulation, str]:
    sim = Simulation(load_config(case), seed)
    sim.run(until_s=at_s)
    rover = next(a for a in sim.world.agents if a.kind == "ugv")
    return sim, sim.add_base_command("goto", agent=rover.name, x=x, y=y)[0]


@pytest.mark.parametrize(("case", "seed"), [("1", 1), ("2", 2)])
def test_a_goto_beyond_the_rovers_map_is_carried_out_within_five_minutes(
    case: str, seed: int
) -> None:
    sim, cid = _rover_goto(case, seed, 60.0, 4.0, 3.5)
    w = sim.world
    rover = next(a for a in w.agents if a.kind == "ugv")
    assert not np.isfinite(
        w.field(rover.mobility, rover.occ, rover.cell(w.building))[w.building.cell(4.0, 3.5)]
    ), "the goal should lie beyond the rover's map when the goto is given"
    for _ in range(300):
        sim.run(until_s=sim.time_s + 1.0)
        if w.base.pool.data[cid].status == "complete":
            break
    command = w.base.pool.data[cid]
    assert command.status == "complete", command
    assert sim.time_s <= 60.0 + 300.0


@pytest.mark.parametrize(("x", "y"), [(10.2, 2.9), (9.7, 7.8), (8.7, 10.1)])
def test_a_goto_behind_a_wall_is_carried_out_within_five_minutes(x: float, y: float) -> None:
    """Case 1, seed 2, a minute in: the reachable cell nearest each goal lies across a wall
    from it, so the rover must find the way round through rooms it has not seen."""
    sim, cid = _rover_goto("1", 2, 60.0, x, y)
    w, b = sim.world, sim.world.building
    rover = next(a for a in w.agents if a.kind == "ugv")
    goal = b.cell(x, y)
    reach = w.field(rover.mobility, rover.occ, rover.cell(b))
    assert not np.isfinite(reach[goal]), "the goal should lie beyond the rover's map"
    rows, cols = np.nonzero(np.isfinite(reach))
    k = int(np.argmin((rows - goal[0]) ** 2 + (cols - goal[1]) ** 2))
    dr, dc = goal[0] - int(rows[k]), goal[1] - int(cols[k])
    line_r, line_c = supercover(dr, dc)
    assert (b.code[line_r + int(rows[k]), line_c + int(cols[k])] == WALL).any(), (
        "the nearest reachable cell should lie across a wall from the goal"
    )
    statuses = []
    while sim.time_s < 60.0 + 300.0 and w.base.pool.data[cid].live:
        sim.run(until_s=sim.time_s + 5.0)
        status = w.base.pool.data[cid].status  # as the base hears it, over the radio
        if not statuses or statuses[-1] != status:
            statuses.append(status)
    command = w.base.pool.data[cid]
    assert command.status == "complete", command
    assert statuses == ["active", "complete"]


def test_a_goto_into_a_wall_gives_up_saying_so() -> None:
    sim = Simulation(load_config("1"), 1)
    b = sim.world.building
    rows, cols = np.nonzero(b.code[b.pad : -b.pad, b.pad : -b.pad] == WALL)
    x, y = b.centre((int(rows[len(rows) // 2]) + b.pad, int(cols[len(cols) // 2]) + b.pad))
    rover = next(a for a in sim.world.agents if a.kind == "ugv")
    cid = sim.add_base_command("goto", agent=rover.name, x=x, y=y)[0]
    sim.run(until_s=300.0)
    command = sim.world.base.pool.data[cid]
    assert command.status == "cancelled"
    assert "not reachable" in command.note


def test_a_goto_off_the_floor_is_refused_naming_the_field() -> None:
    sim = Simulation(load_config("1"), 1)
    _height, width = sim.world.building.floor_shape
    with pytest.raises(ValueError, match=r"^x: expected 0 to .* m \(the floor\)"):
        sim.add_base_command("goto", agent="ugv1", x=width * 10.0, y=1.0)
    with pytest.raises(ValueError, match=r"^y: "):
        sim.add_base_command("goto", agent="ugv1", x=1.0, y=-math.inf)


@pytest.mark.slow
def test_a_drones_goto_where_only_low_passages_lead_is_cancelled_saying_so() -> None:
    """Case 3, seed 1, two minutes in: the drone knows the room at (0.6, 10.1) m, which only
    a ground rover can reach (through a low passage); the drone says so at once."""
    sim = Simulation(load_config("3"), 1)
    sim.run(until_s=120.0)
    drone = next(a for a in sim.world.agents if a.kind == "uav")
    cid = sim.add_base_command("goto", agent=drone.name, x=0.6, y=10.1)[0]
    sim.run(until_s=180.0)
    command = sim.world.base.pool.data[cid]
    assert command.status == "cancelled"
    assert command.note == (
        "goal not reachable: known walls and low passages (no way for a drone) close every way"
        " to it"
    )
