"""How far a run's map agrees with a reference map of the same world (both map_server maps).

The reference is typically a map a ROS user already trusts (the nav2 map published with the
TurtleBot3 world, or one a real robot made of a real building). Both maps are placed in the
world frame by their ``origin``; a reference made by SLAM sits a few centimetres off the
world frame, so the comparison also tries whole-cell shifts of the reference up to
``max_shift`` and reports the best one with the figures.

A reference made by SLAM from a real laser also draws its walls a cell or two thicker than
they are, on the room's side too: on the TurtleBot3 world 16.5% of the nav2 map's wall cells
lie on floor that is free in the ground truth itself. So besides the strict share of its wall
cells that are free in ours, the share that are free with no occupied cell of ours within
``tolerance`` cells (the wall drawn a cell away) is reported.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tb_explore.core.mapserver import LoadedMap
from tb_explore.core.planning import distance_transform

FREE, OCCUPIED, UNKNOWN = 0, 100, -1


@dataclass(frozen=True)
class MapAgreement:
    """Agreement of ``ours`` with ``reference``, at the best shift of the reference."""

    free_kept: float  # fraction of the reference's free cells that are free in ours
    walls_free: float  # fraction of the reference's occupied cells that are free in ours
    walls_missed: float  # ... free in ours with no occupied cell of ours within tolerance
    shift: tuple[float, float]  # [m] (dx, dy) applied to the reference's cell centres
    reference_free: int  # free cells of the reference
    reference_occupied: int  # occupied cells of the reference


def _lookup(ours: LoadedMap, x: np.ndarray, y: np.ndarray, grid: np.ndarray | None = None):
    """Values of ``grid`` (default ``ours.classes``) at world points (x, y) [m] on ``ours``'s
    cells; UNKNOWN outside the map."""
    grid = ours.classes if grid is None else grid
    ox, oy = ours.origin[0], ours.origin[1]
    col = np.floor((x - ox) / ours.resolution).astype(np.int64)
    row = np.floor((y - oy) / ours.resolution).astype(np.int64)
    h, w = ours.classes.shape
    inside = (row >= 0) & (row < h) & (col >= 0) & (col < w)
    out = np.full(x.shape, UNKNOWN, dtype=grid.dtype)
    out[inside] = grid[row[inside], col[inside]]
    return out


def compare_maps(
    reference: LoadedMap, ours: LoadedMap, max_shift: float = 0.25, tolerance: int = 1
) -> MapAgreement:
    """The agreement of ``ours`` with ``reference`` (see :class:`MapAgreement`).

    Shifts of whole reference cells up to ``max_shift`` [m] in x and y are tried; the one with
    the most reference free cells free in ours (ties: fewer walls free) wins. ``tolerance``
    [cells] (8-connected steps) is the reach of ``walls_missed``. Maps with a rotated origin
    are refused (ValueError): neither map_server nor gmapping writes them.
    """
    if reference.origin[2] != 0.0 or ours.origin[2] != 0.0:
        raise ValueError("maps with a rotated origin (yaw != 0) are not supported")
    if not (math.isfinite(max_shift) and max_shift >= 0.0):
        raise ValueError(f"max_shift must be >= 0, got {max_shift!r}")
    res = reference.resolution
    rows_f, cols_f = np.nonzero(reference.classes == FREE)
    rows_o, cols_o = np.nonzero(reference.classes == OCCUPIED)
    if rows_f.size == 0:
        raise ValueError("the reference map has no free cells")

    def centres(rows: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return (
            reference.origin[0] + (cols + 0.5) * res,
            reference.origin[1] + (rows + 0.5) * res,
        )

    fx, fy = centres(rows_f, cols_f)
    wx, wy = centres(rows_o, cols_o)
    steps = int(math.floor(max_shift / res + 1e-9))
    # free cells of ours with no occupied cell within ``tolerance`` (chessboard) cells
    occupied = ours.classes == OCCUPIED
    far = distance_transform(occupied, max_dist=tolerance + 2.0) > tolerance * math.sqrt(2.0)
    lonely = ((ours.classes == FREE) & far).astype(np.int8)
    best: tuple[float, float, tuple[float, float]] | None = None
    for i in range(-steps, steps + 1):
        for j in range(-steps, steps + 1):
            dx, dy = i * res, j * res
            kept = float(np.mean(_lookup(ours, fx + dx, fy + dy) == FREE))
            walls = float(np.mean(_lookup(ours, wx + dx, wy + dy) == FREE)) if wx.size else 0.0
            if best is None or (kept, -walls) > (best[0], -best[1]):
                best = (kept, walls, (dx, dy))
    assert best is not None
    dx, dy = best[2]
    missed = float(np.mean(_lookup(ours, wx + dx, wy + dy, lonely) == 1)) if wx.size else 0.0
    return MapAgreement(best[0], best[1], missed, best[2], int(rows_f.size), int(rows_o.size))
