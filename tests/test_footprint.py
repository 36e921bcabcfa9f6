"""The robot's true footprint on hand-drawn grids: doors it fits through, doors it does not,
centre lines through narrow passages and along wide corridors."""

import numpy as np
import pytest

from tb_explore.core.footprint import (
    RefinedPath,
    face_reach,
    find_passages,
    footprint_costmap,
    passable_cells,
    point_clearance,
    refine_path,
    straighten_passages,
    true_runs,
)
from tb_explore.core.planning import astar

RES = 0.05  # [m/cell]
RADIUS = 0.178  # [m] Kobuki base
MARGIN = 0.07  # [m] nav.costmap.inflation_margin
FALLOFF = 0.3  # [m] nav.costmap.wall_falloff
N = 60  # cells: a 3 x 3 m grid


def _centers() -> np.ndarray:
    return (np.arange(N) + 0.5) * RES  # [m] cell centres along either axis


def _door_grid(width: float, x0: float) -> np.ndarray:
    """A closed 3 x 3 m room cut by a 0.1 m wall at y = 1.45..1.55 m with a door from x0 to
    x0 + width [m]: a cell is occupied when its centre lies inside a wall (the mapper's rule)."""
    g = np.zeros((N, N), bool)
    c = _centers()
    rows = (c > 1.45) & (c < 1.55)
    cols = (c < x0) | (c > x0 + width)
    g[np.ix_(rows, cols)] = True
    g[:, 0] = g[:, -1] = g[0, :] = g[-1, :] = True
    return g


def _plan(grid: np.ndarray, start=(10, 30), goal=(50, 30)):
    cost = footprint_costmap(
        grid, None, resolution=RES, robot_radius=RADIUS, margin=MARGIN, falloff=FALLOFF
    )
    return astar(cost, start, goal)


def _door_points(grid, path):
    """Straightened points (x, y) [m] of a path, and which of them pass the door."""
    refined = refine_path(grid, path, resolution=RES, robot_radius=RADIUS, margin=MARGIN)
    passages = find_passages(refined, tolerance=0.25)
    pts, label, spans = straighten_passages(
        grid, refined, passages, resolution=RES, robot_radius=RADIUS, approach=0.3
    )
    x, y = (pts[:, 1] + 0.5) * RES, (pts[:, 0] + 0.5) * RES
    return refined, passages, x, y, label, spans


def test_face_reach_is_radius_plus_half_a_cell():
    """The lethal distance from an occupied centre follows the grid's resolution."""
    assert face_reach(RADIUS, RES) == pytest.approx(0.203)
    assert face_reach(RADIUS, 0.1) == pytest.approx(0.228)


@pytest.mark.parametrize(
    "width, x0",
    [
        (0.40, 1.30),  # faces on cell edges: the centre line lies on one too
        (0.42, 1.31),  # faces inside cells
        (0.42, 1.285),
        (0.44, 1.30),
    ],
)
def test_robot_passes_narrow_doors_keeping_off_both_faces(width, x0):
    """A door the base fits through with 2 cm a side has a plan; its refined points in and
    around the door keep >= 2 cm to both faces and run straight along the door's axis."""
    grid = _door_grid(width, x0)
    path = _plan(grid)
    assert path is not None
    refined, passages, x, y, label, spans = _door_points(grid, path)
    assert refined.feasible
    assert len(passages) == 1 and passages[0].straight
    near = (y > 1.45 - RADIUS) & (y < 1.55 + RADIUS)  # the base overlaps the wall's rows
    assert near.sum() >= 5
    assert (x[near] - x0 - RADIUS).min() >= 0.02
    assert (x0 + width - x[near] - RADIUS).min() >= 0.02
    # the door's stretch is one straight line crossing the wall, beyond the base's reach
    [(a, b)] = spans
    assert label[a] == label[b] == 0
    assert y[a] <= 1.45 - RADIUS and y[b] >= 1.55 + RADIUS
    assert np.ptp(x[a : b + 1]) < 0.002


@pytest.mark.parametrize("width, x0", [(0.45, 1.325), (0.50, 1.27), (0.60, 1.21)])
def test_robot_passes_wider_doors_keeping_off_both_faces(width, x0):
    """Through wider doors the refined path keeps >= 2 cm a side too."""
    grid = _door_grid(width, x0)
    path = _plan(grid)
    assert path is not None
    refined, _, x, y, _, _ = _door_points(grid, path)
    assert refined.feasible
    near = (y > 1.45 - RADIUS) & (y < 1.55 + RADIUS)
    assert (x[near] - x0 - RADIUS).min() >= 0.02
    assert (x0 + width - x[near] - RADIUS).min() >= 0.02


def test_door_center_line_between_cells():
    """Through a 0.40 m door whose centre line runs along cell edges, the straight stretch
    runs on that line, not on either column of cell centres beside it."""
    grid = _door_grid(0.40, 1.30)
    _, _, x, _, label, _ = _door_points(grid, _plan(grid))
    assert x[label == 0] == pytest.approx(1.50, abs=0.002)


@pytest.mark.parametrize("width, x0", [(0.34, 1.30), (0.34, 1.33), (0.30, 1.31), (0.345, 1.302)])
def test_robot_does_not_fit_narrower_doors(width, x0):
    """A door narrower than the base (0.356 m) has no passable cell and no plan."""
    grid = _door_grid(width, x0)
    assert _plan(grid) is None
    door_rows = slice(29, 31)
    assert not passable_cells(grid, RES, RADIUS)[door_rows].any()


