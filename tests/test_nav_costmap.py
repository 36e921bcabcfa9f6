"""The navigation costmap's layers on hand-drawn grids, through its public functions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tb_explore.control.nav import Costmap, InflationParams, inflation_cost
from tb_explore.msgs import (
    Bumper,
    BumperEvent,
    BumperState,
    Header,
    MapMetaData,
    OccupancyGrid,
    Pose2D,
)


def grid_of(data: np.ndarray, res: float = 0.05, origin=(0.0, 0.0)) -> OccupancyGrid:
    h, w = data.shape
    info = MapMetaData(res, w, h, Pose2D(origin[0], origin[1], 0.0))
    return OccupancyGrid(Header(), info, np.asarray(data, np.int8))


def room(n: int = 40) -> np.ndarray:
    """A known n x n room: walls (100) on the border, free (0) inside."""
    data = np.zeros((n, n), np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    return data


def test_thresholds_come_from_the_mapper_probabilities() -> None:
    """Occupied at >= 100 * occupied_threshold, free below 100 * free_threshold."""
    data = np.full((10, 10), 50, np.int8)
    data[5, 5] = 64
    data[5, 6] = 65
    data[2, 2] = 19
    data[2, 3] = 20
    for occ_thr, free_thr, occupied, free in (
        (0.65, 0.196, {(5, 6)}, {(2, 2)}),
        (0.60, 0.25, {(5, 5), (5, 6)}, {(2, 2), (2, 3)}),
    ):
        cm = Costmap(occupied_threshold=occ_thr, free_threshold=free_thr)
        cm.update(grid_of(data))
        view = cm.crop(Pose2D(0.25, 0.25, 0.0))
        assert view is not None
        assert set(zip(*np.nonzero(view.obstacles), strict=True)) == occupied
        assert set(zip(*np.nonzero(view.free), strict=True)) == free


def test_obstacle_memory_keeps_a_wall_that_turns_unknown() -> None:
    """A cell once occupied stays an obstacle while unknown, is forgotten once clearly free."""
    cm = Costmap(obstacle_memory=1.0)
    data = room()
    cm.update(grid_of(data))
    data2 = data.copy()
    data2[0, 10] = -1  # the wall cell is no longer seen
    data2[0, 11] = 0  # and this one reads free
    cm.update(grid_of(data2))
    assert cm.memory is not None
    assert cm.memory[0, 10] and not cm.memory[0, 11]


def test_cell_world_round_trip_uses_the_grid_resolution_and_origin() -> None:
    """cell() and world() follow the grid's own resolution and origin (not 0.05 m)."""
    cm = Costmap()
    cm.update(grid_of(room(), res=0.1, origin=(-2.0, 1.0)))
    assert cm.cell(-2.0 + 0.35, 1.0 + 0.72) == (7, 3)
    assert cm.world(7, 3) == pytest.approx((-2.0 + 0.35, 1.0 + 0.75))


def test_inflation_is_lethal_only_where_the_base_touches() -> None:
    """Lethal where no point of a cell keeps the base off the face (half a cell in front of
    the obstacle's centre: 0.2 + 0.025 m), expensive just beyond, cheapest far away."""
    obstacles = np.zeros((41, 41), bool)
    obstacles[20, 20] = True
    params = InflationParams(robot_radius=0.2, lethal_padding=0.05, inflation_margin=0.1)
    cost = inflation_cost(obstacles, np.zeros_like(obstacles), 0.05, params)
    assert math.isinf(cost[20, 23])  # 0.15 m: even the cell's far corner is 0.177 m away
    assert cost[20, 24] == 20.0  # 0.20 m: its far edge keeps 0.225 m
    assert cost[20, 26] > cost[20, 40] == 1.0


def test_tight_crop_keeps_half_a_cell_less() -> None:
    """A tight view assumes the faces on the obstacle cells' centres: its radius is half a
    cell less and cells the normal view blocks pass."""
    cm = Costmap()
    data = room()
    data[10, 30] = 100  # a pillar: beside it some cells pass only with the faces on centres
    cm.update(grid_of(data))
    normal = cm.crop(Pose2D(1.0, 1.0, 0.0))
    tight = cm.crop(Pose2D(1.0, 1.0, 0.0), tight=True)
    assert normal is not None and tight is not None
    assert tight.tight and not normal.tight
    assert tight.robot_radius == pytest.approx(normal.robot_radius - 0.025)
    assert (
        tight.passable >= normal.passable
    ).all() and tight.passable.sum() > normal.passable.sum()


