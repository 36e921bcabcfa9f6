"""The navigation costmap: the robot's own map plus obstacle memory and bump marks, inflated.

The costmap is a stack of layers (:mod:`tb_explore.control.nav.layers`, combined by the rule
its docstring states), all on the map's cells (``[row, col]``, row = y index, world frame =
the map's): :class:`~tb_explore.control.nav.layers.StaticMapLayer` (the latest
:class:`~tb_explore.msgs.OccupancyGrid`, map_saver's thresholds; the mapper's depth marks
arrive in it), :class:`~tb_explore.control.nav.layers.ObstacleMemoryLayer`,
:class:`~tb_explore.control.nav.layers.BumperLayer`, any layers a user adds
(:meth:`Costmap.add_layer`), and last :class:`~tb_explore.control.nav.layers.InflationLayer`
(the footprint cost rule, ``Costmap.cost_rule``).

:meth:`Costmap.crop` cuts the known part of the layers around the robot into a
:class:`CostmapView`, what the planner and the frontier search work on. A *tight* crop
assumes the faces lie on the occupied cells' centres (half a cell less clearance): doors the
map shows a cell too narrow (a jamb's corner is often marked one cell into the opening) are
then passable, to be tried when nothing else is left.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from tb_explore.config import Config
from tb_explore.control.nav.cropcache import CropCaches
from tb_explore.control.nav.escape import open_escape
from tb_explore.control.nav.hits import ExplainedHits
from tb_explore.control.nav.layers import (
    BumperLayer,
    BumperParams,
    CostRule,
    InflationLayer,
    InflationParams,
    Layer,
    ObstacleMemoryLayer,
    ObstacleMemoryParams,
    StaticMapLayer,
    StaticMapParams,
    Window,
    inflation_cost,
)
from tb_explore.control.nav.view import Cell, CostmapView, crop_box
from tb_explore.core.geometry import to_world
from tb_explore.core.grid import bump_point
from tb_explore.msgs import BumperEvent, BumperState, OccupancyGrid, Pose2D

__all__ = ["Costmap", "CostRule", "InflationParams", "inflation_cost"]

CROP_PAD = 12  # [cells] margin kept around the known area and the robot by a crop
SIGNATURE_RADIUS = 1.0  # [m] half-side of the window a cell signature counts


class Costmap:
    """The layered costmap of one robot (see the module docstring).

    ``config`` (default ``Config()``) gives every layer's settings; the keywords override
    them: ``occupied_threshold`` / ``free_threshold``: the map's probability thresholds
    (0..1); ``obstacle_memory``: log-odds below ``-obstacle_memory`` forget a remembered
    obstacle; ``bump_halfwidth`` / ``bump_depth`` [m]: size of a bump mark; ``inflation``:
    the cost rule's distances. ``layers``: a user's own layers, placed after the bumper
    layer and before the inflation.
    """

    def __init__(
        self,
        config: Config | None = None,
        *,
        occupied_threshold: float | None = None,
        free_threshold: float | None = None,
        obstacle_memory: float | None = None,
        bump_halfwidth: float | None = None,
        bump_depth: float | None = None,
        inflation: InflationParams | None = None,
        layers: Iterable[Layer] = (),
    ) -> None:
        cfg = config or Config()
        smp = StaticMapParams.from_config(cfg)
        occ = smp.occupied_threshold if occupied_threshold is None else occupied_threshold
        free = smp.free_threshold if free_threshold is None else free_threshold
        mem = cfg.nav.costmap.obstacle_memory if obstacle_memory is None else obstacle_memory
        self.inflation = inflation or InflationParams.from_config(cfg)
        self.escape_cost = cfg.nav.costmap.escape_cost  # see crop
        bp = BumperParams.from_config(cfg)
        bump = BumperParams(
            bp.halfwidth if bump_halfwidth is None else float(bump_halfwidth),
            bp.depth if bump_depth is None else float(bump_depth),
            self.inflation.robot_radius,
            self.inflation.lethal_padding,
        )
        self.static = StaticMapLayer(StaticMapParams(occ, free))
        self.memory_layer = ObstacleMemoryLayer(ObstacleMemoryParams(float(mem), occ))
        self.bumper = BumperLayer(bump)
        self.inflation_layer = InflationLayer(self.inflation)
        self.occupied_value = self.static.occupied_value
        self.free_value = self.static.free_value  # free: value < this
        self.obstacle_memory = self.memory_layer.params.obstacle_memory  # log-odds
        self.bump_halfwidth = bump.halfwidth  # [m]
        self.bump_depth = bump.depth  # [m]
        self.layers: list[Layer] = [self.static, self.memory_layer, self.bumper]
        for layer in layers:
            self.add_layer(layer)
        self.explained = ExplainedHits(self.occupied_value, self.bump_halfwidth)
        self.resolution = 0.0  # [m/cell] (the grid's, once one arrived)
        self.origin = (0.0, 0.0)  # [m]
        self._known: int | None = None
        self._caches = CropCaches()  # obstacle distances reused while few cells change

    # ----------------------------------------------------------------- layers
    def add_layer(self, layer: Layer) -> None:
        """Add a layer after the others (the inflation stays last); it sees the next map."""
        if not isinstance(layer, Layer):
            raise TypeError(f"a costmap layer must subclass Layer, got {type(layer).__name__}")
        self.layers.append(layer)
        if self.grid is not None:
            layer.update(self.grid)

    @property
    def grid(self) -> OccupancyGrid | None:
        """The latest map message (None before the first)."""
        return self.static.grid

    @property
    def memory(self) -> np.ndarray | None:
        """The obstacle memory layer's cells (map shape; None before a map)."""
        return self.memory_layer.memory

    @property
    def bump_marks(self) -> np.ndarray | None:
        """The bumper layer's marks (map shape; None before a map)."""
        return self.bumper.marks

    @property
    def cost_rule(self) -> CostRule:
        """The inflation layer's cost rule (replaceable)."""
        return self.inflation_layer.rule

    @cost_rule.setter
    def cost_rule(self, rule: CostRule) -> None:
        self.inflation_layer.rule = rule

    def update(self, grid: OccupancyGrid) -> None:
        """Take a new map: every layer updates from it, in order."""
        self.resolution = float(grid.info.resolution)
        self.origin = (float(grid.info.origin.x), float(grid.info.origin.y))
        self._known = None
        for layer in self.layers:
            layer.update(grid)

    def observe(self, stamp: float, pose: Pose2D, events: tuple[BumperEvent, ...]) -> None:
        """Hand this tick's stamp [s], pose and bumper events to every layer, in order."""
        for layer in self.layers:
            layer.observe(stamp, pose, events)

    def take(
        self,
        grid: OccupancyGrid | None,
        stamp: float,
        pose: Pose2D,
        events: tuple[BumperEvent, ...],
        robot_radius: float,
    ) -> None:
        """One tick's inputs: the map message (None: keep the last), then the bumper hits
        marked as virtual walls (a hit the previous map already showed gets none: this map
        marks it), the cells under the base cleared, and the events handed to every layer."""
        pressed = [e for e in events if e.state == BumperState.PRESSED]
        unseen = [e for e in pressed if not self.explains(pose, e, robot_radius)]
        if grid is not None:
            self.update(grid)
        self.clear_under(pose, robot_radius)
        for event in unseen:
            self.mark_bump(pose, event, robot_radius)
        self.observe(stamp, pose, events)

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
        if self.grid is None:
            return
        self.bumper.mark(pose, event, robot_radius, self.cell, self.resolution)

    def explains(self, pose: Pose2D, event: BumperEvent, robot_radius: float) -> bool:
        """Whether the map already shows what a bumper hit, the first time (see
        :class:`~.hits.ExplainedHits`; ask before ``update`` takes the tick's map, which
        holds the mapper's own mark of this hit). An explained hit is remembered."""
        if self.grid is None:
            return False
        x, y = to_world(pose, *bump_point(event.contact, event.bumper, robot_radius))
        data = np.asarray(self.grid.data)
        return self.explained.explains(data, self.resolution, (x, y), self.cell(x, y), self.world)

    def clear_under(self, pose: Pose2D, robot_radius: float) -> None:
        """Forget bump marks whose cell centres lie inside the base (radius less one cell):
        where the robot stands there is no obstacle (a mark there is an over-wide patch or
        an old one shifted by odometry)."""
        marks = self.bump_marks
        if self.grid is None or marks is None:
            return
        res = self.resolution
        rad = robot_radius - res  # [m] cell centres well inside the footprint
        k = int(math.ceil(rad / res)) + 1
        r, c = self.cell(pose.x, pose.y)
        h, w = marks.shape
        win = self._window(r - k, r + k + 1, c - k, c + k + 1, h, w)
        self.bumper.clear(pose, rad, win)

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
        return self.static.path_blocked(points, self.origin, self.resolution, robot_radius)

    # ----------------------------------------------------------------- crop
    def _window(
        self, r0: int, r1: int, c0: int, c1: int, h: int, w: int, tight: bool = False
    ) -> Window:
        """The :class:`Window` of map rows r0..r1, columns c0..c1 clipped to an h x w map."""
        r0, r1, c0, c1 = max(r0, 0), min(r1, h), max(c0, 0), min(c1, w)
        return Window(r0, r1, c0, c1, self.resolution, self.origin, tight)

    def _combined(self, win: Window) -> np.ndarray:
        """The combining rule's first step: every layer's obstacle cells ORed, in order."""
        out: np.ndarray | None = None
        for layer in self.layers:
            cells = layer.obstacles(win)
            if cells is not None:
                out = cells.copy() if out is None else out | cells
        return np.zeros((win.r1 - win.r0, win.c1 - win.c0), bool) if out is None else out

    def crop(
        self,
        pose: Pose2D,
        include: tuple[tuple[float, float], ...] = (),
        tight: bool = False,
        radius: float | None = None,
    ) -> CostmapView | None:
        """The known area (and the robot, and any world points ``include`` [m]) with a
        margin of ``CROP_PAD`` cells, as a :class:`CostmapView`; None without a map, with
        nothing known yet, or with the robot outside the map. ``tight``: the faces are
        taken on the obstacle cells' centres (the radius kept is half a cell less) and
        unknown cells are blocked (a tight way is tried only where the map shows it).
        ``radius`` [m]: at most a square window around the robot, of this half-side
        snapped outwards to tiles of an eighth of it (``view.crop_box``: the window stays
        put while the robot crosses a tile, so the caches are reused); ``clipped`` when it
        leaves known cells out. The work then does not grow with the map."""
        grid = self.grid
        if grid is None or self.memory is None:
            return None
        data = np.asarray(grid.data)
        h, w = data.shape
        rr, cc = self.cell(pose.x, pose.y)
        if not (0 <= rr < h and 0 <= cc < w):
            return None
        cells = [self.cell(x, y) for x, y in include]
        n = None if radius is None or radius <= 0.0 else int(math.ceil(radius / self.resolution))
        box = crop_box(data >= 0, (rr, cc), cells, n)
        if box is None:
            return None
        (lo_r, hi_r, lo_c, hi_c), clipped = box
        pad = CROP_PAD
        win = self._window(lo_r - pad, hi_r + pad + 1, lo_c - pad, hi_c + pad + 1, h, w, tight)
        r0, c0, res = win.r0, win.c0, self.resolution
        free = self.static.free(win)
        unknown = ~((self.static.values(win) >= self.occupied_value) | free)
        obstacles = self._combined(win)
        free &= ~obstacles
        cost = self.inflation_layer.cost(obstacles, unknown, win)
        for layer in self.layers:
            keep_out = layer.keep_out(win)
            if keep_out is not None:
                cost[keep_out] = np.inf
        robot = (rr - r0, cc - c0)
        escaped = not math.isfinite(cost[robot])
        if escaped:
            p = self.inflation
            reach = int(math.ceil((p.robot_radius + p.lethal_padding) / res)) + 1
            open_escape(cost, obstacles, robot, reach, self.escape_cost)
        passable = np.isfinite(cost) & free
        params = self.inflation_layer.window_params(win)
        place = win.place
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
            clipped=clipped,
            distances=lambda obs, max_dist: self._caches.distance(obs, max_dist, place),
        )

    def obstacle_window(self, r0: int, r1: int, c0: int, c1: int) -> np.ndarray:
        """Bool obstacle cells of every layer (memory, occupied map cells, bump marks, a
        user's) of map rows r0..r1 and columns c0..c1 (clipped to the map; empty without a
        map)."""
        if self.grid is None or self.memory is None:
            return np.zeros((0, 0), bool)
        h, w = self.memory.shape
        win = self._window(r0, r1, c0, c1, h, w)
        if win.r0 >= win.r1 or win.c0 >= win.c1:
            return np.zeros((0, 0), bool)
        return self._combined(win)
