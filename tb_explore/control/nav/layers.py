"""The costmap's layers, as nav2 has them: each a small class with its own settings.

A layer updates from what the Navigator gets each tick (``update``: the map message;
``observe``: the pose and the bumper events; the bumper layer's marks come through
:meth:`~tb_explore.control.nav.costmap.Costmap.mark_bump` and ``clear_under``) and
contributes, for a window of the map's cells, to the master costmap.
**The combining rule** (:meth:`Costmap.crop <tb_explore.control.nav.costmap.Costmap.crop>`):

1. every layer, in order, ORs its ``obstacles`` (bool cells) into the master's obstacle
   cells: what is an obstacle in one layer is one in the master (lethal wins);
2. the :class:`InflationLayer`, always last, turns the combined obstacles and the map's
   unknown cells into the traversal cost (the robot's footprint kept off every obstacle);
3. every layer's ``keep_out`` cells (bool; cells the robot's centre may not enter, not
   inflated) are then made lethal.

The map's free cells lose every obstacle cell. Layers are whole-window numpy operations,
never per cell. Depth obstacles have no layer of their own here: the mapper marks them in
the map message, so :class:`StaticMapLayer` carries them (decisions.md D-131).

Cells are map cells ``[row, col]`` (row = y index), windows map rows ``r0..r1`` and columns
``c0..c1`` (clipped to the map). A user's layer subclasses :class:`Layer` and overrides
what it needs (see examples/keep_out_layer.py).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from tb_explore.config import Config, CostmapConfig, LimitsConfig
from tb_explore.control.nav.cropcache import CropCaches
from tb_explore.core.footprint import footprint_costmap
from tb_explore.core.grid import bump_patch, bump_point, map_value
from tb_explore.core.proximity import value_near_points
from tb_explore.msgs import BumperEvent, OccupancyGrid, Pose2D


@dataclass(frozen=True)
class Window:
    """A window of map cells: rows ``r0..r1``, columns ``c0..c1`` (end excluded), of a map
    with cells ``resolution`` [m/cell] and cell (0, 0)'s corner at ``origin`` [m];
    ``tight``: a tight crop (see ``Costmap.crop``)."""

    r0: int
    r1: int
    c0: int
    c1: int
    resolution: float  # [m/cell]
    origin: tuple[float, float]  # [m]
    tight: bool = False

    @property
    def place(self) -> tuple[int, int, float]:
        """The window's key for the crop caches: its corner and resolution."""
        return (self.r0, self.c0, self.resolution)

    def centers(self) -> tuple[np.ndarray, np.ndarray]:
        """World x, y [m] of the window's cell centres, two (rows, cols) arrays."""
        rr, cc = np.mgrid[self.r0 : self.r1, self.c0 : self.c1]
        res = self.resolution
        return self.origin[0] + (cc + 0.5) * res, self.origin[1] + (rr + 0.5) * res


class Layer:
    """One layer of the costmap. The base class contributes nothing; override:

    - ``update(grid)``: a new map message arrived (every layer sees it, in order);
    - ``observe(stamp, pose, events)``: this tick's simulated stamp [s], the robot's pose
      (map frame) and bumper events, after the map's ``update``;
    - ``obstacles(win)``: bool obstacle cells of the window (inflated), or None for none;
    - ``keep_out(win)``: bool cells the robot's centre must not enter (not inflated), or
      None for none.
    """

    name = "layer"

    def update(self, grid: OccupancyGrid) -> None:
        """Take a new map message (the base class ignores it)."""

    def observe(self, stamp: float, pose: Pose2D, events: tuple[BumperEvent, ...]) -> None:
        """Take this tick's stamp [s], pose and bumper events (the base class ignores them)."""

    def obstacles(self, win: Window) -> np.ndarray | None:
        """The window's obstacle cells (bool, shape of the window), or None."""
        return None

    def keep_out(self, win: Window) -> np.ndarray | None:
        """The window's keep-out cells (bool, shape of the window), or None."""
        return None


# ------------------------------------------------------------------ the map
@dataclass(frozen=True)
class StaticMapParams:
    """The map's thresholds (probabilities 0..1, ``config.mapper``: map_saver's rule)."""

    occupied_threshold: float  # occupied at values >= 100 * this
    free_threshold: float  # free below 100 * this

    @classmethod
    def from_config(cls, cfg: Config) -> StaticMapParams:
        """The thresholds of ``cfg.mapper``."""
        return cls(cfg.mapper.occupied_threshold, cfg.mapper.free_threshold)


