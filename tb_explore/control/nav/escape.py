"""The escape from a lethal cell: a robot standing closer to an obstacle than the cost rule
allows (pushed there, or backing off a bump) may still plan its way out."""

from __future__ import annotations

import numpy as np

from tb_explore.control.nav.view import Cell
from tb_explore.core.planning import distance_transform


def open_escape(
    cost: np.ndarray, obstacles: np.ndarray, robot: Cell, reach: int, escape_cost: float
) -> None:
    """Give ``escape_cost`` to the lethal non-obstacle cells of ``cost`` (in place) within
    ``reach`` cells (a square) of the ``robot`` cell that lie no closer to an obstacle cell
    than the robot's own cell: the way out leads away from the obstacles or along them,
    never further in (so a plan from a bump does not run back into what was hit)."""
    h, w = cost.shape
    r, c = robot
    a0, a1 = max(r - reach, 0), min(r + reach + 1, h)
    b0, b1 = max(c - reach, 0), min(c + reach + 1, w)
    # distances measured on a window one reach wider, so obstacles beyond the edge count
    e0, e1 = max(a0 - reach, 0), min(a1 + reach, h)
    f0, f1 = max(b0 - reach, 0), min(b1 + reach, w)
    near = distance_transform(obstacles[e0:e1, f0:f1], max_dist=3.0 * reach)  # [cells]
    away = near[a0 - e0 : a1 - e0, b0 - f0 : b1 - f0] >= near[r - e0, c - f0]
    sub = cost[a0:a1, b0:b1]
    sub[np.isinf(sub) & ~obstacles[a0:a1, b0:b1] & away] = escape_cost