def test_cost_rule_is_replaceable() -> None:
    """Costmap.cost_rule decides the crop's cost (the one place inflation is defined)."""
    cm = Costmap()
    cm.cost_rule = lambda obstacles, unknown, res, params: np.where(obstacles, np.inf, 7.0)
    cm.update(grid_of(room()))
    view = cm.crop(Pose2D(1.0, 1.0, 0.0))
    assert view is not None
    assert set(np.unique(view.cost[view.free])) == {7.0}


def test_bump_mark_is_a_short_wall_ahead_and_is_cleared_under_the_base() -> None:
    """A centre hit marks cells ahead of the bumper, not the map; cells under the base are
    cleared again."""
    cm = Costmap(bump_halfwidth=0.2, bump_depth=0.1)
    grid = grid_of(room(60))
    cm.update(grid)
    before = grid.data.copy()
    pose = Pose2D(1.0, 1.5, 0.0)
    hit = BumperEvent(Bumper.CENTER, BumperState.PRESSED, 0.0, contact=(0.178, 0.0))
    cm.mark_bump(pose, hit, 0.178)
    assert cm.bump_marks is not None and np.array_equal(grid.data, before)
    rr, cc = np.nonzero(cm.bump_marks)
    xs, ys = (cc + 0.5) * 0.05, (rr + 0.5) * 0.05
    assert xs.min() >= pose.x + 0.178 - 1e-9
    assert 0.35 <= ys.max() - ys.min() <= 0.5
    view = cm.crop(Pose2D(0.5, 0.5, 0.0))
    assert view is not None and view.obstacles[rr - view.r0, cc - view.c0].all()
    n_before = int(cm.bump_marks.sum())
    on = Pose2D(pose.x + 0.25, pose.y, 0.0)  # the robot moved onto the mark
    cm.clear_under(on, 0.178)
    rr, cc = np.nonzero(cm.bump_marks)
    d = np.hypot((cc + 0.5) * 0.05 - on.x, (rr + 0.5) * 0.05 - on.y)
    assert 0 < rr.size < n_before and d.min() >= 0.178 - 0.05


def test_a_hit_on_a_mapped_obstacle_is_explained() -> None:
    """``explains``: an occupied cell within 1.5 cells of the hit point shows what the bumper
    met (a door's jamb), the first time only; a hit in free space (a low obstacle) is not
    explained."""
    cm = Costmap()
    data = room(60)
    data[30, 25] = 100  # a jamb's cell, centre (1.275, 1.525)
    cm.update(grid_of(data))
    hit = BumperEvent(Bumper.CENTER, BumperState.PRESSED, 0.0, contact=(0.178, 0.0))
    facing = Pose2D(1.275 - 0.178 - 0.03, 1.525, 0.0)  # contact 3 cm before the centre
    assert cm.explains(facing, hit, 0.178)
    assert not cm.explains(facing, hit, 0.178)  # hit again there: the map's face is off
    assert not cm.explains(Pose2D(1.0, 2.0, math.pi / 2), hit, 0.178)
    fresh = Costmap()
    fresh.update(grid_of(data))
    assert not fresh.explains(Pose2D(facing.x, facing.y + 0.1, 0.0), hit, 0.178)


def test_crop_escapes_when_the_robot_stands_in_the_lethal_zone() -> None:
    """A robot pressed against a wall gets a finite cost at its own cell (it can plan out)."""
    cm = Costmap()
    cm.update(grid_of(room()))
    view = cm.crop(Pose2D(0.12, 1.0, 0.0))  # 0.07 m from the wall cell's far face
    assert view is not None
    assert math.isfinite(view.cost[view.robot])
    assert not view.passable[view.robot] or view.cost[view.robot] > 1.0


