"""The robot's true footprint on an occupancy grid: where a round base fits, and the
centre line through a narrow passage.

The mapper marks an obstacle cell when the cell's centre lies behind the obstacle's face,
so a face lies within about half a cell in front of its occupied cells' centres. A round
base of radius ``robot_radius`` at a point ``p`` therefore keeps off every face when ``p``
lies at least ``face_reach = robot_radius + resolution / 2`` from every occupied cell
centre. That is the only lethal rule here: no padding, no margin.

A 5 cm grid cannot put the robot's centre on the centre line of a 0.40 m door (the line
usually runs along cell edges), so passability is judged at half-cell spacing: a cell is
passable when its centre, the mid-point of one of its edges or one of its corners keeps
``face_reach``. A planner may route through such a cell; :func:`refine_path` then moves
the path's points in narrow places onto the mid-points between the faces on either side
(the points keeping the most clearance, found by probing perpendicular to the path) and
:func:`find_passages` groups them into passages a follower drives straight and slowly.

Points are in continuous cell coordinates ``(row, col)``: cell ``(r, c)`` has its centre
at ``(r, c)``. Grids are indexed ``[row, col]``; distances are in cells unless a name
says [m].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tb_explore.core.planning import costmap, distance_transform

__all__ = [
    "Passage",
    "RefinedPath",
    "face_reach",
    "find_passages",
    "footprint_costmap",
    "half_cell_clearance",
    "passable_cells",
    "point_clearance",
    "refine_path",
    "straighten_passages",
]


def face_reach(robot_radius: float, resolution: float) -> float:
    """Distance [m] from an occupied cell's centre within which the base may touch the
    obstacle's face: the robot radius plus half a cell (where the face may lie)."""
    return float(robot_radius) + 0.5 * float(resolution)


def half_cell_clearance(obstacles: np.ndarray, max_cells: float) -> np.ndarray:
    """Distance [cells] from every half-cell point to the nearest obstacle cell centre.

    Returns an array of shape (2H + 1, 2W + 1): entry ``(i, j)`` is the point
    ``(i / 2 - 0.5, j / 2 - 0.5)`` in cell coordinates (odd indices are cell centres, even
    ones cell edges and corners). Exact up to ``max_cells``, capped there.
    """
    obs = np.asarray(obstacles, bool)
    h, w = obs.shape
    fine = np.zeros((2 * h + 1, 2 * w + 1), bool)
    fine[1::2, 1::2] = obs
    return 0.5 * distance_transform(fine, max_dist=2.0 * float(max_cells))


def passable_cells(
    obstacles: np.ndarray, resolution: float, robot_radius: float, clearance: float = 0.0
) -> np.ndarray:
    """Bool grid: True where some point of the cell (its centre, an edge's mid-point or a
    corner) keeps the base ``clearance`` [m] off every obstacle face (see the module
    docstring). Obstacle cells are never passable."""
    obs = np.asarray(obstacles, bool)
    need = (face_reach(robot_radius, resolution) + float(clearance)) / float(resolution)
    fine = half_cell_clearance(obs, need + 1.0)
    h, w = obs.shape
    best = np.zeros((h, w))
    for di in range(3):
        for dj in range(3):
            np.maximum(best, fine[di : di + 2 * h : 2, dj : dj + 2 * w : 2], out=best)
    return (best >= need - 1e-9) & ~obs


def footprint_costmap(
    obstacles: np.ndarray,
    unknown: np.ndarray | None = None,
    *,
    resolution: float,
    robot_radius: float,
    margin: float,
    falloff: float,
    inscribed_cost: float = 20.0,
    max_penalty: float = 3.0,
    unknown_cost: float | None = 2.0,
) -> np.ndarray:
    """Per-cell traversal cost (>= 1, inf = blocked) with the robot's true footprint.

    - inf where no point of the cell keeps the base off the faces (:func:`passable_cells`);
    - ``inscribed_cost`` where the cell's centre lies within ``face_reach + margin`` [m] of
      an obstacle cell centre: allowed (narrow passages), avoided where there is room;
    - beyond, a penalty falling linearly from ``max_penalty`` to 0 over ``falloff`` [m], so
      paths keep to the middle of corridors up to twice that wide;
    - unknown cells add ``unknown_cost`` (None blocks them).
    """
    res = float(resolution)
    inner = face_reach(robot_radius, res) + float(margin)  # [m]
    cost = costmap(
        obstacles,
        unknown,
        robot_radius_cells=0.0,
        margin_cells=inner / res,
        falloff_cells=float(falloff) / res,
        inscribed_cost=inscribed_cost,
        max_penalty=max_penalty,
        unknown_cost=unknown_cost,
    )
    cost[~passable_cells(obstacles, res, robot_radius)] = np.inf
    return cost


