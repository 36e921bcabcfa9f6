"""The costmap's layers: each layer alone, the combining rule, and a user's own layer
changing the Navigator's plans (examples/keep_out_layer.py)."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from tb_explore.config import Config, with_overrides
from tb_explore.control.base import Observation
from tb_explore.control.nav import (
    Costmap,
    InflationLayer,
    InflationParams,
    Layer,
    Navigator,
    ObstacleMemoryLayer,
    StaticMapLayer,
    Window,
    inflation_cost,
)
from tb_explore.control.nav.layers import BumperParams, ObstacleMemoryParams, StaticMapParams
from tb_explore.core.planning import distance_transform
from tb_explore.msgs import (
    Bumper,
    BumperEvent,
    BumperState,
    Header,
    MapMetaData,
    OccupancyGrid,
    Odometry,
    Point,
    Pose,
    Pose2D,
    Quaternion,
)

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "keep_out_layer.py"
RES = 0.05  # [m/cell]


def _example() -> SimpleNamespace:
    """The example module, loaded as the strategy loader loads a file (its folder
    importable while it loads: it imports navigator_explorer from beside it)."""
    from tb_explore.trial.registry import resolve_strategy

    explorer = resolve_strategy(f"{EXAMPLE}:KeepOutExplorer")
    return SimpleNamespace(**explorer.__init__.__globals__)  # the module's namespace


def _room(n: int = 80) -> OccupancyGrid:
    """A walled n x n cell room, all free inside, origin (0, 0)."""
    data = np.full((n, n), -1, np.int8)
    data[2 : n - 2, 2 : n - 2] = 100
    data[3 : n - 3, 3 : n - 3] = 0
    return OccupancyGrid(Header(), MapMetaData(RES, n, n, Pose2D()), data)


def _window(grid: OccupancyGrid, tight: bool = False) -> Window:
    h, w = grid.data.shape
    return Window(0, h, 0, w, RES, (0.0, 0.0), tight)


class Square(Layer):
    """A test layer: obstacle or keep-out cells on a square of map cells."""

    def __init__(self, r0: int, r1: int, c0: int, c1: int, keep_out: bool = False) -> None:
        self.cells = (r0, r1, c0, c1)
        self.as_keep_out = keep_out
        self.updates = 0

    def update(self, grid: OccupancyGrid) -> None:
        self.updates += 1

    def _mask(self, win: Window) -> np.ndarray:
        r0, r1, c0, c1 = self.cells
        out = np.zeros((win.r1 - win.r0, win.c1 - win.c0), bool)
        out[r0 - win.r0 : r1 - win.r0, c0 - win.c0 : c1 - win.c0] = True
        return out

    def obstacles(self, win: Window) -> np.ndarray | None:
        return None if self.as_keep_out else self._mask(win)

    def keep_out(self, win: Window) -> np.ndarray | None:
        return self._mask(win) if self.as_keep_out else None


# ------------------------------------------------------------------ the layers alone
def test_static_map_layer_reads_the_thresholds() -> None:
    """Occupied at >= 65, free below 20 (0.196 -> 20), unknown between and at -1."""
    layer = StaticMapLayer(StaticMapParams.from_config(Config()))
    data = np.array([[-1, 0, 19, 20, 64, 65, 100]], np.int8)
    grid = OccupancyGrid(Header(), MapMetaData(RES, 7, 1, Pose2D()), data)
    win = Window(0, 1, 0, 7, RES, (0.0, 0.0))
    assert layer.obstacles(win) is None  # no map yet
    layer.update(grid)
    assert layer.obstacles(win).tolist() == [[False] * 5 + [True] * 2]
    assert layer.free(win).tolist() == [[False, True, True] + [False] * 4]


def test_obstacle_memory_layer_remembers_until_clearly_free() -> None:
    """A cell once occupied stays an obstacle at 50 and at 30, and is forgotten at 20
    (below p = 1 / (1 + e), 26.9 %, for obstacle_memory 1.0) and never at -1."""
    layer = ObstacleMemoryLayer(ObstacleMemoryParams(1.0, 0.65))
    win = Window(0, 1, 0, 2, RES, (0.0, 0.0))
    seen = []
    for value in (100, 50, 30, -1, 20, 50):
        data = np.array([[value, 0]], np.int8)
        layer.update(OccupancyGrid(Header(), MapMetaData(RES, 2, 1, Pose2D()), data))
        seen.append(bool(layer.obstacles(win)[0, 0]))
    assert seen == [True, True, True, True, False, False]


def test_bumper_layer_marks_keeps_out_and_clears() -> None:
    """A front hit marks cells ahead of the robot; the base's centre keeps robot_radius +
    lethal_padding from them (and no more); standing there clears them."""
    cfg = Config()
    cm = Costmap(cfg)
    grid = _room()
    cm.update(grid)
    pose = Pose2D(2.0, 2.0, 0.0)
    event = BumperEvent(Bumper.CENTER, BumperState.PRESSED)
    cm.mark_bump(pose, event, cfg.limits.robot_radius)
    layer = cm.bumper
    win = _window(grid)
    marks = layer.obstacles(win)
    assert marks is not None and marks.any()
    xs = (np.nonzero(marks)[1] + 0.5) * RES
    assert xs.min() > pose.x + cfg.limits.robot_radius - RES
    keep = layer.keep_out(win)
    assert keep is not None
    dist = distance_transform(marks, max_dist=20.0) * RES  # [m]
    reach = cfg.limits.robot_radius + cfg.nav.costmap.lethal_padding
    assert keep[dist < reach - 1e-6].all() and not keep[dist > reach + 1e-6].any()
    before = int(marks.sum())
    cm.clear_under(Pose2D(float(xs.mean()), 2.0, 0.0), cfg.limits.robot_radius)
    assert layer.marks is not None and 0 < int(layer.marks.sum()) < before


def test_inflation_layer_is_the_cost_rule() -> None:
    """Its cost is inflation_cost's; a tight window keeps half a cell less and blocks
    unknown cells."""
    params = InflationParams.from_config(Config())
    layer = InflationLayer(params)
    obstacles = np.zeros((40, 40), bool)
    obstacles[20, 5:35] = True
    unknown = np.zeros_like(obstacles)
    unknown[:3] = True
    win = Window(0, 40, 0, 40, RES, (0.0, 0.0))
    direct = inflation_cost(obstacles, unknown, RES, params)
    assert np.array_equal(layer.cost(obstacles, unknown, win), direct)
    tight = Window(0, 40, 0, 40, RES, (0.0, 0.0), tight=True)
    tcost = layer.cost(obstacles, unknown, tight)
    assert np.isinf(tcost[unknown]).all() and np.isfinite(direct[unknown]).any()
    assert layer.window_params(tight).robot_radius == params.robot_radius - 0.5 * RES
    assert np.isfinite(tcost).sum() > np.isfinite(np.where(unknown, np.inf, direct)).sum()


def test_layer_settings_come_from_the_config() -> None:
    """A changed config key reaches its layer; the defaults are the config's."""
    cfg = Config()
    assert InflationParams() == InflationParams.from_config(cfg)
    assert Costmap().inflation == InflationParams.from_config(cfg)
    assert BumperParams.from_config(cfg).halfwidth == cfg.nav.costmap.bump_mark_halfwidth
    other = with_overrides(
        cfg, {"nav.costmap.obstacle_memory": 2.5, "nav.costmap.bump_mark_depth": 0.2}
    )
    cm = Costmap(other)
    assert cm.memory_layer.params.obstacle_memory == 2.5
    assert cm.bumper.params.depth == 0.2