class StaticMapLayer(Layer):
    """The latest map message: its occupied cells are obstacles; it also tells free and
    unknown cells. The mapper's scan, bumper and depth marks all arrive through it."""

    name = "static_map"

    def __init__(self, params: StaticMapParams) -> None:
        self.params = params
        self.occupied_value = map_value(params.occupied_threshold)
        self.free_value = map_value(params.free_threshold)  # free: value < this
        self.grid: OccupancyGrid | None = None

    def update(self, grid: OccupancyGrid) -> None:
        """Keep the message."""
        self.grid = grid

    def values(self, win: Window) -> np.ndarray:
        """The map values (int8, -1 unknown) of the window."""
        assert self.grid is not None
        return np.asarray(self.grid.data)[win.r0 : win.r1, win.c0 : win.c1]

    def obstacles(self, win: Window) -> np.ndarray | None:
        """Cells at or above the occupied value."""
        return None if self.grid is None else self.values(win) >= self.occupied_value

    def free(self, win: Window) -> np.ndarray:
        """Known cells below the free value."""
        data = self.values(win)
        return (data >= 0) & (data < self.free_value)

    def path_blocked(
        self, points: np.ndarray, origin: tuple[float, float], res: float, radius: float
    ) -> bool:
        """True if an occupied cell's centre lies closer than ``radius`` [m] to one of the
        world points (N, 2) [m]."""
        if self.grid is None or len(points) == 0:
            return False
        return value_near_points(self.grid.data, self.occupied_value, points, origin, res, radius)


# ------------------------------------------------------------------ obstacle memory
@dataclass(frozen=True)
class ObstacleMemoryParams:
    """``obstacle_memory``: log-odds below ``-obstacle_memory`` forget a remembered obstacle
    (``config.nav.costmap.obstacle_memory``); ``occupied_threshold`` as the map's."""

    obstacle_memory: float
    occupied_threshold: float

    @classmethod
    def from_config(cls, cfg: Config) -> ObstacleMemoryParams:
        """The memory of ``cfg.nav.costmap``, the threshold of ``cfg.mapper``."""
        return cls(cfg.nav.costmap.obstacle_memory, cfg.mapper.occupied_threshold)


class ObstacleMemoryLayer(Layer):
    """A cell once occupied stays an obstacle until its probability drops below the level of
    log-odds ``-obstacle_memory`` (the camera's dead zone hides what is close, so an obstacle
    that left the view must not vanish)."""

    name = "obstacle_memory"

    def __init__(self, params: ObstacleMemoryParams) -> None:
        self.params = params
        self.occupied_value = map_value(params.occupied_threshold)
        self.memory: np.ndarray | None = None  # remembered obstacles (map shape)

    def update(self, grid: OccupancyGrid) -> None:
        """Remember the message's occupied cells; forget the ones it shows free enough."""
        data = np.asarray(grid.data)
        if self.memory is None or self.memory.shape != data.shape:
            self.memory = np.zeros(data.shape, bool)
        forget = 100.0 / (1.0 + math.exp(self.params.obstacle_memory))  # p at -memory
        self.memory |= data >= self.occupied_value
        if data.dtype == np.int8 and 0.0 < forget <= 127.0:
            # known and below ``forget`` <=> 0 <= value < ceil(forget): one unsigned compare
            # (-1 and every other negative value read >= 128 as uint8)
            self.memory &= data.view(np.uint8) >= math.ceil(forget)
        else:
            self.memory &= ~((data >= 0) & (data < forget))

    def obstacles(self, win: Window) -> np.ndarray | None:
        """The remembered cells of the window."""
        if self.memory is None:
            return None
        return self.memory[win.r0 : win.r1, win.c0 : win.c1]


# ------------------------------------------------------------------ bump marks
@dataclass(frozen=True)
class BumperParams:
    """A bump mark spans ``halfwidth`` [m] either side of the hit and ``depth`` [m]
    outwards; the base keeps ``robot_radius + lethal_padding`` [m] from its cells' centres
    (``config.nav.costmap.bump_mark_*``, ``lethal_padding``; ``config.limits.robot_radius``)."""

    halfwidth: float  # [m]
    depth: float  # [m]
    robot_radius: float  # [m]
    lethal_padding: float  # [m]

    @classmethod
    def from_config(cls, cfg: Config) -> BumperParams:
        """The bump mark keys of ``cfg.nav.costmap`` and the robot's radius."""
        fc = cfg.nav.costmap
        return cls(
            fc.bump_mark_halfwidth, fc.bump_mark_depth, cfg.limits.robot_radius, fc.lethal_padding
        )