def point_clearance(obstacles: np.ndarray, points: np.ndarray, max_cells: float) -> np.ndarray:
    """Exact distance [cells] from each point (N, 2) (row, col) to the nearest obstacle
    cell centre, looking ``max_cells`` around it (farther obstacles: ``max_cells``)."""
    obs = np.asarray(obstacles, bool)
    pts = np.asarray(points, np.float64).reshape(-1, 2)
    out = np.full(len(pts), float(max_cells))
    if len(pts) == 0:
        return out
    h, w = obs.shape
    k = int(math.ceil(max_cells)) + 1
    for i, (pr, pc) in enumerate(pts):
        r, c = int(round(pr)), int(round(pc))
        r0, r1, c0, c1 = max(r - k, 0), min(r + k + 1, h), max(c - k, 0), min(c + k + 1, w)
        if r0 >= r1 or c0 >= c1:
            continue
        rr, cc = np.nonzero(obs[r0:r1, c0:c1])
        if rr.size:
            d = float(np.hypot(rr + r0 - pr, cc + c0 - pc).min())
            out[i] = min(d, float(max_cells))
    return out


@dataclass(frozen=True)
class RefinedPath:
    """A cell path moved off the faces where it runs narrow."""

    points: np.ndarray  # (N, 2) float (row, col)
    gap: np.ndarray  # (N,) [m] from the base's edge to the nearest face (may be < 0)
    narrow: np.ndarray  # (N,) bool: gap below the costmap's margin (a narrow place)

    @property
    def feasible(self) -> bool:
        """True when every point keeps the base off the faces."""
        return bool((self.gap >= -1e-9).all())


def _clearances_around(
    obs: np.ndarray, point: np.ndarray, offsets: np.ndarray, k: int
) -> np.ndarray:
    """Distances [cells] from ``point + offsets`` (M, 2) to the nearest obstacle centre
    within ``k`` cells of ``point`` (``k`` where there is none)."""
    h, w = obs.shape
    r, c = int(round(point[0])), int(round(point[1]))
    r0, r1, c0, c1 = max(r - k, 0), min(r + k + 1, h), max(c - k, 0), min(c + k + 1, w)
    cand = point[None, :] + offsets
    if r0 >= r1 or c0 >= c1:
        return np.full(len(cand), float(k))
    rr, cc = np.nonzero(obs[r0:r1, c0:c1])
    if rr.size == 0:
        return np.full(len(cand), float(k))
    d = np.hypot(cand[:, :1] - (rr + r0)[None, :], cand[:, 1:] - (cc + c0)[None, :])
    return np.minimum(d.min(axis=1), float(k))


def refine_path(
    obstacles: np.ndarray,
    path: list[tuple[int, int]] | np.ndarray,
    *,
    resolution: float,
    robot_radius: float,
    margin: float,
    probe_cells: float = 1.0,
    probe_steps: int = 20,
) -> RefinedPath:
    """Move each narrow point of a cell path to the mid-point between the faces beside it.

    A point is narrow when its base would keep less than ``margin`` [m] to a face. It is
    moved along the path's normal by up to ``probe_cells`` either way (sampled in
    ``2 * probe_steps`` steps) to where the clearance is largest: between two faces that
    is the mid-point, beside one face the point farthest from it. The first point (the
    robot) stays. Gaps are measured from the base's edge to the nearest face [m].
    """
    obs = np.asarray(obstacles, bool)
    res = float(resolution)
    reach = face_reach(robot_radius, res) / res  # [cells]
    look = reach + float(margin) / res + float(probe_cells) + 1.0
    pts = np.asarray(path, np.float64).reshape(-1, 2).copy()
    n = len(pts)
    if n == 0:
        return RefinedPath(pts, np.zeros(0), np.zeros(0, bool))
    clear = point_clearance(obs, pts, look)
    gap = (clear - reach) * res
    k = int(math.ceil(look))
    s = np.linspace(-probe_cells, probe_cells, 2 * probe_steps + 1)
    order = np.argsort(np.abs(s), kind="stable")  # ties go to the smallest move
    s = s[order]
    for i in range(1, n):
        if gap[i] >= margin:
            continue
        a, b = pts[max(i - 1, 0)], pts[min(i + 1, n - 1)]
        t = b - a
        norm = math.hypot(t[0], t[1])
        if norm < 1e-9:
            continue
        normal = np.array([-t[1], t[0]]) / norm
        d = _clearances_around(obs, pts[i], s[:, None] * normal[None, :], k)
        j = int(np.argmax(d))  # first maximum: the smallest move among equals
        if d[j] > clear[i] + 1e-9:
            pts[i] = pts[i] + s[j] * normal
            clear[i] = d[j]
    gap = (clear - reach) * res
    return RefinedPath(pts, gap, gap < float(margin))


@dataclass(frozen=True)
class Passage:
    """A run of narrow points on a refined path."""

    first: int  # index of the first narrow point
    last: int  # index of the last narrow point (inclusive)
    start: np.ndarray  # (2,) (row, col) where the axis enters
    end: np.ndarray  # (2,) (row, col) where it leaves
    min_gap: float  # [m] the smallest gap from the base's edge to a face along it
    straight: bool  # its points lie within the tolerance of the line start-end