def test_wide_corridor_path_keeps_its_center_line():
    """Along a 1.2 m corridor the path keeps to the centre line (within half a cell) and
    its points are not moved (nothing is narrow there)."""
    g = np.zeros((N, N), bool)
    c = _centers()
    g[:, (c < 0.9) | (c > 2.1)] = True  # corridor x = 0.9 .. 2.1 m, centre line x = 1.5 m
    path = _plan(g, start=(3, 23), goal=(56, 36))
    assert path is not None
    rows = np.array([r for r, _ in path])
    cols = np.array([cc for _, cc in path], float)
    mid = (rows > 15) & (rows < 45)
    assert np.abs((cols[mid] + 0.5) * RES - 1.5).max() <= 0.5 * RES + 1e-9
    refined = refine_path(g, path, resolution=RES, robot_radius=RADIUS, margin=MARGIN)
    assert not refined.narrow.any()
    assert np.array_equal(refined.points, np.asarray(path, float))


def test_passable_cells_along_a_wall():
    """Beside a straight wall a cell is passable from 0.20 m (its far edge keeps the base off
    the face half a cell in front of the wall's centres) and blocked at 0.15 m."""
    g = np.zeros((20, 20), bool)
    g[:, 0] = True
    ok = passable_cells(g, RES, RADIUS)
    assert not ok[10, 3] and ok[10, 4] and ok[10, 5]
    # with 3 cm more clearance asked, the 0.20 m column no longer passes
    assert not passable_cells(g, RES, RADIUS, clearance=0.03)[10, 4]


def test_point_clearance_is_exact_off_the_grid():
    """Distances from points between cell centres to the nearest obstacle centre."""
    g = np.zeros((10, 10), bool)
    g[5, 5] = True
    pts = np.array([[5.0, 8.5], [1.5, 5.0], [2.0, 1.0], [9.0, 9.0]])
    d = point_clearance(g, pts, max_cells=4.0)
    assert d == pytest.approx([3.5, 3.5, 4.0, 4.0])  # the last two capped at max_cells


def test_costmap_keeps_margin_and_falloff():
    """Beyond the lethal cells: the inscribed cost within the margin, then a penalty that
    falls to nothing ``falloff`` beyond it; unknown cells add their cost."""
    g = np.zeros((5, 30), bool)
    g[:, 0] = True
    unknown = np.zeros_like(g)
    unknown[:, 25:] = True
    cost = footprint_costmap(
        g, unknown, resolution=RES, robot_radius=RADIUS, margin=MARGIN, falloff=FALLOFF,
        unknown_cost=4.0,
    )  # fmt: skip
    row = cost[2]
    assert np.isinf(row[:4]).all()  # 0 .. 0.15 m from the wall's centres
    assert row[4] == row[5] == 20.0  # 0.20, 0.25 m: within 0.203 + 0.07
    assert 4.0 + 1e-9 > row[6] > row[7] > 1.0  # the falloff beyond 0.273 m
    assert row[12] == 1.0  # 0.60 m: past 0.273 + 0.3
    assert row[26] == 5.0  # unknown


def _pocket_grid() -> np.ndarray:
    """A 0.60 m wide corridor between walls whose occupied centres lie at x = 0.125 and
    0.725 m (faces about 0.55 m apart): the base keeps about 9.7 cm a side on its centre
    line, more than the margin, less than the margin a cell off it."""
    g = np.zeros((N, N), bool)
    g[:, 2] = g[:, 14] = True
    return g


def test_refined_points_keep_their_order_along_a_slanted_path():
    """A path slanting across a corridor is moved towards the centre line across its own
    direction only: the moved points advance monotonically along the path."""
    g = _pocket_grid()
    rows = np.linspace(50.0, 10.0, 81)
    cols = np.linspace(6.0, 10.0, 81)  # 4 cells sideways over 40 cells: off-centre points
    refined = refine_path(
        g, np.stack([rows, cols], axis=1), resolution=RES, robot_radius=RADIUS, margin=MARGIN
    )
    moved = np.abs(refined.points - np.stack([rows, cols], axis=1)).sum(axis=1) > 1e-9
    assert moved.any()  # the off-centre points were narrow and moved
    travel = np.diff(refined.points[:, 0])
    assert (travel < 0.0).all()  # every point still lies further along (rows fall)


def test_passage_axis_points_along_the_travel_even_for_unordered_points():
    """A narrow run whose points came out of order still gets an axis directed the way the
    path travels, spanning all its points."""
    pts = np.array([[40.0, 8.0], [30.0, 8.0], [35.0, 8.0], [28.0, 8.0], [32.0, 8.0], [20.0, 8.0]])
    gap = np.array([0.1, 0.03, 0.03, 0.03, 0.03, 0.1])
    refined = RefinedPath(pts, gap, gap < MARGIN)
    (passage,) = find_passages(refined, tolerance=0.25)
    assert passage.start[0] == pytest.approx(35.0) and passage.end[0] == pytest.approx(28.0)


def test_true_runs_are_first_and_last_indices_of_each_run():
    mask = np.array([1, 1, 0, 1, 0, 0, 1, 1, 1], bool)
    assert true_runs(mask) == [(0, 1), (3, 3), (6, 8)]
    assert true_runs(np.zeros(4, bool)) == [] and true_runs(np.zeros(0, bool)) == []
