"""The navigation costmap: the robot's own map plus obstacle memory and bump marks, inflated.

Layers, all on the map's cells (``[row, col]``, row = y index, world frame = the map's):

- the **map** layer: the latest :class:`~tb_explore.msgs.OccupancyGrid`; a cell is occupied
  at values >= ``100 * mapper.occupied_threshold`` and free below
  ``100 * mapper.free_threshold`` (map_saver's rule), unknown otherwise;
- the **obstacle memory**: a cell once occupied stays an obstacle until its probability
  drops below the level of log-odds ``-obstacle_memory`` (the camera's dead zone hides what
  is close, so an obstacle that left the view must not vanish);
- the **bump marks**: short virtual walls where the bumpers hit (low obstacles exist only
  there); they live in the costmap, never in the map, and are forgotten under the base; a
  mark is a guess, not a face, so the base keeps ``robot_radius + lethal_padding`` from it;
- the **inflation** (:func:`inflation_cost`): per-cell traversal cost with the robot's true
  footprint (:mod:`tb_explore.core.footprint`): lethal only where the base would touch a
  face, which the mapper puts up to half a cell in front of its occupied cells' centres; a
  graded cost beyond. It is one replaceable function (``Costmap.cost_rule``).

:meth:`Costmap.crop` cuts the known part of the layers around the robot into a
:class:`CostmapView`, what the planner and the frontier search work on. A *tight* crop
assumes the faces lie on the occupied cells' centres (half a cell less clearance): doors the
map shows a cell too narrow (a jamb's corner is often marked one cell into the opening) are
then passable, to be tried when nothing else is left.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from tb_explore.control.nav.cropcache import CropCaches
from tb_explore.control.nav.escape import open_escape
from tb_explore.control.nav.view import Cell, CostmapView
from tb_explore.core.footprint import footprint_costmap
from tb_explore.core.geometry import to_world
from tb_explore.core.grid import bump_patch, bump_point, map_value
from tb_explore.core.proximity import value_near_points
from tb_explore.msgs import BumperEvent, OccupancyGrid, Pose2D

ESCAPE_COST = 40.0  # cost of lethal cells around the robot, so it can plan its way out
CROP_PAD = 12  # [cells] margin kept around the known area and the robot by a crop
SIGNATURE_RADIUS = 1.0  # [m] half-side of the window a cell signature counts


@dataclass(frozen=True)
class InflationParams:
    """Distances [m] and costs of the inflation rule (see :func:`inflation_cost`)."""

    robot_radius: float = 0.178  # [m] the base's radius
    lethal_padding: float = 0.03  # [m] added to the radius around bump marks (and escapes)
    inflation_margin: float = 0.07  # [m] beyond the lethal zone: expensive (a narrow place)
    wall_falloff: float = 0.3  # [m] beyond the margin: a penalty falling to 0
    unknown_cost: float | None = 4.0  # extra cost of an unknown cell (None: blocked)


def inflation_cost(
    obstacles: np.ndarray, unknown: np.ndarray, resolution: float, params: InflationParams
) -> np.ndarray:
    """Per-cell traversal cost (>= 1, inf = lethal) of a cropped window.

    Lethal where no point of a cell keeps the base (``robot_radius``) off the faces, taken
    half a cell in front of the obstacle cells' centres; cost 20 within ``inflation_margin``
    beyond, then a penalty falling linearly to 0 over ``wall_falloff``; unknown cells add
    ``unknown_cost`` (see :func:`tb_explore.core.footprint.footprint_costmap`).
    ``resolution`` [m/cell]. This is the one cost rule of the costmap: replace
    ``Costmap.cost_rule`` to change it.
    """
    return footprint_costmap(
        obstacles,
        unknown,
        resolution=resolution,
        robot_radius=params.robot_radius,
        margin=params.inflation_margin,
        falloff=params.wall_falloff,
        unknown_cost=params.unknown_cost,
    )


CostRule = Callable[[np.ndarray, np.ndarray, float, InflationParams], np.ndarray]


class Costmap:
    """The layered costmap of one robot (see the module docstring).

    ``occupied_value`` / ``free_value``: the map's probability thresholds (0..1);
    ``obstacle_memory``: log-odds below ``-obstacle_memory`` forget a remembered obstacle;
    ``bump_halfwidth`` / ``bump_depth`` [m]: size of a bump mark; ``inflation``: the cost
    rule's distances.
    """

    def __init__(
        self,
        *,
        occupied_threshold: float = 0.65,
        free_threshold: float = 0.196,
        obstacle_memory: float = 1.0,
        bump_halfwidth: float = 0.2,
        bump_depth: float = 0.1,
        inflation: InflationParams | None = None,
    ) -> None:
        self.occupied_value = map_value(occupied_threshold)
        self.free_value = map_value(free_threshold)  # free: value < this
        self.obstacle_memory = float(obstacle_memory)
        self.bump_halfwidth = float(bump_halfwidth)  # [m]
        self.bump_depth = float(bump_depth)  # [m]
        self.inflation = inflation or InflationParams()
        self.cost_rule: CostRule = inflation_cost
        self.grid: OccupancyGrid | None = None
        self.memory: np.ndarray | None = None  # remembered obstacles (map shape)
        self.bump_marks: np.ndarray | None = None  # virtual obstacles where bumpers hit
        self.explained_hits: list[tuple[float, float]] = []  # [m] hits the map explained
        self.resolution = 0.0  # [m/cell] (the grid's, once one arrived)
        self.origin = (0.0, 0.0)  # [m]
        self._known: int | None = None
        self._caches = CropCaches()  # crop results reused while few obstacle cells change

    # ----------------------------------------------------------------- layers
    def update(self, grid: OccupancyGrid) -> None:
        """Take a new map: it becomes the map layer and refreshes the obstacle memory."""
        self.grid = grid
        self.resolution = float(grid.info.resolution)
        self.origin = (float(grid.info.origin.x), float(grid.info.origin.y))
        self._known = None
        data = np.asarray(grid.data)
        if self.memory is None or self.memory.shape != data.shape:
            self.memory = np.zeros(data.shape, bool)
            self.bump_marks = np.zeros(data.shape, bool)
        forget = 100.0 / (1.0 + math.exp(self.obstacle_memory))  # p at -obstacle_memory
        self.memory |= data >= self.occupied_value
        if data.dtype == np.int8 and 0.0 < forget <= 127.0:
            # known and below ``forget`` <=> 0 <= value < ceil(forget): one unsigned compare
            # (-1 and every other negative value read >= 128 as uint8)
            self.memory &= data.view(np.uint8) >= math.ceil(forget)
        else:
            self.memory &= ~((data >= 0) & (data < forget))

    @property
    def ready(self) -> bool:
        """True once a map arrived."""
        return self.grid is not None and self.memory is not None

    def mark_bump(self, pose: Pose2D, event: BumperEvent, robot_radius: float) -> None:
        """Remember a bumper hit as a short virtual wall along the robot's edge.

        ``pose``: the robot's pose (world); the hit lies at the event's contact point, else
        at the edge (``robot_radius`` [m]) in the bumper's direction. The mark spans
        ``bump_halfwidth`` either side and ``bump_depth`` outwards: obstacles found by
        bumpers (low ones, or ones in the camera's dead zone) are usually wider than the
        contact, and every repeated hit costs odometry.
        """
        if self.grid is None or self.bump_marks is None:
            return
        point = bump_point(event.contact, event.bumper, robot_radius)
        pts = bump_patch(pose, point, self.bump_halfwidth, self.bump_depth, self.resolution)
        h, w = self.bump_marks.shape
        for x, y in pts:
            r, c = self.cell(float(x), float(y))
            if 0 <= r < h and 0 <= c < w:
                self.bump_marks[r, c] = True

    def explains(self, pose: Pose2D, event: BumperEvent, robot_radius: float) -> bool:
        """Whether the map already shows what a bumper hit, the first time: an occupied
        cell whose centre lies within one and a half cells of the hit point (the centre of
        the cell holding a face, or of a diagonal neighbour), and no hit explained before
        within ``bump_halfwidth`` (a second hit there means the map's faces are off, and it
        gets its virtual wall). Ask before ``update`` takes the tick's map, which holds the
        mapper's own mark of this hit. A hit the map explains needs no virtual wall: the
        costmap already keeps the base off that obstacle, and a wall a bumper wide at a
        door's jamb would close the door. An explained hit is remembered."""
        if self.grid is None:
            return False
        x, y = to_world(pose, *bump_point(event.contact, event.bumper, robot_radius))
        res = self.resolution
        reach = 1.5 * res  # [m]
        r, col = self.cell(x, y)
        data = np.asarray(self.grid.data)
        h, w = data.shape
        r0, r1, c0, c1 = max(r - 2, 0), min(r + 3, h), max(col - 2, 0), min(col + 3, w)
        if r0 >= r1 or c0 >= c1:
            return False
        rr, cc = np.nonzero(data[r0:r1, c0:c1] >= self.occupied_value)
        cx, cy = self.world(rr + r0, cc + c0)  # [m] the occupied cells' centres
        ex, ey = cx - x, cy - y
        if not (ex * ex + ey * ey <= reach * reach).any():
            return False
        near = self.bump_halfwidth
        if any(math.hypot(hx - x, hy - y) <= near for hx, hy in self.explained_hits):
            return False
        self.explained_hits.append((x, y))
        return True

    def clear_under(self, pose: Pose2D, robot_radius: float) -> None:
        """Forget bump marks whose cell centres lie inside the base (radius less one cell):
        where the robot stands there is no obstacle (a mark there is an over-wide patch or
        an old one shifted by odometry)."""
        if self.grid is None or self.bump_marks is None:
            return
        res = self.resolution
        rad = robot_radius - res  # [m] cell centres well inside the footprint
        k = int(math.ceil(rad / res)) + 1
        r, c = self.cell(pose.x, pose.y)
        h, w = self.bump_marks.shape
        r0, r1, c0, c1 = max(r - k, 0), min(r + k + 1, h), max(c - k, 0), min(c + k + 1, w)
        if r0 >= r1 or c0 >= c1:
            return
        win = self.bump_marks[r0:r1, c0:c1]
        if not win.any():
            return
        rr, cc = np.mgrid[r0:r1, c0:c1]
        x = self.origin[0] + (cc + 0.5) * res - pose.x
        y = self.origin[1] + (rr + 0.5) * res - pose.y
        win[x * x + y * y < rad * rad] = False

    # ----------------------------------------------------------------- cells
    def cell(self, x: float, y: float) -> Cell:
        """Map cell (row, col) holding world point x, y [m] (may lie outside the map)."""
        return (
            int(math.floor((y - self.origin[1]) / self.resolution)),
            int(math.floor((x - self.origin[0]) / self.resolution)),
        )

    def world(self, r: float, c: float) -> tuple[float, float]:
        """World x, y [m] of the centre of map cell (r, c)."""
        return (
            self.origin[0] + (c + 0.5) * self.resolution,
            self.origin[1] + (r + 0.5) * self.resolution,
        )

    def known_cells(self) -> int:
        """How many map cells have been observed (value >= 0); 0 without a map."""
        if self.grid is None:
            return 0
        if self._known is None:
            self._known = int(np.count_nonzero(np.asarray(self.grid.data) >= 0))
        return self._known

    def signature(self, x: float, y: float) -> tuple[int, int, int]:
        """Counts of free / occupied / unknown map cells within 1 m of a world point [m]
        (a square window): a change of these tells that the map changed there."""
        if self.grid is None:
            return (0, 0, 0)
        data = self.grid.data
        h, w = data.shape
        r, c = self.cell(x, y)
        n = int(round(SIGNATURE_RADIUS / self.resolution))
        win = data[max(r - n, 0) : min(r + n + 1, h), max(c - n, 0) : min(c + n + 1, w)]
        free = int(((win >= 0) & (win < self.free_value)).sum())
        occ = int((win >= self.occupied_value).sum())
        return free, occ, int(win.size) - free - occ

    def unknown_share(self, x: float, y: float, radius: float) -> float:
        """Share of the map cells in a disc of ``radius`` [m] around x, y [m] that are
        unknown or undecided (0 when the disc lies outside the map or there is no map)."""
        if self.grid is None:
            return 0.0
        data = self.grid.data
        rad = radius / self.resolution
        r, c = self.cell(x, y)
        h, w = data.shape
        n = int(math.ceil(rad))
        r0, r1, c0, c1 = max(r - n, 0), min(r + n + 1, h), max(c - n, 0), min(c + n + 1, w)
        if r0 >= r1 or c0 >= c1:
            return 0.0
        rr, cc = np.mgrid[r0:r1, c0:c1]
        disc = (rr - r) ** 2 + (cc - c) ** 2 <= rad * rad
        win = data[r0:r1, c0:c1][disc]
        return float(((win < 0) | ((win >= self.free_value) & (win < self.occupied_value))).mean())

    def obstacle_centers(self, pose: Pose2D, k: int) -> tuple[np.ndarray, np.ndarray]:
        """World centres x, y [m] of the obstacle cells (memory, occupied map cells, bump
        marks) within ``k`` cells of the robot's cell; empty arrays if there are none."""
        r, c = self.cell(pose.x, pose.y)
        win = self.obstacle_window(r - k, r + k + 1, c - k, c + k + 1)
        if win.size == 0:
            return np.zeros(0), np.zeros(0)
        rr, cc = np.nonzero(win)
        res = self.resolution
        r0, c0 = max(r - k, 0), max(c - k, 0)
        return self.origin[0] + (cc + c0 + 0.5) * res, self.origin[1] + (rr + r0 + 0.5) * res

    def path_blocked(self, points: np.ndarray, robot_radius: float) -> bool:
        """True if an occupied map cell lies closer than ``robot_radius`` [m] to one of the
        world points (N, 2) [m] (cell-centre distances)."""
        if self.grid is None or len(points) == 0:
            return False
        return value_near_points(
            self.grid.data, self.occupied_value, points, self.origin, self.resolution, robot_radius
        )

    # ----------------------------------------------------------------- crop
    def crop(
        self, pose: Pose2D, include: tuple[tuple[float, float], ...] = (), tight: bool = False
    ) -> CostmapView | None:
        """The known area (and the robot, and any world points ``include`` [m]) with a
        margin of ``CROP_PAD`` cells, as a :class:`CostmapView`; None without a map, with
        nothing known yet, or with the robot outside the map. ``tight``: the faces are
        taken on the obstacle cells' centres (the radius kept is half a cell less) and
        unknown cells are blocked (a tight way is tried only where the map shows it)."""
        grid = self.grid
        if grid is None or self.memory is None:
            return None
        data = np.asarray(grid.data)
        h, w = data.shape
        known = data >= 0
        rr, cc = self.cell(pose.x, pose.y)
        rows = np.flatnonzero(known.any(axis=1))
        cols = np.flatnonzero(known.any(axis=0))
        pad = CROP_PAD
        if rows.size == 0:
            return None
        lo_r, hi_r, lo_c, hi_c = (
            min(int(rows[0]), rr),
            max(int(rows[-1]), rr),
            min(int(cols[0]), cc),
            max(int(cols[-1]), cc),
        )
        for x, y in include:
            pr, pc = self.cell(x, y)
            lo_r, hi_r, lo_c, hi_c = min(lo_r, pr), max(hi_r, pr), min(lo_c, pc), max(hi_c, pc)
        r0 = max(lo_r - pad, 0)
        r1 = min(hi_r + pad + 1, h)
        c0 = max(lo_c - pad, 0)
        c1 = min(hi_c + pad + 1, w)
        if not (0 <= rr < h and 0 <= cc < w):
            return None
        win = data[r0:r1, c0:c1]
        occ = win >= self.occupied_value
        free = (win >= 0) & (win < self.free_value)
        unknown = ~(occ | free)
        obstacles = self.memory[r0:r1, c0:c1] | occ
        if self.bump_marks is not None:
            obstacles |= self.bump_marks[r0:r1, c0:c1]
        free &= ~obstacles
        res = self.resolution
        params = self.inflation
        if tight:  # faces on the centres, and only through known free space
            params = replace(
                params, robot_radius=params.robot_radius - 0.5 * res, unknown_cost=None
            )
        place = (r0, c0, res)
        if self.cost_rule is inflation_cost:  # the same values as calling the rule
            cost = self._caches.footprint_cost(inflation_cost, obstacles, unknown, params, place)
        else:
            cost = self.cost_rule(obstacles, unknown, res, params)
        if self.bump_marks is not None:
            # a bump mark is a guess a bumper's width wide, not a face the camera placed:
            # the base keeps robot_radius + lethal_padding from its cells' centres
            marks = self.bump_marks[r0:r1, c0:c1]
            if marks.any():
                keep = (self.inflation.robot_radius + self.inflation.lethal_padding) / res
                cost[self._caches.within(marks, keep, place)] = np.inf
        robot = (rr - r0, cc - c0)
        escaped = not math.isfinite(cost[robot])
        if escaped:
            p = self.inflation
            reach = int(math.ceil((p.robot_radius + p.lethal_padding) / res)) + 1
            open_escape(cost, obstacles, robot, reach, ESCAPE_COST)
        passable = np.isfinite(cost) & free
        return CostmapView(
            r0,
            c0,
            res,
            self.origin,
            free,
            unknown,
            obstacles,
            cost,
            passable,
            robot,
            robot_radius=params.robot_radius,
            margin=params.inflation_margin,
            tight=tight,
            escaped=escaped,
            distances=lambda obs, max_dist: self._caches.distance(obs, max_dist, place),
        )

    def obstacle_window(self, r0: int, r1: int, c0: int, c1: int) -> np.ndarray:
        """Bool obstacle cells (memory, occupied map cells, bump marks) of map rows
        r0..r1 and columns c0..c1 (clipped to the map; empty without a map)."""
        if self.grid is None or self.memory is None:
            return np.zeros((0, 0), bool)
        h, w = self.memory.shape
        r0, r1, c0, c1 = max(r0, 0), min(r1, h), max(c0, 0), min(c1, w)
        if r0 >= r1 or c0 >= c1:
            return np.zeros((0, 0), bool)
        win = self.memory[r0:r1, c0:c1] | (
            np.asarray(self.grid.data)[r0:r1, c0:c1] >= self.occupied_value
        )
        if self.bump_marks is not None:
            win |= self.bump_marks[r0:r1, c0:c1]
        return win
