"""The global planner: A* on a costmap view, shortcut smoothing, a dense world path.

Cells are the view's local ``(row, col)``; world points are ``(x, y)`` [m] in the map frame
(REP-103: x forward at start, y left).
"""

from __future__ import annotations

import math

import numpy as np

from tb_explore.control.nav.costmap import Cell, CostmapView
from tb_explore.core.frontier import nearest_passable
from tb_explore.core.planning import path_length, smooth_path

SMOOTH_HORIZON = 80  # [cells] of a plan smoothed by line of sight (the rest is kept)


def plan_cells(view: CostmapView, start: Cell, goal: Cell) -> list[Cell] | None:
    """The cheapest 8-connected cell path from ``start`` to ``goal`` on the view's cost
    (start and goal included), or None when there is none. Every cell may be expanded, so
    None proves there is no path."""
    return view.astar().path(start, goal, max_expansions=view.cost.size)


def dense_path(view: CostmapView, cells: list[tuple[int, int]]) -> np.ndarray:
    """A cell path as world points (N, 2) [m]: smoothed by line of sight over its first
    ``SMOOTH_HORIZON`` cells, then sampled about every half cell."""
    res = view.resolution
    sm = smooth_path(view.cost, cells, horizon=SMOOTH_HORIZON)
    way = np.array([view.to_world(r, c) for r, c in sm], np.float64)
    if len(way) < 2:
        return way
    out = [way[:1]]
    for a, b in zip(way[:-1], way[1:], strict=True):
        n = max(int(math.ceil(math.hypot(*(b - a)) / (0.5 * res))), 1)
        t = np.arange(1, n + 1)[:, None] / n
        out.append(a + t * (b - a))
    return np.concatenate(out)


def cells_length(view: CostmapView, cells: list[tuple[int, int]]) -> float:
    """Length [m] of a cell path."""
    return path_length(cells) * view.resolution


def goal_cell(view: CostmapView, x: float, y: float, tolerance: float) -> Cell | None:
    """The view cell to plan to for world goal x, y [m]: its own cell if not lethal, else
    the nearest non-lethal cell within ``tolerance`` [m]; None if the point lies outside
    the view or no such cell exists."""
    cell = view.to_cell(x, y)
    if not view.contains(cell):
        return None
    if math.isfinite(view.cost[cell]):
        return cell
    radius = int(math.floor(tolerance / view.resolution))
    return nearest_passable(np.isfinite(view.cost), cell, radius)


def plan_to(view: CostmapView, x: float, y: float, tolerance: float) -> tuple[np.ndarray, str]:
    """Plan from the view's robot cell to world point x, y [m]: (dense path (N, 2) [m],
    ""), or (an empty (0, 2) array, the reason there is no plan)."""
    empty = np.zeros((0, 2))
    goal = goal_cell(view, x, y, tolerance)
    if goal is None:
        if not view.contains(view.to_cell(x, y)):
            return empty, "goal outside the map"
        return empty, "goal inside an obstacle"
    cells = plan_cells(view, view.robot, goal)
    if cells is None:
        return empty, "no path"
    path = dense_path(view, cells)
    if len(path) < 2:  # already at the goal cell: a path of the goal point alone
        path = np.array([[x, y]], np.float64)
    return path, ""