class BumperLayer(Layer):
    """Short virtual walls where the bumpers hit (low obstacles exist only there). They live
    in the costmap, never in the map, and are forgotten under the base. A mark is a guess,
    not a face, so its cells are obstacles and the base also keeps
    ``robot_radius + lethal_padding`` from their centres (the keep-out zone)."""

    name = "bumper"

    def __init__(self, params: BumperParams) -> None:
        self.params = params
        self.marks: np.ndarray | None = None  # virtual obstacles where bumpers hit (map shape)
        self._caches = CropCaches()

    def update(self, grid: OccupancyGrid) -> None:
        """A map of a new shape starts with no marks."""
        if self.marks is None or self.marks.shape != np.shape(grid.data):
            self.marks = np.zeros(np.shape(grid.data), bool)

    def mark(
        self,
        pose: Pose2D,
        event: BumperEvent,
        robot_radius: float,
        cell: Callable[[float, float], tuple[int, int]],
        res: float,
    ) -> None:
        """Mark a hit: ``pose`` the robot's (world), ``robot_radius`` [m] where the edge is
        when the event has no contact point, ``cell`` maps world x, y [m] to a map cell."""
        if self.marks is None:
            return
        point = bump_point(event.contact, event.bumper, robot_radius)
        pts = bump_patch(pose, point, self.params.halfwidth, self.params.depth, res)
        h, w = self.marks.shape
        for x, y in pts:
            r, c = cell(float(x), float(y))
            if 0 <= r < h and 0 <= c < w:
                self.marks[r, c] = True

    def clear(self, pose: Pose2D, radius: float, win: Window) -> None:
        """Forget the marks of the window whose cell centres lie within ``radius`` [m] of
        the robot (where it stands there is no obstacle)."""
        if self.marks is None or win.r0 >= win.r1 or win.c0 >= win.c1:
            return
        marks = self.marks[win.r0 : win.r1, win.c0 : win.c1]
        if not marks.any():
            return
        x, y = win.centers()
        x, y = x - pose.x, y - pose.y
        marks[x * x + y * y < radius * radius] = False

    def obstacles(self, win: Window) -> np.ndarray | None:
        """The marked cells of the window."""
        return None if self.marks is None else self.marks[win.r0 : win.r1, win.c0 : win.c1]

    def keep_out(self, win: Window) -> np.ndarray | None:
        """Cells whose centres lie closer than ``robot_radius + lethal_padding`` to a mark's."""
        marks = self.obstacles(win)
        if marks is None or not marks.any():
            return None
        keep = (self.params.robot_radius + self.params.lethal_padding) / win.resolution
        return self._caches.within(marks, keep, win.place)


# ------------------------------------------------------------------ inflation
@dataclass(frozen=True)
class InflationParams:
    """Distances [m] and costs of the inflation rule (see :func:`inflation_cost`); the
    defaults are the configuration's (``config.limits``, ``config.nav.costmap``)."""

    robot_radius: float = LimitsConfig.robot_radius  # [m] the base's radius
    # [m] added to the radius around bump marks (and escapes)
    lethal_padding: float = CostmapConfig.lethal_padding
    # [m] beyond the lethal zone: expensive (a narrow place)
    inflation_margin: float = CostmapConfig.inflation_margin
    wall_falloff: float = CostmapConfig.wall_falloff  # [m] beyond the margin: a penalty to 0
    # extra cost of an unknown cell (None: blocked)
    unknown_cost: float | None = CostmapConfig.unknown_cost

    @classmethod
    def from_config(cls, cfg: Config) -> InflationParams:
        """The inflation keys of ``cfg.nav.costmap`` and the robot's radius."""
        fc = cfg.nav.costmap
        return cls(
            cfg.limits.robot_radius,
            fc.lethal_padding,
            fc.inflation_margin,
            fc.wall_falloff,
            fc.unknown_cost,
        )


def inflation_cost(
    obstacles: np.ndarray, unknown: np.ndarray, resolution: float, params: InflationParams
) -> np.ndarray:
    """Per-cell traversal cost (>= 1, inf = lethal) of a cropped window.

    Lethal where no point of a cell keeps the base (``robot_radius``) off the faces, taken
    half a cell in front of the obstacle cells' centres; cost 20 within ``inflation_margin``
    beyond, then a penalty falling linearly to 0 over ``wall_falloff``; unknown cells add
    ``unknown_cost`` (see :func:`tb_explore.core.footprint.footprint_costmap`).
    ``resolution`` [m/cell]. The default rule of :class:`InflationLayer`.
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


class InflationLayer(Layer):
    """The last layer: the traversal cost of the combined obstacles with the robot's true
    footprint (:mod:`tb_explore.core.footprint`), lethal only where the base would touch a
    face, a graded cost beyond; ``rule`` is replaceable (default :func:`inflation_cost`)."""

    name = "inflation"

    def __init__(self, params: InflationParams) -> None:
        self.params = params
        self.rule: CostRule = inflation_cost
        self._caches = CropCaches()

    def window_params(self, win: Window) -> InflationParams:
        """The params a window is costed with: a tight window takes the faces on the cells'
        centres (half a cell less radius) and blocks unknown cells."""
        if not win.tight:
            return self.params
        radius = self.params.robot_radius - 0.5 * win.resolution
        return replace(self.params, robot_radius=radius, unknown_cost=None)

    def cost(self, obstacles: np.ndarray, unknown: np.ndarray, win: Window) -> np.ndarray:
        """The window's cost (a new float array) of the combined obstacle cells."""
        params = self.window_params(win)
        if self.rule is inflation_cost:  # the same values as calling the rule, cached
            caches = self._caches
            return caches.footprint_cost(inflation_cost, obstacles, unknown, params, win.place)
        return self.rule(obstacles, unknown, win.resolution, params)
