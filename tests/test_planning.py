"""Grid planning: inflation, distance transform, costmap, wavefront, A*, smoothing."""

import heapq
import math
from itertools import pairwise

import numpy as np
import pytest

from tb_explore.core.planning import (
    AStarGrid,
    astar,
    costmap,
    distance_transform,
    grow4,
    line_of_sight,
    path_cost,
    path_length,
    smooth_path,
    wavefront_distance,
)


def dijkstra(passable: np.ndarray, start: tuple[int, int], cut: bool = True) -> np.ndarray:
    """Reference 8-connected shortest path lengths (plain heapq Dijkstra).

    ``cut=False`` forbids diagonal moves past a blocked orthogonal neighbour.
    """
    h, w = passable.shape
    dist = np.full((h, w), np.inf)
    dist[start] = 0.0
    heap = [(0.0, start)]
    while heap:
        d, (r, c) = heapq.heappop(heap)
        if d > dist[r, c]:
            continue
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                rr, cc = r + dr, c + dc
                if (dr or dc) and 0 <= rr < h and 0 <= cc < w and passable[rr, cc]:
                    if dr and dc and not cut and not (passable[r, cc] and passable[rr, c]):
                        continue
                    nd = d + (math.sqrt(2) if dr and dc else 1.0)
                    if nd < dist[rr, cc]:
                        dist[rr, cc] = nd
                        heapq.heappush(heap, (nd, (rr, cc)))
    return dist


def test_distance_transform_exact_within_cap() -> None:
    """The EDT matches brute force, capped at max_dist."""
    rng = np.random.default_rng(1)
    obs = rng.random((30, 40)) < 0.02
    obs[0, 0] = True
    rr, cc = np.mgrid[0:30, 0:40]
    orr, occ = np.nonzero(obs)
    brute = np.sqrt(
        ((rr[..., None] - orr) ** 2 + (cc[..., None] - occ) ** 2).min(axis=-1).astype(float)
    )
    assert distance_transform(obs) == pytest.approx(brute)
    assert distance_transform(obs, 5.0) == pytest.approx(np.minimum(brute, 5.0))
    assert (distance_transform(np.zeros((3, 3), bool), 4.0) == 4.0).all()


def test_costmap_zones() -> None:
    """Lethal inside the robot radius, inscribed cost in the margin, penalty beyond."""
    occ = np.zeros((1, 30), bool)
    occ[0, 0] = True
    unk = np.zeros_like(occ)
    unk[0, 25:] = True
    cost = costmap(occ, unk, robot_radius_cells=3.5, margin_cells=1.5, falloff_cells=4.0)
    row = cost[0]
    assert np.isinf(row[:4]).all()  # d = 0..3 < 3.5
    assert (row[4] == 20.0) and np.isfinite(row[4])  # 3.5 <= d < 5
    assert row[5] > row[7] > row[9] >= 1.0  # falling penalty
    assert row[12] == 1.0
    assert row[26] == 3.0  # unknown: 1 + unknown_cost
    blocked = costmap(occ, unk, robot_radius_cells=3.5, margin_cells=1.5, unknown_cost=None)
    assert np.isinf(blocked[0, 25:]).all()


def maze() -> np.ndarray:
    """A 40x40 passable grid with three staggered walls."""
    p = np.ones((40, 40), bool)
    p[10, :32] = False
    p[20, 8:] = False
    p[30, :32] = False
    p[25:, 35] = False
    return p


@pytest.mark.parametrize("cut", [False, True])
@pytest.mark.parametrize("start", [(0, 0), (15, 20), (39, 39)])
def test_wavefront_matches_dijkstra(start: tuple[int, int], cut: bool) -> None:
    """The sweep wavefront equals a Dijkstra reference with or without corner cutting;
    unreachable cells are inf."""
    p = maze()
    p[36:, 36:] = False
    p[38, 38] = True  # an enclosed pocket
    if not p[start]:
        p[start] = True
    d = wavefront_distance(p, start, corner_cutting=cut)
    ref = dijkstra(p, start, cut=cut)
    assert (np.isinf(d) == np.isinf(ref)).all()
    fin = np.isfinite(ref)
    assert np.abs(d[fin] - ref[fin]).max() < 1e-6


def test_wavefront_does_not_squeeze_past_corners_like_astar() -> None:
    """Two cells touching only at a corner: A* cannot pass, so neither does the wavefront
    (by default); with corner cutting it does."""
    p = np.zeros((5, 5), bool)
    p[:2, :2] = True
    p[2:, 2:] = True  # (1, 1) and (2, 2) meet diagonally between blocked (1, 2), (2, 1)
    assert np.isinf(wavefront_distance(p, (0, 0))[4, 4])
    assert astar(np.where(p, 1.0, np.inf), (0, 0), (4, 4)) is None
    cut = wavefront_distance(p, (0, 0), corner_cutting=True)
    assert cut[4, 4] == pytest.approx(4 * math.sqrt(2))


