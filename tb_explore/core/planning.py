"""Grid path planning: distance transform, costmap, wavefront, A*, smoothing.

All grids are indexed ``[row, col]`` (row = y index); distances are in cells unless a
name says otherwise. Costs are per cell entered (>= 1, ``inf`` = blocked); a move costs
its length (1 or sqrt 2) times the cost of the cell it enters.
"""

from __future__ import annotations

import math
from itertools import pairwise

import numpy as np

from tb_explore.core._astar_kernel import astar_search
from tb_explore.core._frontier_kernel import frontier_groups
from tb_explore.core._grid_kernels import (
    any_within,
    flood_behind,
    grid_dijkstra,
    label_rowmajor,
    probe_moves,
    run_clearances,
    segment_clear,
    squared_distances,
)

SQRT2 = math.sqrt(2.0)
Cell = tuple[int, int]


# --------------------------------------------------------------------------- distances
def grow4(mask: np.ndarray) -> np.ndarray:
    """A bool mask grown by one cell in the four axis directions (4-connected dilation)."""
    out = mask.copy()
    out[1:] |= mask[:-1]
    out[:-1] |= mask[1:]
    out[:, 1:] |= mask[:, :-1]
    out[:, :-1] |= mask[:, 1:]
    return out


def distance_transform(obstacles: np.ndarray, max_dist: float | None = None) -> np.ndarray:
    """Euclidean distance [cells] from each cell centre to the nearest obstacle cell centre.

    Exact up to ``max_dist`` (values beyond are reported as ``max_dist``); with
    ``max_dist=None`` exact everywhere (slower: the cost grows with the map width).
    Obstacle cells get 0; a map without obstacles gives ``max_dist`` (or inf).
    """
    obs = np.asarray(obstacles, bool)
    h, w = obs.shape
    cap = float(max_dist) if max_dist is not None else math.inf
    if not obs.any():
        return np.full(obs.shape, cap, np.float64)
    reach = w - 1 if max_dist is None else min(int(math.ceil(cap)), w - 1)
    d2 = squared_distances(np.ascontiguousarray(obs), reach)
    d = np.sqrt(d2)
    if max_dist is not None:
        np.minimum(d, cap, out=d)
    return d


# --------------------------------------------------------------------------- costmap
def costmap(
    occupied: np.ndarray,
    unknown: np.ndarray | None = None,
    *,
    robot_radius_cells: float,
    margin_cells: float,
    falloff_cells: float = 4.0,
    inscribed_cost: float = 20.0,
    max_penalty: float = 3.0,
    unknown_cost: float | None = 2.0,
) -> np.ndarray:
    """Per-cell traversal cost (>= 1, inf = blocked) from obstacle distances.

    - closer than ``robot_radius_cells`` to an occupied cell: inf (the base would touch);
    - within ``robot_radius_cells + margin_cells``: ``inscribed_cost`` (allowed, avoided);
    - beyond, a penalty falling linearly from ``max_penalty`` to 0 over ``falloff_cells``
      (keeps paths off the walls);
    - unknown cells add ``unknown_cost`` (None blocks them).
    """
    occ = np.asarray(occupied, bool)
    r_in = float(robot_radius_cells) + float(margin_cells)
    reach = r_in + float(falloff_cells) + 1.0
    dist = distance_transform(occ, max_dist=reach)
    cost = np.ones(occ.shape, np.float64)
    if falloff_cells > 0:
        frac = np.clip((r_in + falloff_cells - dist) / falloff_cells, 0.0, 1.0)
        cost += max_penalty * frac
    cost[dist < r_in] = inscribed_cost
    cost[dist < robot_radius_cells] = np.inf
    if unknown is not None:
        unk = np.asarray(unknown, bool)
        if unknown_cost is None:
            cost[unk] = np.inf
        else:
            cost[unk & np.isfinite(cost)] += unknown_cost
    return cost