# ------------------------------------------------------------------ the combining rule
def test_obstacles_of_every_layer_are_combined_and_inflated() -> None:
    """A user layer's obstacle cells join the master's: not free, lethal around them by
    the footprint rule, exactly as if the map had shown them."""
    grid = _room()
    cm = Costmap()
    cm.add_layer(Square(38, 42, 38, 42))
    cm.update(grid)
    view = cm.crop(Pose2D(1.0, 1.0, 0.0))
    assert view is not None
    r, c = view.to_cell(2.0, 2.0)
    assert view.obstacles[r, c] and not view.free[r, c]
    data = grid.data.copy()
    data[38:42, 38:42] = 100
    plain = Costmap()
    plain.update(OccupancyGrid(Header(), grid.info, data))
    ref = plain.crop(Pose2D(1.0, 1.0, 0.0))
    assert ref is not None
    assert np.array_equal(view.obstacles, ref.obstacles)
    assert np.array_equal(view.cost, ref.cost)


def test_keep_out_cells_are_lethal_and_not_inflated() -> None:
    """A keep-out cell is lethal after the inflation; its neighbours keep their cost."""
    grid = _room()
    base = Costmap()
    base.update(grid)
    cm = Costmap(layers=[Square(40, 41, 40, 41, keep_out=True)])
    cm.update(grid)
    a, b = base.crop(Pose2D(1.0, 1.0, 0.0)), cm.crop(Pose2D(1.0, 1.0, 0.0))
    assert a is not None and b is not None
    r, c = b.to_cell(2.025, 2.025)
    assert math.isinf(b.cost[r, c]) and math.isfinite(a.cost[r, c])
    changed = np.argwhere(a.cost != b.cost)
    assert changed.tolist() == [[r, c]]
    assert not b.obstacles[r, c]


