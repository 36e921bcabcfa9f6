"""Frontier search: where known, reachable free space meets unknown space.

Definitions (explore_lite's, adapted so that doorways are not lost to inflation), on a
grid indexed ``[row, col]``:
- the *wavefront* runs from the robot's cell over passable cells (known free minus what
  the caller excludes, e.g. where the robot's footprint would hit an obstacle), with
  8-connected moves, diagonals only past passable corners (A*'s moves, so a reached cell
  has a plan); its cells are *reached*;
- the robot's *free region* is the known-free space 8-connected to the reached cells
  (it also holds the free cells next to walls that the footprint cannot enter);
- a *frontier cell* is an UNKNOWN cell with a 4-neighbour in the free region;
- frontier cells are grouped 8-connected; groups smaller than ``min_size_cells`` are
  dropped (explore_lite keeps size * resolution >= min_frontier_size);
- a frontier counts only if some reached cell lies within ``goal_radius`` cells of it
  *on its side*: at most ``goal_radius`` moves from it through cells the camera sees
  through (free region or unknown), so never across a wall (a frontier seen through a
  door beyond a wall is not a goal on the wall's near side, where the robot would look at
  the wall); its ``goal_cell`` is the one with the shortest path from the robot
  (``distance`` [cells]), ``middle_cell`` the one nearest the frontier's centroid
  (``middle_distance``).
Measuring the frontier on the whole free region keeps a 0.5 m doorway a frontier of
0.5 m although the robot's centre can only use its middle 0.15 m. Unknown space behind
a wall, or next to free space the robot cannot get near, is never reported.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tb_explore.core._frontier_kernel import frontier_groups
from tb_explore.core._grid_kernels import label_rowmajor
from tb_explore.core.planning import wavefront_distance

Cell = tuple[int, int]


@dataclass(frozen=True, eq=False)
class Frontier:
    """One group of frontier cells."""

    cells: np.ndarray  # (N, 2) int [row, col] of the unknown frontier cells
    size: int  # [cells] N
    centroid: tuple[float, float]  # (row, col) mean of the cells
    goal_cell: Cell  # reached free cell next to the frontier with the shortest path
    distance: float  # [cells] path length from the robot to goal_cell
    middle_cell: Cell  # reached free cell next to the frontier nearest its centroid
    middle_distance: float  # [cells] path length from the robot to middle_cell


@dataclass(frozen=True, eq=False)
class FrontierSearch:
    """Everything one search computed."""

    frontiers: list[Frontier]  # sorted by distance, nearest first
    distance: np.ndarray  # [cells] wavefront path length from the robot, inf unreached
    start: Cell | None  # the cell the wavefront started from (None: no passable cell)


def label_components(mask: np.ndarray, connectivity: int = 8) -> tuple[np.ndarray, int]:
    """Connected components of a bool mask: (labels int32, -1 outside, 0..n-1; n).

    Labels are numbered in row-major order of each component's first cell
    (``connectivity`` 8 or 4; a compiled flood fill).
    """
    if connectivity not in (4, 8):
        raise ValueError(f"connectivity must be 4 or 8, not {connectivity}")
    m = np.ascontiguousarray(mask, dtype=bool)
    labels, n = label_rowmajor(m, connectivity == 8)
    return labels, int(n)


def nearest_passable(passable: np.ndarray, cell: Cell, radius: int) -> Cell | None:
    """The passable cell nearest (Euclidean) to ``cell`` within ``radius`` cells, or None."""
    h, w = passable.shape
    r, c = int(cell[0]), int(cell[1])
    r0, r1 = max(0, r - radius), min(h, r + radius + 1)
    c0, c1 = max(0, c - radius), min(w, c + radius + 1)
    if r0 >= r1 or c0 >= c1:
        return None
    win = passable[r0:r1, c0:c1]
    if not win.any():
        return None
    rr, cc = np.nonzero(win)
    d2 = (rr + r0 - r) ** 2 + (cc + c0 - c) ** 2
    k = int(np.argmin(d2))
    if d2[k] > radius * radius:
        return None
    return int(rr[k] + r0), int(cc[k] + c0)


def frontier_search(
    free: np.ndarray,
    unknown: np.ndarray,
    robot_cell: Cell,
    min_size_cells: int,
    passable: np.ndarray | None = None,
    start_radius: int = 8,
    goal_radius: int = 6,
) -> FrontierSearch:
    """Frontiers reachable from ``robot_cell`` (see the module docstring).

    ``passable`` (default: ``free``) restricts the wavefront, e.g. to cells where the
    robot's footprint fits. When the robot's own cell is not passable (it stands in an
    inflated zone or on unknown cells) the wavefront starts from the nearest passable
    cell within ``start_radius`` cells. ``goal_radius`` [cells]: how far from a frontier
    its goal cell may be.
    """
    free = np.asarray(free, bool)
    unknown = np.asarray(unknown, bool) & ~free
    pas = free if passable is None else (np.asarray(passable, bool) & free)
    h, w = free.shape
    r, c = int(robot_cell[0]), int(robot_cell[1])
    start: Cell | None = None
    if 0 <= r < h and 0 <= c < w and pas[r, c]:
        start = (r, c)
    else:
        start = nearest_passable(pas, (r, c), start_radius)
    if start is None:
        return FrontierSearch([], np.full((h, w), np.inf), None)
    dist = wavefront_distance(pas, start)
    cells, bounds, cen, goal, mid, goal_d, mid_d = frontier_groups(
        np.ascontiguousarray(free),
        np.ascontiguousarray(unknown),
        dist,
        int(min_size_cells),
        int(goal_radius),
    )
    frontiers = [
        Frontier(
            cells=cells[a:b],
            size=b - a,
            centroid=(cr, cc),
            goal_cell=(gr, gc),
            distance=gd,
            middle_cell=(mr, mc),
            middle_distance=md,
        )
        for a, b, (cr, cc), (gr, gc), gd, (mr, mc), md in zip(
            bounds[:-1].tolist(),
            bounds[1:].tolist(),
            cen.tolist(),
            goal.tolist(),
            goal_d.tolist(),
            mid.tolist(),
            mid_d.tolist(),
            strict=True,
        )
    ]
    frontiers.sort(key=lambda f: (f.distance, f.goal_cell))
    return FrontierSearch(frontiers, dist, start)


def find_frontiers(
    free: np.ndarray,
    unknown: np.ndarray,
    robot_cell: Cell,
    min_size_cells: int,
    passable: np.ndarray | None = None,
) -> list[Frontier]:
    """The reachable frontiers (nearest first); see :func:`frontier_search`."""
    return frontier_search(free, unknown, robot_cell, min_size_cells, passable).frontiers