# --------------------------------------------------------------------------- wavefront
def wavefront_distance(
    passable: np.ndarray,
    start: Cell | list[Cell] | np.ndarray,
    corner_cutting: bool = False,
) -> np.ndarray:
    """8-connected shortest path length [cells] from ``start`` over ``passable`` cells.

    Moves cost 1 (straight) or sqrt 2 (diagonal). A diagonal move needs both orthogonal
    neighbours passable, as in :func:`astar` (``corner_cutting=True``: it may pass
    between two blocked cells, like a plain wavefront). Unreachable or impassable cells
    are inf. ``start`` is one (row, col) or a list/array of them (sources at distance 0);
    impassable starts are ignored. Exact: a compiled Dijkstra search with a bucket queue
    (:func:`~tb_explore.core._grid_kernels.grid_dijkstra`) whose work grows with the
    cells reached.
    """
    pas = np.asarray(passable, bool)
    h, w = pas.shape
    dist = np.full((h, w), np.inf)
    starts = np.asarray(start, dtype=np.int64).reshape(-1, 2)
    inside = (starts[:, 0] >= 0) & (starts[:, 0] < h) & (starts[:, 1] >= 0) & (starts[:, 1] < w)
    starts = starts[inside]
    if starts.size == 0:
        return dist
    starts = starts[pas[starts[:, 0], starts[:, 1]]]
    if starts.size == 0:
        return dist
    # Work on the bounding box of the passable cells (everything else stays inf), with a
    # blocked border so that no move leaves it.
    rows = np.flatnonzero(pas.any(axis=1))
    cols = np.flatnonzero(pas.any(axis=0))
    r0, r1, c0, c1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
    padded = np.zeros((r1 - r0 + 2, c1 - c0 + 2), bool)
    padded[1:-1, 1:-1] = pas[r0:r1, c0:c1]
    wp = padded.shape[1]
    flat_starts = np.unique((starts[:, 0] - r0 + 1) * wp + (starts[:, 1] - c0 + 1))
    d = grid_dijkstra(padded.ravel(), wp, flat_starts, bool(corner_cutting))
    dist[r0:r1, c0:c1] = d.reshape(padded.shape)[1:-1, 1:-1]
    return dist


# --------------------------------------------------------------------------- A*
def astar(
    cost: np.ndarray,
    start: Cell,
    goal: Cell,
    *,
    unknown: np.ndarray | None = None,
    allow_unknown: bool = True,
    max_expansions: int = 200_000,
) -> list[Cell] | None:
    """Cheapest 8-connected path from start to goal on ``cost`` (inf = blocked).

    Octile heuristic (admissible because every cost is >= 1). Diagonal moves need both
    orthogonal neighbours passable (no squeezing between two blocked cells). The start
    cell is always allowed; with ``allow_unknown=False`` the ``unknown`` cells are
    blocked. Returns the cells from start to goal inclusive, or None.
    """
    grid = AStarGrid(cost, unknown=unknown, allow_unknown=allow_unknown)
    return grid.path(start, goal, max_expansions=max_expansions)


class AStarGrid:
    """One costmap prepared for many :func:`astar` queries (same results, less setup).

    The padded cost array is built once; each query runs the compiled search of
    :mod:`tb_explore.core._astar_kernel` (about 5x the pure-Python speed, same paths).
    """

    def __init__(
        self,
        cost: np.ndarray,
        *,
        unknown: np.ndarray | None = None,
        allow_unknown: bool = True,
    ) -> None:
        c = np.asarray(cost, np.float64)
        h, w = c.shape
        self.shape = (h, w)
        self._wp = w + 2
        padded = np.full((h + 2, self._wp), np.inf)
        padded[1:-1, 1:-1] = c
        if unknown is not None and not allow_unknown:
            padded[1:-1, 1:-1][np.asarray(unknown, bool)] = np.inf
        self._cl = padded.ravel()

    def path(self, start: Cell, goal: Cell, max_expansions: int = 200_000) -> list[Cell] | None:
        """The cells from start to goal inclusive, or None (see :func:`astar`)."""
        h, w = self.shape
        sr, sc = int(start[0]), int(start[1])
        gr, gc = int(goal[0]), int(goal[1])
        if not (0 <= sr < h and 0 <= sc < w and 0 <= gr < h and 0 <= gc < w):
            return None
        wp = self._wp
        cl = self._cl
        s = (sr + 1) * wp + sc + 1
        g = (gr + 1) * wp + gc + 1
        if not math.isfinite(cl[g]):
            return None
        if s == g:
            return [(sr, sc)]
        start_cost = cl[s]
        if not math.isfinite(start_cost):
            cl[s] = 1.0  # the start is always allowed (restored below)
        try:
            flat = astar_search(cl, wp, s, g, max_expansions)
        finally:
            cl[s] = start_cost
        if flat.size == 0:
            return None
        rows, cols = np.divmod(flat, wp)
        return list(zip((rows - 1).tolist(), (cols - 1).tolist(), strict=True))


