"""The ground truth of a building floor: what is wall, floor, low passage and smoke.

Codes (also used by the agents' occupancy grids, where 0 means unknown):
``FREE`` floor anyone passes, ``LOW`` a crawl space only ground rovers pass (rubble, a
collapsed ceiling), ``WALL``. Grids carry a margin of ``pad`` wall cells around the floor so
that sensor rays and neighbour lookups never leave the array.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from teamsim.config import BuildingParams
from teamsim.configload import ConfigError
from teamsim.geometry import flood

UNKNOWN, FREE, LOW, WALL = 0, 1, 2, 3


@dataclass(frozen=True)
class Building:
    """code: (H+2p, W+2p) int8 truth; smoke: same shape bool; base_cell in padded cells."""

    code: np.ndarray
    smoke: np.ndarray
    resolution_m: float
    pad: int
    base_cell: tuple[int, int]

    @property
    def floor_shape(self) -> tuple[int, int]:
        h, w = self.code.shape
        return h - 2 * self.pad, w - 2 * self.pad

    def cell(self, x: float, y: float) -> tuple[int, int]:
        """Padded (row, col) of world point (x, y) [m]."""
        return math.floor(y / self.resolution_m) + self.pad, math.floor(
            x / self.resolution_m
        ) + self.pad

    def centre(self, cell: tuple[int, int]) -> tuple[float, float]:
        """World (x, y) [m] of a padded cell's centre."""
        r, c = cell
        return (c - self.pad + 0.5) * self.resolution_m, (r - self.pad + 0.5) * self.resolution_m

    def crop(self, grid: np.ndarray) -> np.ndarray:
        p = self.pad
        return grid[p:-p, p:-p] if p else grid

    def ground_passable(self) -> np.ndarray:
        return (self.code == FREE) | (self.code == LOW)

    def reachable(self) -> np.ndarray:
        """Floor cells a ground rover can reach from the base (the area to map and image)."""
        return flood(self.ground_passable(), self.base_cell)

    def unreachable_report(self) -> dict[str, object]:
        """Floor the rovers cannot reach from the base, to say so instead of searching it."""
        lost = self.ground_passable() & ~self.reachable()
        area = float(lost.sum()) * self.resolution_m**2
        regions = []
        remaining = lost.copy()
        while remaining.any():
            seed = tuple(int(v) for v in np.argwhere(remaining)[0])
            part = flood(remaining, (seed[0], seed[1]))
            remaining &= ~part
            rows, cols = np.nonzero(part)
            x0, y0 = self.centre((int(rows.min()), int(cols.min())))
            x1, y1 = self.centre((int(rows.max()), int(cols.max())))
            regions.append({"cells": int(part.sum()), "bbox_m": [x0, y0, x1, y1]})
        return {"cells": int(lost.sum()), "area_m2": area, "regions": regions}


def _pad(code: np.ndarray, smoke: np.ndarray, pad: int) -> tuple[np.ndarray, np.ndarray]:
    return (
        np.pad(code, pad, constant_values=WALL).astype(np.int8),
        np.pad(smoke, pad, constant_values=False),
    )