def test_path_blocked_and_obstacle_centers() -> None:
    """path_blocked sees an occupied cell within the radius of a point; obstacle_centers
    lists the occupied cells near the robot in world coordinates."""
    data = room()
    data[20, 20] = 100
    cm = Costmap()
    cm.update(grid_of(data, res=0.1))
    # (cell distances at 0.1 m/cell: 0.1 m from the obstacle cell blocks, 0.2 m does not)
    assert cm.path_blocked(np.array([[1.0, 1.0], [2.15, 2.05]]), 0.2)
    assert not cm.path_blocked(np.array([[1.0, 1.0], [2.25, 2.05]]), 0.2)
    assert not cm.path_blocked(np.zeros((0, 2)), 0.2)
    ox, oy = cm.obstacle_centers(Pose2D(2.05, 2.05, 0.0), 2)
    assert list(zip(ox, oy, strict=True)) == [pytest.approx((2.05, 2.05))]


def test_signature_and_known_cells() -> None:
    """signature counts free / occupied / unknown cells within 1 m; known_cells the map's."""
    data = np.full((60, 60), -1, np.int8)
    data[:30] = 0
    data[30, :] = 100
    cm = Costmap()
    cm.update(grid_of(data))
    assert cm.known_cells() == 31 * 60
    free, occ, unknown = cm.signature(1.5, 1.525)  # row 30, the wall row
    assert (free, occ, unknown) == (41 * 20, 41, 41 * 20)


def test_the_escape_leads_away_from_the_obstacle_never_further_in() -> None:
    """``open_escape``: around a robot 3 cells from a wall (lethal), the cells between it and
    the wall stay lethal; those as far from the wall or farther get the escape cost."""
    from tb_explore.control.nav.escape import open_escape

    obstacles = np.zeros((21, 21), bool)
    obstacles[:, 5] = True  # a wall along column 5
    cost = np.full((21, 21), np.inf)
    robot = (10, 8)  # 3 cells east of the wall
    open_escape(cost, obstacles, robot, 5, 40.0)
    assert cost[robot] == 40.0
    assert np.isinf(cost[10, 6]) and np.isinf(cost[10, 7])  # towards the wall
    assert cost[10, 12] == 40.0 and cost[6, 8] == 40.0  # away, and along it
    assert np.isinf(cost[10, 5]) and np.isinf(cost[10, 14])  # the wall; beyond the reach


def test_a_crop_with_a_radius_is_a_window_around_the_robot() -> None:
    """A 30 m known floor: a 5 m radius gives a window of 100 cells or a tile more either
    side of the robot (plus the pad), marked clipped, that stays put while the robot moves
    within a tile; a radius holding the whole known area gives the plain crop, not
    clipped."""
    data = np.zeros((600, 600), np.int8)  # 30 x 30 m known free at 0.05 m
    cm = Costmap()
    cm.update(grid_of(data))
    robot = Pose2D(10.0, 12.0, 0.0)
    whole = cm.crop(robot)
    window = cm.crop(robot, radius=5.0)
    big = cm.crop(robot, radius=40.0)
    assert whole is not None and window is not None and big is not None
    assert not whole.clipped and window.clipped and not big.clipped
    tile, pad = 100 // 8, 12  # [cells]
    for side in (window.robot[0], window.robot[1]):
        assert 100 + pad <= side <= 100 + tile + pad
    for side in (window.shape[0] - window.robot[0], window.shape[1] - window.robot[1]):
        assert 100 + pad < side <= 100 + tile + pad + 1
    here = cm.crop(Pose2D(10.1, 12.1, 0.0), radius=5.0)  # cells 202, 242: within a tile
    moved = cm.crop(Pose2D(10.15, 12.15, 0.0), radius=5.0)
    assert here is not None and moved is not None
    assert (moved.r0, moved.c0, moved.shape) == (here.r0, here.c0, here.shape)
    assert big.shape == whole.shape and (big.r0, big.c0) == (whole.r0, whole.c0)
    np.testing.assert_array_equal(big.cost, whole.cost)
    assert window.to_world(*window.robot) == pytest.approx(whole.to_world(*whole.robot))
