"""Whether grid cells of a value lie near world points (a path's look-ahead check).

Grids are indexed ``[row, col]``; cell ``(r, c)`` covers world x in
``[ox + c res, ox + (c + 1) res)`` and y in ``[oy + r res, oy + (r + 1) res)`` [m].
"""

from __future__ import annotations

import math

import numpy as np

from tb_explore.core._grid_kernels import any_within


def value_near_points(
    data: np.ndarray,
    threshold: int,
    points: np.ndarray,
    origin: tuple[float, float],
    resolution: float,
    radius: float,
) -> bool:
    """True if a cell of ``data`` with value >= ``threshold`` has its centre closer than
    ``radius`` [m] to the centre of the cell holding one of the world points (N, 2) [m]
    (cell-centre distances, in whole cells)."""
    pts = np.ascontiguousarray(points, np.float64).reshape(-1, 2)
    rad = float(radius) / float(resolution)
    ox, oy = float(origin[0]), float(origin[1])
    k = int(math.ceil(rad))
    # only points whose cell lies within k cells of the grid can be near one of its cells;
    # the others (and NaN) never reach the kernel, whose integer cell indices they overflow
    h, w = np.shape(data)
    with np.errstate(invalid="ignore", over="ignore"):
        rows = np.floor((pts[:, 1] - oy) / float(resolution))
        cols = np.floor((pts[:, 0] - ox) / float(resolution))
    near = (rows >= -k - 1) & (rows <= h + k) & (cols >= -k - 1) & (cols <= w + k)
    if not near.all():
        pts = np.ascontiguousarray(pts[near])
    return bool(
        any_within(np.asarray(data), int(threshold), pts, ox, oy, float(resolution), k, rad * rad)
    )