def test_crop_is_the_layers_combined_by_the_rule() -> None:
    """The map's occupied cells, the memory and the bump marks ORed, inflated, then the
    bump marks' keep-out zone lethal: computed by hand from the layers."""
    cfg = Config()
    cm = Costmap(cfg)
    grid = _room()
    cm.update(grid)
    data = grid.data.copy()
    data[30, 30] = 100
    cm.update(OccupancyGrid(Header(), grid.info, data))
    data[30, 30] = 30  # remembered, no longer occupied in the map
    cm.update(OccupancyGrid(Header(), grid.info, data))
    cm.mark_bump(Pose2D(2.5, 2.5, 0.0), BumperEvent(Bumper.LEFT, BumperState.PRESSED), 0.178)
    view = cm.crop(Pose2D(1.0, 1.0, 0.0))
    assert view is not None and view.r0 == 0 and view.c0 == 0
    occ = data >= 65
    assert cm.memory is not None and cm.bump_marks is not None
    obstacles = occ | cm.memory | cm.bump_marks
    assert obstacles[30, 30] and not occ[30, 30]
    assert np.array_equal(view.obstacles, obstacles)
    free = (data >= 0) & (data < 20)
    cost = inflation_cost(obstacles, ~(occ | free), RES, cm.inflation)
    keep = (cm.inflation.robot_radius + cm.inflation.lethal_padding) / RES
    cost[distance_transform(cm.bump_marks, max_dist=keep + 1.0) < keep] = np.inf
    assert np.array_equal(view.cost, cost)


def test_add_layer_refuses_what_is_not_a_layer() -> None:
    with pytest.raises(TypeError, match="subclass Layer"):
        Costmap().add_layer(object())  # type: ignore[arg-type]


def test_an_added_layer_sees_the_current_map_and_every_later_one() -> None:
    cm = Costmap()
    cm.update(_room())
    layer = Square(0, 1, 0, 1)
    cm.add_layer(layer)
    cm.update(_room())
    assert layer.updates == 2


# ------------------------------------------------------------------ a user's layer
def _plan(
    nav: Navigator, grid: OccupancyGrid, start: Pose2D, goal: tuple[float, float]
) -> np.ndarray:
    odom = Odometry(pose=Pose(Point(start.x, start.y, 0.0), Quaternion.from_yaw(start.theta)))
    nav.go_to(*goal)
    nav.step(Observation(0.0, None, (), odom, grid))
    assert nav.status == "active"
    return nav.path


def _box_distance(path: np.ndarray, box: tuple[float, float, float, float]) -> np.ndarray:
    x0, y0, x1, y1 = box
    dx = np.maximum(np.maximum(x0 - path[:, 0], path[:, 0] - x1), 0.0)
    dy = np.maximum(np.maximum(y0 - path[:, 1], path[:, 1] - y1), 0.0)
    return np.hypot(dx, dy)  # [m] 0 inside


@pytest.mark.parametrize("how", ["constructor", "add_layer"])
def test_a_users_keep_out_layer_changes_the_navigators_plans(how: str) -> None:
    """Across a free room: the plan crosses the zone without the example's layer, and keeps
    the base out of it (its radius, less half a cell) with it."""
    example = _example()
    box = (1.8, 0.8, 2.2, 3.2)  # [m] a bar across the straight way, open at both ends
    grid, start, goal = _room(), Pose2D(1.0, 2.0, 0.0), (3.0, 2.0)
    plain = _plan(Navigator(Config()), grid, start, goal)
    assert len(plain) and (_box_distance(plain, box) == 0.0).any()
    layer = example.KeepOutLayer(*box)
    if how == "constructor":
        nav = Navigator(Config(), layers=[layer])
    else:
        nav = Navigator(Config())
        nav.costmap.add_layer(layer)
    path = _plan(nav, grid, start, goal)
    assert len(path) and math.hypot(*(path[-1] - goal)) < 0.2
    radius = Config().limits.robot_radius
    assert _box_distance(path, box).min() >= radius - 0.5 * RES
    assert path[:, 1].max() > 3.2 or path[:, 1].min() < 0.8  # around an end of the bar


def test_keep_out_layer_refuses_an_empty_zone() -> None:
    with pytest.raises(ValueError, match="keep-out zone"):
        _example().KeepOutLayer(1.0, 0.0, 1.0, 2.0)


def test_a_layer_observes_each_tick_after_the_map() -> None:
    """Navigator.step hands a layer the tick's stamp, pose and bumper events, after the
    tick's map reached its update."""
    seen: list[tuple[str, object]] = []

    class Recorder(Layer):
        def update(self, grid: OccupancyGrid) -> None:
            seen.append(("update", grid))

        def observe(self, stamp: float, pose: Pose2D, events: tuple[BumperEvent, ...]) -> None:
            seen.append(("observe", (stamp, pose.x, events)))

    nav = Navigator(Config(), layers=[Recorder()])
    grid = _room()
    event = BumperEvent(Bumper.LEFT, BumperState.PRESSED)
    odom = Odometry(pose=Pose(Point(1.5, 2.0, 0.0), Quaternion.from_yaw(0.0)))
    nav.step(Observation(0.3, None, (event,), odom, grid))
    assert [kind for kind, _ in seen] == ["update", "observe"]
    assert seen[0][1] is grid and seen[1][1] == (0.3, 1.5, (event,))