def test_wavefront_blocked_start_and_several_starts() -> None:
    """An impassable start reaches nothing; several starts give each cell the distance of
    the nearest (the minimum of their single-start wavefronts)."""
    p = maze()
    assert np.isinf(wavefront_distance(p, (10, 5))).all()
    a, b = (0, 0), (39, 0)
    both = wavefront_distance(p, [a, b])
    want = np.minimum(wavefront_distance(p, a), wavefront_distance(p, b))
    np.testing.assert_array_equal(both, want)


def test_astar_around_wall_and_blocked() -> None:
    """A* finds the optimal detour around walls and None when the goal is walled off."""
    p = maze()
    cost = np.where(p, 1.0, np.inf)
    path = astar(cost, (0, 0), (39, 0))
    assert path is not None
    assert path[0] == (0, 0) and path[-1] == (39, 0)
    assert all(p[r, c] for r, c in path)
    for (r0, c0), (r1, c1) in pairwise(path):
        assert max(abs(r1 - r0), abs(c1 - c0)) == 1
    ref = dijkstra(p, (0, 0), cut=False)[39, 0]
    assert path_cost(cost, path) == pytest.approx(ref, abs=1e-6)
    closed = cost.copy()
    closed[0:2, 37:] = np.inf
    closed[2, 37:] = np.inf  # a wall round the top-right corner
    closed[0, 39] = 1.0
    assert astar(closed, (0, 0), (0, 39)) is None
    assert astar(cost, (0, 0), (10, 5)) is None  # goal inside a wall


def test_astar_unknown_option_and_no_corner_cutting() -> None:
    """allow_unknown=False blocks unknown cells; diagonals never squeeze past corners."""
    cost = np.ones((5, 5))
    unknown = np.zeros((5, 5), bool)
    unknown[:, 2] = True
    assert astar(cost, (2, 0), (2, 4), unknown=unknown, allow_unknown=True) is not None
    assert astar(cost, (2, 0), (2, 4), unknown=unknown, allow_unknown=False) is None
    c2 = np.ones((2, 2))
    c2[0, 1] = c2[1, 0] = np.inf
    assert astar(c2, (0, 0), (1, 1)) is None


def test_astar_speed_open_320() -> None:
    """A 320x320 open-space diagonal plan returns a straight-ish path."""
    cost = np.ones((320, 320))
    path = astar(cost, (10, 10), (300, 300))
    assert path is not None
    assert path_length(path) == pytest.approx(290 * math.sqrt(2), rel=1e-6)


def test_smooth_path_shortcuts_without_cutting_walls() -> None:
    """Smoothing keeps the endpoints, shortens the path and never crosses a wall."""
    p = maze()
    cost = np.where(p, 1.0, np.inf)
    path = astar(cost, (0, 0), (39, 0))
    sm = smooth_path(cost, path)
    assert sm[0] == path[0] and sm[-1] == path[-1]
    assert len(sm) < len(path) // 4
    assert path_length(sm) <= path_length(path) + 1e-9
    for a, b in pairwise(sm):
        assert line_of_sight(cost, a, b, 1.0)
    head = smooth_path(cost, path, horizon=10)
    assert head[-len(path) + 10 :] == path[10:]


def test_wavefront_random_grids_match_dijkstra() -> None:
    """Random grids, several sources, blocked borders and single rows/columns: the sweeps
    (both directions, log-step running minima) equal the Dijkstra reference."""
    rng = np.random.default_rng(11)
    for trial in range(40):
        h, w = (int(v) for v in rng.integers(1, 25, 2))
        p = rng.random((h, w)) < rng.uniform(0.3, 0.9)
        starts = np.argwhere(p)
        if starts.size == 0:
            continue
        s = tuple(int(v) for v in starts[rng.integers(len(starts))])
        for cut in (False, True):
            d = wavefront_distance(p, s, corner_cutting=cut)
            ref = dijkstra(p, s, cut=cut)
            assert (np.isinf(d) == np.isinf(ref)).all(), (trial, cut)
            fin = np.isfinite(ref)
            assert np.abs(d[fin] - ref[fin]).max() < 1e-6, (trial, cut)


def test_prepared_astar_grid_answers_like_fresh_astar() -> None:
    """Many queries on one prepared grid give exactly the paths of separate A* calls,
    also from a start inside a blocked cell (allowed, and not left open afterwards)."""
    rng = np.random.default_rng(9)
    occ = rng.random((35, 35)) < 0.07
    unknown = rng.random((35, 35)) < 0.1
    cost = costmap(occ, unknown, robot_radius_cells=1.2, margin_cells=1.0, unknown_cost=4.0)
    grid = AStarGrid(cost)
    blocked_start = tuple(int(v) for v in np.argwhere(np.isinf(cost))[0])
    pairs = [(blocked_start, tuple(int(v) for v in rng.integers(0, 35, 2))) for _ in range(5)]
    for _ in range(25):
        a, b = (tuple(int(v) for v in rng.integers(0, 35, 2)) for _ in range(2))
        pairs.append((a, b))
    for start, goal in pairs:
        assert grid.path(start, goal, max_expansions=5000) == astar(
            cost, start, goal, max_expansions=5000
        )
    assert grid.path((0, 0), blocked_start) is None  # the blocked start was restored


