"""Building floors: the generator, JSON and image floors."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from teamsim.building import FREE, LOW, WALL, from_image, from_rows, generate
from teamsim.config import load_config


def test_generated_floor_is_seeded_closed_and_reachable() -> None:
    params = load_config("1").building
    a, b = generate(params, pad=3), generate(params, pad=3)
    assert np.array_equal(a.code, b.code)
    floor = a.crop(a.code)
    assert (floor[0] == WALL).all() and (floor[-1] == WALL).all() and (floor[:, -1] == WALL).all()
    assert (floor == LOW).any(), "a low passage only ground rovers pass"
    assert a.crop(a.smoke).any()
    assert a.unreachable_report()["cells"] == 0
    reach = a.reachable()
    assert reach[a.base_cell] and reach.sum() == a.ground_passable().sum()


def test_image_and_text_floors_agree(tmp_path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import image

    rows = ["#####", "#B.l#", "#..s#", "#####"]
    colours = {"#": (0, 0, 0), ".": (1, 1, 1), "l": (0.4, 0.4, 0.4), "s": (1, 0, 0), "B": (0, 0, 1)}
    pixels = np.array([[colours[ch] for ch in row] for row in rows], dtype=float)
    path = tmp_path / "floor.png"
    image.imsave(path, pixels)
    a, b = from_image(path, 0.5, pad=1), from_rows(rows, 0.5, pad=1)
    assert np.array_equal(a.code, b.code) and np.array_equal(a.smoke, b.smoke)
    assert a.base_cell == b.base_cell == (2, 2)
    assert a.code[2, 3] == FREE and a.code[2, 4] == LOW


def test_smoke_at_the_entrance_fills_the_corridor_by_the_base_and_nothing_else() -> None:
    """The 'smoke at base' ablation: the corridor's first metres, where the base stands and
    the pictures are handed over; the floor plan and the rooms' smoke stay as they were."""
    import dataclasses

    params = load_config("3").building
    plain = generate(params, pad=3)
    smoky = generate(dataclasses.replace(params, smoke_entrance_m=6.0), pad=3)
    assert np.array_equal(plain.code, smoky.code)
    assert not plain.smoke[plain.base_cell] and smoky.smoke[smoky.base_cell]
    added = smoky.smoke & ~plain.smoke
    res = params.resolution_m
    cols = np.nonzero(added.any(axis=0))[0] - smoky.pad
    assert cols.min() == 0 and (cols.max() + 1) * res == 6.0
    assert not (added & (smoky.code == WALL)).any()
    assert (smoky.smoke >= plain.smoke).all(), "the rooms' smoke is kept"
