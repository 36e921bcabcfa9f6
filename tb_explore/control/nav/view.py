"""A crop of the navigation costmap: the known part of its layers around the robot, what the
planner and the frontier search work on (:meth:`tb_explore.control.nav.costmap.Costmap.crop`
makes one). Cells are the crop's local ``(row, col)``; world points are x, y [m] in the map
frame.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from tb_explore.core.planning import AStarGrid, distance_transform

Cell = tuple[int, int]


@dataclass(eq=False)
class CostmapView:
    """A crop of the costmap: local cell ``(r, c)`` is map cell ``(r + r0, c + c0)``.

    Bool masks ``free`` (known free, minus obstacles), ``unknown``, ``obstacles`` (map,
    memory and bump marks), ``passable`` (free and not lethal); ``cost`` from the cost
    rule (lethal cells around the robot lowered to ``nav.costmap.escape_cost`` so it can plan out);
    ``robot`` is the robot's local cell; ``robot_radius`` [m] the radius the cost kept
    from the faces (half a cell less in a ``tight`` view), ``margin`` [m] the inflation
    margin (a narrow place keeps less to a face); ``escaped``: the robot stood on a lethal
    cell and the escape cost was applied; ``clipped``: the crop is a window around the
    robot that leaves some of the known area out.
    """

    r0: int
    c0: int
    resolution: float  # [m/cell]
    origin: tuple[float, float]  # [m] world x, y of the map's cell (0, 0) corner
    free: np.ndarray
    unknown: np.ndarray
    obstacles: np.ndarray
    cost: np.ndarray
    passable: np.ndarray
    robot: Cell
    robot_radius: float = 0.178  # [m]
    margin: float = 0.07  # [m]
    tight: bool = False
    escaped: bool = False
    clipped: bool = False  # cut to a window around the robot: the known area reaches beyond
    _astar: AStarGrid | None = field(default=None, repr=False)
    # (obstacles, max_dist) -> distance_transform(obstacles, max_dist): a crop passes its
    # costmap's cache
    distances: Callable[[np.ndarray, float], np.ndarray] | None = field(default=None, repr=False)

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols) of the crop."""
        return self.cost.shape  # type: ignore[return-value]

    def to_world(self, r: float, c: float) -> tuple[float, float]:
        """World x, y [m] of the centre of local cell (r, c) (fractional cells allowed)."""
        res = self.resolution
        return (
            self.origin[0] + (c + self.c0 + 0.5) * res,
            self.origin[1] + (r + self.r0 + 0.5) * res,
        )

    def to_cell(self, x: float, y: float) -> Cell:
        """Local cell (row, col) holding world point x, y [m] (may lie outside the crop)."""
        res = self.resolution
        return (
            int(math.floor((y - self.origin[1]) / res)) - self.r0,
            int(math.floor((x - self.origin[0]) / res)) - self.c0,
        )

    def contains(self, cell: Cell) -> bool:
        """Whether a local cell lies inside the crop."""
        h, w = self.shape
        return 0 <= cell[0] < h and 0 <= cell[1] < w

    def astar(self) -> AStarGrid:
        """The cost prepared for A* queries (built once per view)."""
        if self._astar is None:
            self._astar = AStarGrid(self.cost)
        return self._astar

    def obstacle_distance(self, max_dist: float) -> np.ndarray:
        """Distance [cells] from each cell centre to the nearest obstacle cell centre, exact
        up to ``max_dist`` [cells] (:func:`~tb_explore.core.planning.distance_transform`);
        read-only when it comes from the costmap's cache."""
        if self.distances is not None:
            return self.distances(self.obstacles, float(max_dist))
        return distance_transform(self.obstacles, max_dist=max_dist)


WINDOW_TILES = 8  # a search window's sides snap to tiles of 1/8 of its half-side


def crop_box(
    known: np.ndarray, robot: Cell, include: list[Cell], half: int | None
) -> tuple[tuple[int, int, int, int], bool] | None:
    """The cell box (first row, last row, first col, last col) a crop covers: the ``known``
    cells' bounding box, the ``robot`` cell and the ``include`` cells, cut to the square of
    at least ``half`` cells either side of the robot when given; with whether that cut left
    known cells out. None when nothing is known. The cut's sides are snapped outwards to
    whole tiles of ``half / WINDOW_TILES`` cells, so it stays in place while the robot
    moves within a tile and the crop's caches are reused."""
    rows = np.flatnonzero(known.any(axis=1))
    cols = np.flatnonzero(known.any(axis=0))
    if rows.size == 0:
        return None
    rr, cc = robot
    lo_r, hi_r = min(int(rows[0]), rr), max(int(rows[-1]), rr)
    lo_c, hi_c = min(int(cols[0]), cc), max(int(cols[-1]), cc)
    for pr, pc in include:
        lo_r, hi_r, lo_c, hi_c = min(lo_r, pr), max(hi_r, pr), min(lo_c, pc), max(hi_c, pc)
    box = (lo_r, hi_r, lo_c, hi_c)
    if half is None:
        return box, False
    tile = max(half // WINDOW_TILES, 1)  # [cells]
    r_lo, c_lo = (rr - half) // tile * tile, (cc - half) // tile * tile
    r_hi, c_hi = -(-(rr + half) // tile) * tile, -(-(cc + half) // tile) * tile
    cut = (max(lo_r, r_lo), min(hi_r, r_hi), max(lo_c, c_lo), min(hi_c, c_hi))
    return cut, cut != box