def reference_astar(cost: np.ndarray, start: tuple[int, int], goal: tuple[int, int]):
    """Plain heapq A* with the planner's rules (octile heuristic, (f, g, cell) order,
    no corner cutting, start always allowed): the compiled kernel must match it exactly."""
    h, w = cost.shape
    inf = math.inf
    sqrt2 = math.sqrt(2.0)
    k = sqrt2 - 2.0

    def c(r: int, col: int) -> float:
        if (r, col) == start:
            return 1.0 if not math.isfinite(cost[start]) else float(cost[start])
        return float(cost[r, col]) if 0 <= r < h and 0 <= col < w else inf

    if not math.isfinite(cost[goal]):
        return None
    if start == goal:
        return [start]
    # cell ids are the kernel's padded flat indices, so equal (f, g) ties break alike
    wp = w + 2

    def cid(r: int, col: int) -> int:
        return (r + 1) * wp + col + 1

    best = {start: 0.0}
    parent: dict[tuple[int, int], tuple[int, int]] = {}
    heap = [(0.0, 0.0, cid(*start), start)]
    while heap:
        _, g, _, node = heapq.heappop(heap)
        if node == goal:
            break
        if g > best.get(node, inf):
            continue
        r, col = node
        moves = [((r, col + 1), 1.0, ()), ((r, col - 1), 1.0, ()), ((r + 1, col), 1.0, ())]
        moves.append(((r - 1, col), 1.0, ()))
        for dr, dc in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
            moves.append(((r + dr, col + dc), sqrt2, ((r, col + dc), (r + dr, col))))
        for nb, step, sides in moves:
            cn = c(*nb)
            if cn == inf or any(c(*sd) == inf for sd in sides):
                continue
            ng = g + (cn if step == 1.0 else sqrt2 * cn)
            if ng < best.get(nb, inf):
                best[nb] = ng
                parent[nb] = node
                ddr, ddc = abs(nb[0] - goal[0]), abs(nb[1] - goal[1])
                f = ng + ddr + ddc + k * min(ddr, ddc)
                heapq.heappush(heap, (f, ng, cid(*nb), nb))
    else:
        return None
    path = [goal]
    while path[-1] != start:
        path.append(parent[path[-1]])
    return path[::-1]


def test_compiled_astar_matches_reference_exactly() -> None:
    """Same paths as a plain heapq A*, ties included (rounded costs make many)."""
    rng = np.random.default_rng(4)
    for trial in range(60):
        h, w = (int(v) for v in rng.integers(8, 45, 2))
        occ = rng.random((h, w)) < rng.uniform(0.0, 0.1)
        unknown = rng.random((h, w)) < 0.3
        cost = costmap(occ, unknown, robot_radius_cells=1.5, margin_cells=1.0)
        if trial % 2:
            cost = np.round(cost)
        grid = AStarGrid(cost)
        for _ in range(4):
            start, goal = (
                tuple(int(v) for v in (rng.integers(0, h), rng.integers(0, w))) for _ in range(2)
            )
            assert grid.path(start, goal) == reference_astar(cost, start, goal), trial


def test_grow4_adds_the_four_axis_neighbours_only():
    m = np.zeros((5, 5), bool)
    m[2, 2] = True
    grown = grow4(m)
    assert grown.sum() == 5 and grown[1, 2] and grown[3, 2] and grown[2, 1] and grown[2, 3]
    assert not grown[1, 1]


def test_wavefront_on_an_open_floor_is_the_octile_distance() -> None:
    """300 x 300 free cells (a queue of thousands of cells): every distance is the octile
    distance from the start, and the cells beyond a wall are reached around it."""
    p = np.ones((300, 300), bool)
    d = wavefront_distance(p, (150, 40))
    rr, cc = np.mgrid[0:300, 0:300]
    dr, dc = np.abs(rr - 150), np.abs(cc - 40)
    octile = np.maximum(dr, dc) + (math.sqrt(2) - 1) * np.minimum(dr, dc)
    assert np.abs(d - octile).max() < 1e-9
    p[:290, 100] = False  # a wall with a gap at the bottom
    around = wavefront_distance(p, (0, 99))
    # down 290 to the gap's row, 2 across it (no diagonal past the wall's end), up 290
    assert around[0, 101] == 582.0
