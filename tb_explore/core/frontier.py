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
- a frontier counts only if some reached cell lies within ``goal_radius`` cells of it:
  its ``goal_cell`` is the one with the shortest path from the robot (``distance``
  [cells]), ``middle_cell`` the one nearest the frontier's centroid (``middle_distance``).
Measuring the frontier on the whole free region keeps a 0.5 m doorway a frontier of
0.5 m although the robot's centre can only use its middle 0.15 m. Unknown space behind
a wall, or next to free space the robot cannot get near, is never reported.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tb_explore.core._grid_kernels import label_rowmajor
from tb_explore.core.planning import wavefront_distance

Cell = tuple[int, int]

# 4-neighbour shifts (dr, dc)
_N4 = ((1, 0), (-1, 0), (0, 1), (0, -1))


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


def _shift(a: np.ndarray, dr: int, dc: int, fill: float) -> np.ndarray:
    """out[r, c] = a[r + dr, c + dc] (fill outside)."""
    h, w = a.shape
    out = np.full_like(a, fill)
    rs = slice(max(0, -dr), h - max(0, dr))
    cs = slice(max(0, -dc), w - max(0, dc))
    rd = slice(max(0, dr), h - max(0, -dr))
    cd = slice(max(0, dc), w - max(0, -dc))
    out[rs, cs] = a[rd, cd]
    return out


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


def _disc_offsets(radius: int) -> np.ndarray:
    rr, cc = np.mgrid[-radius : radius + 1, -radius : radius + 1]
    keep = rr * rr + cc * cc <= radius * radius
    return np.stack([rr[keep], cc[keep]], axis=1)


def frontier_search(
    free: np.ndarray,
    unknown: np.ndarray,
    robot_cell: Cell,
    min_size_cells: int,
    passable: np.ndarray | None = None,
    start_radius: int = 8,
    goal_radius: int = 6,
    tolerance: float = 2.0,
) -> FrontierSearch:
    """Frontiers reachable from ``robot_cell`` (see the module docstring).

    ``passable`` (default: ``free``) restricts the wavefront, e.g. to cells where the
    robot's footprint fits. When the robot's own cell is not passable (it stands in an
    inflated zone or on unknown cells) the wavefront starts from the nearest passable
    cell within ``start_radius`` cells. ``goal_radius`` [cells]: how far from a frontier
    its goal cell may be. ``tolerance`` [cells]: see :func:`wavefront_distance`.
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
    dist = wavefront_distance(pas, start, tolerance=tolerance)
    reached = np.isfinite(dist)
    # The free region: free components (8-connected) that contain reached cells.
    free_labels, _ = label_components(free, 8)
    ids = np.unique(free_labels[reached])
    region = np.isin(free_labels, ids[ids >= 0])
    near = np.zeros_like(region)
    for dr, dc in _N4:
        near |= _shift(region, dr, dc, False)
    fmask = unknown & near
    labels, n = label_components(fmask, 8)
    if n == 0:
        return FrontierSearch([], dist, start)
    fr, fc = np.nonzero(fmask)
    lab = labels[fr, fc]
    order = np.argsort(lab, kind="stable")
    bounds = np.searchsorted(lab[order], np.arange(n + 1))
    disc = _disc_offsets(int(goal_radius))
    frontiers = []
    for k in range(n):
        sel = order[bounds[k] : bounds[k + 1]]
        size = int(sel.size)
        if size < min_size_cells:
            continue
        cells = np.stack([fr[sel], fc[sel]], axis=1)
        # reached cells within goal_radius of the group (window around its bounding box)
        r0 = max(int(cells[:, 0].min()) - goal_radius, 0)
        r1 = min(int(cells[:, 0].max()) + goal_radius + 1, h)
        c0 = max(int(cells[:, 1].min()) - goal_radius, 0)
        c1 = min(int(cells[:, 1].max()) + goal_radius + 1, w)
        win = np.zeros((r1 - r0, c1 - c0), bool)
        pr = cells[:, 0][:, None] + disc[None, :, 0] - r0
        pc = cells[:, 1][:, None] + disc[None, :, 1] - c0
        ok = (pr >= 0) & (pr < win.shape[0]) & (pc >= 0) & (pc < win.shape[1])
        win[pr[ok], pc[ok]] = True
        win &= reached[r0:r1, c0:c1]
        if not win.any():
            continue
        cr, cc = np.nonzero(win)
        cr += r0
        cc += c0
        cd = dist[cr, cc]
        cen = cells.mean(axis=0)
        best = int(np.argmin(cd))
        mid = int(np.argmin((cr - cen[0]) ** 2 + (cc - cen[1]) ** 2))
        frontiers.append(
            Frontier(
                cells=cells,
                size=size,
                centroid=(float(cen[0]), float(cen[1])),
                goal_cell=(int(cr[best]), int(cc[best])),
                distance=float(cd[best]),
                middle_cell=(int(cr[mid]), int(cc[mid])),
                middle_distance=float(cd[mid]),
            )
        )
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
