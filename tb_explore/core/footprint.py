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

from tb_explore.core._grid_kernels import (
    probe_moves,
    run_clearances,
    squared_distances,
)
from tb_explore.core.planning import costmap, distance_transform

CLEARANCE_RUN = 32  # points measured against one window of obstacle cells

__all__ = [
    "Passage",
    "RefinedPath",
    "face_reach",
    "find_passages",
    "footprint_costmap",
    "footprint_reach",
    "half_cell_clearance",
    "passable_cells",
    "point_clearance",
    "refine_path",
    "straighten_passages",
    "true_runs",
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
    h, w = obs.shape
    need = (face_reach(robot_radius, resolution) + float(clearance)) / float(resolution)
    fine = np.zeros((2 * h + 1, 2 * w + 1), bool)
    fine[1::2, 1::2] = obs
    if not obs.any():
        return np.ones((h, w), bool)
    reach = min(int(math.ceil(2.0 * need)) + 1, fine.shape[1] - 1)  # [half cells]
    clear = squared_distances(np.ascontiguousarray(fine), reach) >= (2.0 * need) ** 2 - 1e-9
    out = np.zeros((h, w), bool)
    for di in range(3):
        for dj in range(3):
            out |= clear[di : di + 2 * h : 2, dj : dj + 2 * w : 2]
    return out & ~obs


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


def footprint_reach(resolution: float, robot_radius: float, margin: float, falloff: float) -> int:
    """How far [cells] the obstacle cells that decide :func:`footprint_costmap`'s cost of a
    cell (without unknown cells) lie from it, at most, in rows and in columns: the cost
    at a cell is a function of the obstacles within this many cells of it alone."""
    res = float(resolution)
    reach = face_reach(robot_radius, res) / res  # [cells] passability: points <= 1/2 cell off
    graded = (face_reach(robot_radius, res) + float(margin) + float(falloff)) / res + 1.0
    return int(math.ceil(max(reach + 0.5, graded))) + 1


def point_clearance(obstacles: np.ndarray, points: np.ndarray, max_cells: float) -> np.ndarray:
    """Exact distance [cells] from each point (N, 2) (row, col) to the nearest obstacle
    cell centre, looking ``max_cells`` around it (farther obstacles: ``max_cells``).

    Points are taken in runs of consecutive ones (a path's points lie close together),
    each run against the obstacle cells around its own bounding box."""
    obs = np.ascontiguousarray(obstacles, bool)
    pts = np.ascontiguousarray(points, np.float64).reshape(-1, 2)
    return run_clearances(obs, pts, float(max_cells), CLEARANCE_RUN)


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
    moved along the normal of the given path (not of its moved neighbours, so the points
    keep their order) by up to ``probe_cells`` either way (sampled in ``2 * probe_steps``
    steps) to where the clearance is largest: between two faces that is the mid-point,
    beside one face the point farthest from it. The first point (the robot) stays. Gaps
    are measured from the base's edge to the nearest face [m].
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
    given = pts.copy()  # normals come from the path as given, not from moved neighbours
    rows: list[int] = []
    normals: list[tuple[float, float]] = []
    for i in np.flatnonzero(gap < margin).tolist():
        if i == 0:
            continue
        t = given[min(i + 1, n - 1)] - given[max(i - 1, 0)]
        norm = math.hypot(t[0], t[1])
        if norm < 1e-9:
            continue
        rows.append(i)
        normals.append((float(-t[1] / norm), float(t[0] / norm)))
    if rows:
        probe_moves(obs, pts, np.array(rows, np.int64), np.array(normals), s, k, clear, True)
    gap = (clear - reach) * res
    return RefinedPath(pts, gap, gap < float(margin))


def true_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """The runs of consecutive True entries of a 1-D bool array: (first, last) indices,
    inclusive, in order."""
    m = np.asarray(mask, bool).astype(np.int8)
    edges = np.diff(np.concatenate([[0], m, [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    return [(int(a), int(b)) for a, b in zip(starts, ends, strict=True)]


@dataclass(frozen=True)
class Passage:
    """A run of narrow points on a refined path."""

    first: int  # index of the first narrow point
    last: int  # index of the last narrow point (inclusive)
    start: np.ndarray  # (2,) (row, col) where the axis enters
    end: np.ndarray  # (2,) (row, col) where it leaves
    min_gap: float  # [m] the smallest gap from the base's edge to a face along it
    straight: bool  # its points lie within the tolerance of the line start-end


def _fit_line(
    seg: np.ndarray, heading: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, float]:
    """The least-squares line through points (M, 2), directed along ``heading`` (the
    direction of travel; default: from the first point to the last): the smallest and the
    largest of the points' projections on it, and the largest distance [cells] of a point
    from it."""
    mean = seg.mean(axis=0)
    rel = seg - mean
    if len(seg) < 2 or float(np.abs(rel).max()) < 1e-12:
        return seg[0].copy(), seg[-1].copy(), 0.0
    _, _, vt = np.linalg.svd(rel, full_matrices=False)
    u = vt[0]
    ref = seg[-1] - seg[0] if heading is None else heading
    if float(ref @ u) < 0.0:
        u = -u
    t = rel @ u
    dev = float(np.abs(rel @ np.array([-u[1], u[0]])).max())
    return mean + t.min() * u, mean + t.max() * u, dev


def _center_line(
    obstacles: np.ndarray,
    seg: np.ndarray,
    probe_cells: float,
    heading: np.ndarray | None = None,
    rounds: int = 3,
) -> tuple[np.ndarray, np.ndarray, float]:
    """The passage axis through a run of points (M, 2): fit a line, move every point along
    the line's normal (up to ``probe_cells`` either way) to where the clearance is largest
    (the mid-point between the faces on either side), refit; ``rounds`` times. Returns
    what :func:`_fit_line` returns for the moved points (directed along ``heading``)."""
    pts = np.ascontiguousarray(seg, np.float64).copy()
    obstacles = np.ascontiguousarray(obstacles, bool)
    no_clear = np.zeros(len(pts))
    steps = np.linspace(-probe_cells, probe_cells, int(round(40 * probe_cells)) + 1)
    steps = steps[np.argsort(np.abs(steps), kind="stable")]  # ties: the smallest move
    k = int(math.ceil(probe_cells)) + 8
    a, b, dev = _fit_line(pts, heading)
    for _ in range(rounds):
        ab = b - a
        length = math.hypot(ab[0], ab[1])
        if length < 1e-9:
            break
        normal = np.array([-ab[1], ab[0]]) / length
        normals = np.repeat(normal[None, :], len(pts), axis=0)
        probe_moves(obstacles, pts, np.arange(len(pts)), normals, steps, k, no_clear, False)
        a, b, dev = _fit_line(pts, heading)
    return a, b, dev


def find_passages(
    refined: RefinedPath,
    tolerance: float,
    obstacles: np.ndarray | None = None,
    probe_cells: float = 2.0,
) -> list[Passage]:
    """The runs of consecutive narrow points; straight when every point lies within
    ``tolerance`` [cells] of the least-squares line through them (the passage's axis, from
    ``start`` to ``end``: the extreme projections of the points on it, in the direction of
    travel). With
    ``obstacles``, each run is first centred (:func:`_center_line`): a path crossing a door
    at a slant still gets the door's own centre line."""
    out: list[Passage] = []
    n = len(refined.narrow)
    for i, j in true_runs(refined.narrow):
        seg = refined.points[i : j + 1]
        # the direction of travel over the run and its neighbours
        heading = refined.points[min(j + 1, n - 1)] - refined.points[max(i - 1, 0)]
        if obstacles is not None and len(seg) > 1:
            a, b, dev = _center_line(np.asarray(obstacles, bool), seg, probe_cells, heading)
        else:
            a, b, dev = _fit_line(seg, heading)
        gap = float(refined.gap[i : j + 1].min())
        out.append(Passage(i, j, a, b, gap, dev <= tolerance))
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


def _segment_clear(
    obstacles: np.ndarray, a: np.ndarray, b: np.ndarray, reach: float, step: float
) -> bool:
    """True when every point of the segment a-b (sampled every ``step`` cells) keeps
    ``reach`` [cells] from every obstacle cell centre."""
    n = max(int(math.ceil(math.hypot(*(b - a)) / step)), 1)
    t = np.linspace(0.0, 1.0, n + 1)[:, None]
    c = point_clearance(obstacles, a[None, :] + t * (b - a)[None, :], reach + 1.0)
    return bool((c >= reach - 1e-9).all())


def _link(
    obstacles: np.ndarray,
    pts: np.ndarray,
    candidates: range,
    anchor: np.ndarray,
    direction: np.ndarray,
    run: float,
    reach: float,
    step: float,
) -> tuple[int, float]:
    """Where a path joins a passage's axis extension: (index into ``pts`` of the path
    point linked straight to the extension's end, extension length [cells]).

    The extension runs from ``anchor`` along the unit ``direction`` for at most ``run``
    cells; the path point linked to it is the last (first, for an exit) one of
    ``candidates`` lying beyond the extension's end, else the one nearest to it. Longer
    extensions are tried first; one counts only if the straight link keeps off the faces.
    ``(-1, 0.0)`` when no candidate can be linked.
    """
    if len(candidates) == 0:
        return -1, 0.0
    idx = np.fromiter(candidates, np.int64)
    lengths = np.arange(run, -1e-9, -step) if run > 0 else np.zeros(1)
    for length in lengths:
        end = anchor + length * direction
        proj = (pts[idx] - anchor) @ direction
        beyond = idx[proj >= length]
        if beyond.size:
            j = int(beyond[-1]) if candidates.step < 0 else int(beyond[0])
        else:
            j = int(idx[np.argmin(np.hypot(*(pts[idx] - end).T))])
        if _segment_clear(obstacles, pts[j], end, reach, step):
            return j, float(length)
    return -1, 0.0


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
    straight. The path before (after) a passage is cut at the point it can be linked to
    the extension's end in a straight line that keeps off the faces. Returns (points,
    per-point passage id or -1, index spans [first, last] of the passages' axis stretches
    in the returned points). ``step`` [cells] is the spacing of the axis points."""
    res = float(resolution)
    reach = face_reach(robot_radius, res) / res
    pts = refined.points
    n = len(pts)
    pieces: list[np.ndarray] = []
    labels: list[np.ndarray] = []
    spans: list[tuple[int, int]] = []
    cursor = 0
    count = 0
    for k, p in enumerate(passages):
        if not p.straight or p.first < cursor:
            continue
        axis = p.end - p.start
        length = math.hypot(axis[0], axis[1])
        if length < 1e-9:
            continue
        u = axis / length
        ext = float(approach) / res
        back_run = _clear_run(obstacles, p.start, -u, ext, step, reach)
        ahead_run = _clear_run(obstacles, p.end, u, ext, step, reach)
        lo, back = _link(obstacles, pts, range(p.first - 1, cursor - 1, -1), p.start, -u,
                         back_run, reach, step)  # fmt: skip
        if lo < 0:
            lo, back = p.first - 1, 0.0
        hi, ahead = _link(obstacles, pts, range(p.last + 1, n), p.end, u, ahead_run, reach, step)
        if hi < 0:
            hi, ahead = p.last + 1, 0.0
        keep = pts[cursor : lo + 1]
        if len(keep):
            pieces.append(keep)
            labels.append(np.full(len(keep), -1))
            count += len(keep)
        ts = np.append(np.arange(-back, length + ahead, step), length + ahead)
        line = p.start[None, :] + ts[:, None] * u
        pieces.append(line)
        labels.append(np.full(len(line), k))
        spans.append((count, count + len(line) - 1))
        count += len(line)
        cursor = hi
    if cursor < n:
        pieces.append(pts[cursor:])
        labels.append(np.full(n - cursor, -1))
    if not pieces:
        return pts.copy(), np.full(n, -1), []
    return np.concatenate(pieces), np.concatenate(labels).astype(np.int64), spans