def path_cost(cost: np.ndarray, path: list[Cell]) -> float:
    """The A* cost of a path (move length times entered cell cost)."""
    total = 0.0
    for (r0, c0), (r1, c1) in pairwise(path):
        step = SQRT2 if (r0 != r1 and c0 != c1) else 1.0
        total += step * float(cost[r1, c1])
    return total


def path_length(path: list[Cell]) -> float:
    """Geometric length [cells] of a cell path."""
    if len(path) < 2:
        return 0.0
    a = np.asarray(path, np.float64)
    return float(np.hypot(*np.diff(a, axis=0).T).sum())


# --------------------------------------------------------------------------- smoothing
def line_of_sight(cost: np.ndarray, a: Cell, b: Cell, max_cost: float) -> bool:
    """True if every cell the segment a-b crosses has a cost <= max_cost (and is inside).

    The segment runs between the cell centres, sampled three times per cell of its
    longer axis (see :func:`tb_explore.core._grid_kernels.segment_clear`).
    """
    return bool(segment_clear(cost, int(a[0]), int(a[1]), int(b[0]), int(b[1]), float(max_cost)))


def smooth_path(
    cost: np.ndarray, path: list[Cell], slack: float = 1e-9, horizon: int | None = None
) -> list[Cell]:
    """Shortcut a cell path by line of sight: keep a waypoint only where needed.

    A shortcut from waypoint i to cell j is taken if the straight segment crosses no
    cell costlier than the costliest cell of the original path between them (so the
    shortcut never cuts closer to obstacles or deeper into unknown than the path did).
    The farthest j is searched by doubling then bisection (a few checks per waypoint).
    With ``horizon`` only the first ``horizon`` cells are smoothed, the rest is kept.
    """
    if len(path) <= 2:
        return list(path)
    cst = np.asarray(cost)
    n = len(path) if horizon is None else min(len(path), max(int(horizon), 2))
    pc = np.array([cst[r, c] for r, c in path[:n]])
    out = [path[0]]
    i = 0

    def ok(i: int, j: int) -> bool:
        return line_of_sight(cst, path[i], path[j], float(pc[i : j + 1].max()) + slack)

    while i < n - 1:
        good = i + 1  # a neighbour is always reachable along the path
        step = 2
        bad = None
        while good + 1 < n:
            j = min(i + step, n - 1)
            if ok(i, j):
                good = j
                if j == n - 1:
                    break
                step *= 2
            else:
                bad = j
                break
        if bad is not None:
            lo, hi = good, bad
            while hi - lo > 1:
                mid = (lo + hi) // 2
                if ok(i, mid):
                    lo = mid
                else:
                    hi = mid
            good = lo
        out.append(path[good])
        i = good
    out.extend(path[n:])
    return out


def load_compiled_kernels() -> None:
    """Load (or, the first time after install, compile) every numba kernel now.

    Otherwise that cost (about 0.5 s from numba's cache, seconds when it compiles) falls
    on the first replan of a run. Called when a strategy that plans is created.
    """
    tiny = np.zeros((3, 3), bool)
    tiny[1, 1] = True
    frontier_groups(~tiny, tiny, wavefront_distance(~tiny, (0, 0)), 1, 1)
    cost = costmap(tiny, tiny, robot_radius_cells=0.5, margin_cells=0.5)
    AStarGrid(cost).path((0, 0), (2, 2))
    line_of_sight(cost, (0, 0), (2, 2), 10.0)
    label_rowmajor(tiny, True)
    pts = np.zeros((1, 2))
    run_clearances(tiny, pts, 1.0, 32)
    probe_moves(tiny, pts, np.zeros(1, np.int64), pts, np.zeros(1), 1, np.zeros(1), True)
    any_within(tiny.astype(np.int8), 1, pts, 0.0, 0.0, 1.0, 1, 1.0)
    flood_behind(tiny, tiny, tiny, tiny, np.ones((1, 2), np.int64), 0, 3, 0, 3, 1)