def _fit_line(seg: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """The least-squares line through points (M, 2): the first and last points' projections
    on it, and the largest distance [cells] of a point from it."""
    mean = seg.mean(axis=0)
    rel = seg - mean
    if len(seg) < 2 or float(np.abs(rel).max()) < 1e-12:
        return seg[0].copy(), seg[-1].copy(), 0.0
    _, _, vt = np.linalg.svd(rel, full_matrices=False)
    u = vt[0]
    if float((seg[-1] - seg[0]) @ u) < 0.0:
        u = -u
    t = rel @ u
    dev = float(np.abs(rel @ np.array([-u[1], u[0]])).max())
    return mean + t[0] * u, mean + t[-1] * u, dev


def find_passages(refined: RefinedPath, tolerance: float) -> list[Passage]:
    """The runs of consecutive narrow points; straight when every point lies within
    ``tolerance`` [cells] of the least-squares line through them (the passage's axis, from
    ``start`` to ``end``: the first and last points' projections on it)."""
    out: list[Passage] = []
    narrow = np.asarray(refined.narrow, bool)
    n = len(narrow)
    i = 0
    while i < n:
        if not narrow[i]:
            i += 1
            continue
        j = i
        while j + 1 < n and narrow[j + 1]:
            j += 1
        seg = refined.points[i : j + 1]
        a, b, dev = _fit_line(seg)
        gap = float(refined.gap[i : j + 1].min())
        out.append(Passage(i, j, a, b, gap, dev <= tolerance))
        i = j + 1
    return out


def _clear_run(
    obstacles: np.ndarray,
    origin: np.ndarray,
    direction: np.ndarray,
    length: float,
    step: float,
    reach: float,
) -> float:
    """How far [cells] (at most ``length``, in ``step``s) a line from ``origin`` along the
    unit ``direction`` keeps ``reach`` [cells] from every obstacle cell centre."""
    ts = np.arange(step, length + 1e-9, step)
    if ts.size == 0:
        return 0.0
    c = point_clearance(obstacles, origin[None, :] + ts[:, None] * direction, reach + 1.0)
    bad = np.flatnonzero(c < reach - 1e-9)
    if bad.size == 0:
        return float(length)
    return float(ts[bad[0] - 1]) if bad[0] > 0 else 0.0


def straighten_passages(
    obstacles: np.ndarray,
    refined: RefinedPath,
    passages: list[Passage],
    *,
    resolution: float,
    robot_radius: float,
    approach: float,
    step: float = 0.5,
) -> tuple[np.ndarray, np.ndarray, list[tuple[int, int]]]:
    """Dense points (row, col) along the refined path with each straight passage's
    stretch replaced by its axis, extended by up to ``approach`` [m] on both sides where
    the base keeps off the faces, so a follower lines up before entering and drives out
    straight. Returns (points, per-point passage id or -1, index spans [first, last] of
    the passages' axis stretches in the returned points). ``step`` [cells] is the spacing
    of the axis points."""
    res = float(resolution)
    reach = face_reach(robot_radius, res) / res
    pts = refined.points
    pieces: list[np.ndarray] = []
    labels: list[np.ndarray] = []
    spans: list[tuple[int, int]] = []
    cursor = 0
    count = 0
    for k, p in enumerate(passages):
        if not p.straight:
            continue
        axis = p.end - p.start
        length = math.hypot(axis[0], axis[1])
        if length < 1e-9:
            continue
        u = axis / length
        ext = float(approach) / res

        back = _clear_run(obstacles, p.start, -u, ext, step, reach)
        ahead = _clear_run(obstacles, p.end, u, ext, step, reach)
        # path points replaced: those whose projection on the axis falls in the extension
        proj = (pts - p.start) @ u
        lat = np.abs((pts - p.start) @ np.array([-u[1], u[0]]))
        lo = p.first
        while lo - 1 >= cursor and proj[lo - 1] >= -back and lat[lo - 1] <= ext:
            lo -= 1
        hi = p.last
        while hi + 1 < len(pts) and proj[hi + 1] <= length + ahead and lat[hi + 1] <= ext:
            hi += 1
        t0 = max(-back, float(proj[lo])) if lo < p.first else 0.0
        t1 = min(length + ahead, float(proj[hi])) if hi > p.last else length
        if cursor < lo:
            pieces.append(pts[cursor:lo])
            labels.append(np.full(lo - cursor, -1))
            count += lo - cursor
        ts = np.arange(t0, t1, step)
        ts = np.append(ts, t1)
        line = p.start[None, :] + ts[:, None] * u
        pieces.append(line)
        labels.append(np.full(len(line), k))
        spans.append((count, count + len(line) - 1))
        count += len(line)
        cursor = hi + 1
    if cursor < len(pts):
        pieces.append(pts[cursor:])
        labels.append(np.full(len(pts) - cursor, -1))
    if not pieces:
        return pts.copy(), np.full(len(pts), -1), []
    return np.concatenate(pieces), np.concatenate(labels).astype(np.int64), spans