def generate(params: BuildingParams, pad: int) -> Building:
    """A floor of rooms either side of a corridor, seeded by ``params.seed``.

    Every room opens onto the corridor by a door, some rooms also into a neighbour;
    ``ground_only_rooms`` rooms open only through a low passage (drones stay out), and
    ``smoke_rooms`` rooms are filled with smoke (optical links fade there), and so is the
    corridor's first ``smoke_entrance_m`` from the entrance, where the base stands.
    """
    rng = np.random.default_rng(params.seed)
    res = params.resolution_m
    w, h = round(params.width_m / res), round(params.height_m / res)
    code = np.full((h, w), FREE, dtype=np.int8)
    smoke = np.zeros((h, w), dtype=bool)
    code[0, :] = code[-1, :] = WALL
    code[:, 0] = code[:, -1] = WALL
    cw = max(2, round(params.corridor_width_m / res))
    c0 = (h - cw) // 2
    c1 = c0 + cw  # corridor rows c0 .. c1-1, walls at c0-1 and c1
    code[c0 - 1, :] = WALL
    code[c1, :] = WALL
    door = max(1, round(params.door_width_m / res))
    low = max(1, round(params.low_passage_width_m / res))
    entrance = slice(c0, c1)
    code[entrance, 0] = FREE  # the way in, where the base stands
    rooms: list[tuple[int, int, int, int, int]] = []  # (r0, r1, x0, x1, wall row)
    for r0, r1, wall_row in ((1, c0 - 1, c0 - 1), (c1 + 1, h - 1, c1)):
        x = 1
        while x < w - 1:
            width = round(rng.uniform(params.min_room_width_m, params.max_room_width_m) / res)
            x1 = min(w - 1, x + width)
            if w - 1 - x1 < round(params.min_room_width_m / res):
                x1 = w - 1
            rooms.append((r0, r1, x, x1, wall_row))
            if x1 < w - 1:
                code[r0:r1, x1] = WALL
            x = x1 + 1
    order = rng.permutation(len(rooms))
    ground_only = {int(i) for i in order[: params.ground_only_rooms]}
    smoky = {int(i) for i in order[params.ground_only_rooms :][: params.smoke_rooms]}
    for i, (r0, r1, x0, x1, wall_row) in enumerate(rooms):
        span = low if i in ground_only else door
        start = int(rng.integers(x0 + 1, max(x0 + 2, x1 - span)))
        code[wall_row, start : start + span] = LOW if i in ground_only else FREE
        if i in smoky:
            smoke[r0:r1, x0:x1] = code[r0:r1, x0:x1] != WALL
        nxt = i + 1
        shares_wall = nxt < len(rooms) and rooms[nxt][0] == r0 and x1 < w - 1
        if shares_wall and i not in ground_only and nxt not in ground_only and rng.random() < 0.5:
            y = int(rng.integers(r0 + 1, max(r0 + 2, r1 - door)))
            code[y : y + door, x1] = FREE
    reach = round(params.smoke_entrance_m / res)
    smoke[c0:c1, :reach] = code[c0:c1, :reach] != WALL
    code_p, smoke_p = _pad(code, smoke, pad)
    base = (c0 + cw // 2 + pad, 1 + pad)
    return Building(code_p, smoke_p, res, pad, base)


_CHARS = {"#": WALL, ".": FREE, "l": LOW, "s": FREE, "B": FREE}


def from_rows(rows: list[str], resolution_m: float, pad: int) -> Building:
    """A floor drawn as text: ``#`` wall, ``.`` floor, ``l`` low passage, ``s`` smoke,
    ``B`` the base. Row i of the text covers y in [i res, (i + 1) res)."""
    if not rows or len({len(r) for r in rows}) != 1:
        raise ConfigError("building.rows: expected equally long, non-empty rows")
    code = np.zeros((len(rows), len(rows[0])), dtype=np.int8)
    smoke = np.zeros(code.shape, dtype=bool)
    base = None
    for r, line in enumerate(rows):
        for c, ch in enumerate(line):
            if ch not in _CHARS:
                raise ConfigError(f"building.rows[{r}][{c}]: unknown cell {ch!r}")
            code[r, c] = _CHARS[ch]
            smoke[r, c] = ch == "s"
            if ch == "B":
                base = (r, c)
    if base is None:
        free = np.argwhere(code == FREE)
        if not free.size:
            raise ConfigError("building.rows: no floor cell for the base")
        base = (int(free[0][0]), int(free[0][1]))
    code_p, smoke_p = _pad(code, smoke, pad)
    return Building(code_p, smoke_p, resolution_m, pad, (base[0] + pad, base[1] + pad))


def from_image(path: Path, resolution_m: float, pad: int) -> Building:
    """A floor from a picture: dark wall, grey low passage, light floor, red smoke,
    blue the base. Row i of the image is grid row i."""
    from matplotlib import image  # lazily: only image-based floors need it

    pixels = np.asarray(image.imread(str(path)), dtype=np.float64)
    if pixels.max() > 1.0:
        pixels = pixels / 255.0
    rgb = pixels[..., :3] if pixels.ndim == 3 else np.stack([pixels] * 3, axis=-1)
    red = (rgb[..., 0] > rgb[..., 1] + 0.3) & (rgb[..., 0] > rgb[..., 2] + 0.3)
    blue = (rgb[..., 2] > rgb[..., 0] + 0.3) & (rgb[..., 2] > rgb[..., 1] + 0.3)
    grey = rgb.mean(axis=-1)
    rows = []
    for r in range(grey.shape[0]):
        line = []
        for c in range(grey.shape[1]):
            if blue[r, c]:
                line.append("B")
            elif red[r, c]:
                line.append("s")
            elif grey[r, c] < 0.25:
                line.append("#")
            elif grey[r, c] < 0.6:
                line.append("l")
            else:
                line.append(".")
        rows.append("".join(line))
    return from_rows(rows, resolution_m, pad)


def load(params: BuildingParams, pad: int, base_dir: Path | None = None) -> Building:
    """The building the parameters describe: a file if named, else the generator."""
    if params.file is None:
        return generate(params, pad)
    path = Path(params.file)
    if not path.is_absolute() and base_dir is not None:
        path = base_dir / path
    if not path.exists():
        raise ConfigError(f"building.file: no such file {params.file!r}")
    if path.suffix.lower() == ".json":
        data = json.loads(path.read_text())
        if not isinstance(data, dict) or "rows" not in data:
            raise ConfigError("building.file: a JSON floor needs a 'rows' list")
        return from_rows(
            list(data["rows"]), float(data.get("resolution_m", params.resolution_m)), pad
        )
    return from_image(path, params.resolution_m, pad)
