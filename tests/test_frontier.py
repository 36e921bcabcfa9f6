"""Frontier search on hand-drawn grids."""

import numpy as np
import pytest

from tb_explore.core.frontier import find_frontiers, frontier_search, label_components


def parse(rows: list[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """'.' free, '#' occupied, '?' unknown; the first string is the TOP row (highest y)."""
    a = np.array([list(r) for r in rows[::-1]])
    return a == ".", a == "#", a == "?"


ROOM_WITH_GAP = [
    "??????????",
    "##??######",
    "#........#",
    "#........#",
    "#........#",
    "#........#",
    "##########",
]


def test_known_frontier_found_with_goal_next_to_it() -> None:
    """A gap in the top wall is one frontier; its goal is a reached cell beside it."""
    free, occ, unk = parse(ROOM_WITH_GAP)
    fs = frontier_search(free, unk, (2, 4), min_size_cells=1)
    assert len(fs.frontiers) == 1
    f = fs.frontiers[0]
    assert sorted(map(tuple, f.cells.tolist())) == [(5, 2), (5, 3)]
    assert f.size == 2
    assert f.centroid == pytest.approx((5.0, 2.5))
    assert free[f.goal_cell] and np.isfinite(fs.distance[f.goal_cell])
    assert f.distance == pytest.approx(fs.distance[f.goal_cell])
    assert f.goal_cell == (2, 4)  # the robot is within goal_radius (6) already
    assert f.middle_cell in [(4, 2), (4, 3)]
    assert fs.start == (2, 4)
    tight = frontier_search(free, unk, (2, 4), min_size_cells=1, goal_radius=1).frontiers[0]
    assert tight.goal_cell in [(4, 2), (4, 3)]
    assert tight.distance == pytest.approx(1 + 2**0.5)


def test_size_filter() -> None:
    """Frontiers smaller than min_size_cells are dropped."""
    free, occ, unk = parse(ROOM_WITH_GAP)
    assert len(find_frontiers(free, unk, (2, 4), min_size_cells=2)) == 1
    assert find_frontiers(free, unk, (2, 4), min_size_cells=3) == []


def test_unreachable_frontier_behind_wall_not_reported() -> None:
    """Free space seen behind a wall, next to unknown, yields no frontier."""
    rows = [
        "????????????",
        "?.....#?????",
        "#.....#.....",
        "#.....#.....",
        "#######.....",
    ]
    free, occ, unk = parse(rows)
    fs = frontier_search(free, unk, (2, 2), min_size_cells=1)
    for f in fs.frontiers:
        assert (f.cells[:, 1] <= 6).all()  # only the robot's side of the wall
    assert np.isinf(fs.distance[2, 9])
    assert len(fs.frontiers) >= 1


def test_frontier_seen_through_a_door_gets_its_goal_on_its_own_side() -> None:
    """A room seen through a far door: its frontier lies just behind a thin wall from the
    robot's room, but its goal is a cell of the room, reached through the door, never a
    cell on the near side of the wall (where the robot would only look at the wall)."""
    rows = [
        "??????........",
        "??????........",
        "..............",
        "..............",
        "##########...#",
        "..............",
        "..............",
        "..............",
    ]
    free, occ, unk = parse(rows)
    fs = frontier_search(free, unk, (1, 2), min_size_cells=1, goal_radius=4)
    assert len(fs.frontiers) == 1
    f = fs.frontiers[0]
    for cell in (f.goal_cell, f.middle_cell):
        assert cell[0] > 3  # above the wall (row 3), in the frontier's room
        assert np.isfinite(fs.distance[cell])
    # the same frontier without the door: nothing on the robot's side may stand for it
    free[3, 10:13] = False
    assert frontier_search(free, unk, (1, 2), min_size_cells=1, goal_radius=4).frontiers == []


def test_passable_restriction_keeps_doorway_size() -> None:
    """A doorway counts at its full width although only its middle is passable."""
    rows = [
        "????????????",
        "###......###",
        "#..........#",
        "#..........#",
        "#..........#",
        "############",
    ]
    free, occ, unk = parse(rows)
    passable = free.copy()
    passable[3, 3] = passable[3, 4] = passable[3, 7] = passable[3, 8] = False  # door jambs
    passable[4, :] = False
    passable[4, 5:7] = True
    fs = frontier_search(free, unk, (1, 5), min_size_cells=6, passable=passable, goal_radius=2)
    assert len(fs.frontiers) == 1
    assert fs.frontiers[0].size == 6
    assert passable[fs.frontiers[0].goal_cell]
    # but if no reached cell is within goal_radius, the frontier is not reachable
    passable[3:, :] = False
    assert frontier_search(free, unk, (1, 5), 1, passable=passable, goal_radius=2).frontiers == []


def test_closed_room_has_no_frontier() -> None:
    """A closed, fully known room has no frontier."""
    rows = ["??????", "######", "#....#", "#....#", "######", "??????"]
    free, occ, unk = parse(rows)
    assert find_frontiers(free, unk, (2, 2), min_size_cells=1) == []


def test_robot_off_passable_starts_from_nearest_cell() -> None:
    """A robot on an unknown cell still searches from the nearest free cell."""
    free, occ, unk = parse(ROOM_WITH_GAP)
    fs = frontier_search(free, unk, (6, 8), min_size_cells=1)  # robot on unknown
    assert fs.start is not None and free[fs.start]
    assert len(fs.frontiers) == 1
    none = frontier_search(free, unk, (6, 8), min_size_cells=1, start_radius=0)
    assert none.start is None and none.frontiers == []


def test_frontiers_sorted_by_distance() -> None:
    """Two gaps: the nearer one comes first."""
    rows = [
        "??????????????????",
        "#??#############??",
        "#................#",
        "##################",
    ]
    free, occ, unk = parse(rows)
    fs = frontier_search(free, unk, (1, 2), min_size_cells=1)
    assert len(fs.frontiers) == 2
    assert fs.frontiers[0].distance < fs.frontiers[1].distance
    assert fs.frontiers[0].centroid[1] < 5


def test_label_components_matches_flood_fill() -> None:
    """Component labelling equals a plain flood fill on a random mask."""
    rng = np.random.default_rng(0)
    m = rng.random((40, 50)) < 0.35
    lab, n = label_components(m, 8)
    ref = np.full(m.shape, -1)
    k = 0
    for r in range(m.shape[0]):
        for c in range(m.shape[1]):
            if m[r, c] and ref[r, c] < 0:
                stack = [(r, c)]
                ref[r, c] = k
                while stack:
                    a, b = stack.pop()
                    for da in (-1, 0, 1):
                        for db in (-1, 0, 1):
                            x, y = a + da, b + db
                            if 0 <= x < 40 and 0 <= y < 50 and m[x, y] and ref[x, y] < 0:
                                ref[x, y] = k
                                stack.append((x, y))
                k += 1
    assert n == k
    assert (lab == ref).all()
    lab4, n4 = label_components(np.eye(3, dtype=bool), 4)
    assert n4 == 3 and label_components(np.eye(3, dtype=bool), 8)[1] == 1
