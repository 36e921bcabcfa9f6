"""Frontier goal choice (control.explore) on hand-drawn maps, through its public API."""

from __future__ import annotations

import math

import numpy as np

from tb_explore.config import Config, ExploreConfig
from tb_explore.control.explore import (
    NONE,
    OK,
    Blacklist,
    FrontierGoals,
    interior_flags,
)
from tb_explore.control.nav import Costmap
from tb_explore.msgs import Header, MapMetaData, OccupancyGrid, Pose2D

RES = 0.05  # [m/cell]


def room(n: int = 60) -> np.ndarray:
    """A known n x n cell room (walls on the border) inside a larger unknown map."""
    data = np.full((n + 20, n + 20), -1, np.int8)
    data[10 : 10 + n, 10 : 10 + n] = 100
    data[11 : 9 + n, 11 : 9 + n] = 0
    return data


def gap(data: np.ndarray, rows: slice, col: int) -> None:
    data[rows, col] = 0


def chooser(data: np.ndarray, **kw: float) -> tuple[FrontierGoals, Costmap]:
    cm = Costmap()
    h, w = data.shape
    cm.update(OccupancyGrid(Header(), MapMetaData(RES, w, h, Pose2D()), data))
    return FrontierGoals(Config(explore=ExploreConfig(**kw)), cm), cm


def choose(goals: FrontierGoals, cm: Costmap, pose: Pose2D, stamp=0.0, force=True) -> str:
    view = cm.crop(pose)
    assert view is not None
    return goals.choose(view, pose, stamp, force)


def test_gap_in_the_wall_is_the_goal_with_a_dense_path() -> None:
    """One gap onto unknown space: ok, the goal lies at the gap, its path leads there."""
    data = room()
    gap(data, slice(35, 45), 69)  # right wall, x ~ 3.45 m, y 1.75..2.25 m
    goals, cm = chooser(data)
    pose = Pose2D(1.5, 2.0, 0.0)
    assert choose(goals, cm, pose) == OK
    goal = goals.goal
    assert goal is not None and 3.0 < goal.target[0] < 3.5 and 1.7 < goal.target[1] < 2.3
    assert goal.centroid[0] > 3.45
    assert np.hypot(*(goal.path[0] - (1.5, 2.0))) < 0.05  # from the robot's cell
    # the target lies in the gap: the path's end is moved off the faces, by at most a cell
    assert np.hypot(*(goal.path[-1] - goal.target)) <= 0.05 + 1e-9


def test_closed_room_has_no_goal() -> None:
    """A closed, fully known room: none."""
    goals, cm = chooser(room())
    assert choose(goals, cm, Pose2D(1.5, 2.0, 0.0)) == NONE and goals.goal is None


def test_blacklisted_goal_is_skipped_until_the_map_around_it_changes() -> None:
    """Blacklisting the near gap sends the choice to the far one; revealing space behind
    the near gap lifts the entry."""
    data = room()
    gap(data, slice(35, 45), 69)  # near (right)
    gap(data, slice(35, 45), 10)  # far (left)
    goals, cm = chooser(data)
    pose = Pose2D(2.75, 2.0, 0.0)
    assert choose(goals, cm, pose) == OK and goals.goal.target[0] > 2.0
    goals.blacklist_goal(0.0, "test")
    assert goals.goal is None and len(goals.blacklist) == 2
    assert choose(goals, cm, pose) == OK and goals.goal.target[0] < 2.0
    data2 = data.copy()
    data2[30:50, 70:76] = 0
    cm.update(OccupancyGrid(Header(), MapMetaData(RES, 80, 80, Pose2D()), data2))
    assert choose(goals, cm, pose, stamp=1.0) == OK and goals.goal.target[0] > 2.0


def test_only_blacklisted_frontiers_are_retried() -> None:
    """With every frontier blacklisted (not exhausted) the oldest entry is retried: ok."""
    data = room()
    gap(data, slice(35, 45), 69)
    goals, cm = chooser(data)
    pose = Pose2D(2.0, 2.0, 0.0)
    choose(goals, cm, pose)
    goals.blacklist_goal(0.0, "test")
    assert choose(goals, cm, pose) == OK
    goals.blacklist_goal(0.0, "test", exhausted=True)
    assert choose(goals, cm, pose) == NONE  # exhausted entries wait for a map change


def test_commitment_keeps_the_goal_against_small_preferences() -> None:
    """Two equal gaps; the robot leaning towards the other one does not flip the goal
    (force=False keeps the commitment); without commitment it flips."""

    def sides(**kw: float) -> list[bool]:
        data = room()
        gap(data, slice(32, 48), 10)
        gap(data, slice(32, 48), 69)
        goals, cm = chooser(data, **kw)
        out = []
        for k in range(8):
            lean = 1 if k % 2 else -1
            pose = Pose2D(2.0 + 0.1 * lean, 2.0, math.pi / 2 - 0.3 * lean)
            assert choose(goals, cm, pose, stamp=float(k), force=False) == OK
            out.append(goals.goal.target[0] > 2.0)
        return out

    assert len(set(sides())) == 1
    fickle = sides(commit_ratio=1.0, switch_margin=1e-6)
    assert sum(a != b for a, b in zip(fickle, fickle[1:], strict=False)) >= 4


def test_arrivals_exhaust_a_frontier_after_max_arrivals() -> None:
    """Reaching the same frontier max_arrivals_per_goal times blacklists it as exhausted."""
    data = room()
    gap(data, slice(35, 45), 69)
    goals, cm = chooser(data, max_arrivals_per_goal=2)
    pose = Pose2D(2.0, 2.0, 0.0)
    for _ in range(2):
        assert choose(goals, cm, pose) == OK
        goals.arrived(0.0)
    assert [b.exhausted for b in goals.blacklist] == [True, True]
    assert choose(goals, cm, pose) == NONE


def test_interior_of_a_box_seen_through_a_hole_is_flagged() -> None:
    """A box's inside seen through a hole in its outline is an interior frontier; a wall
    gap onto open unknown space is not."""
    data = room()
    data[30:38, 30:50] = -1
    data[30, 30:50] = data[37, 30:50] = 100
    data[30:38, 30] = data[30:38, 49] = 100
    data[37, 43:47] = 0  # the hole
    gap(data, slice(20, 28), 69)
    goals, cm = chooser(data)
    pose = Pose2D(2.2, 2.2, 0.0)
    choose(goals, cm, pose)
    view = cm.crop(pose)
    assert view is not None
    flags = interior_flags(view, goals.last_frontiers, goals.cfg)
    where = ["gap" if f.centroid[1] + view.c0 > 60 else "hole" for f in goals.last_frontiers]
    assert dict(zip(where, flags, strict=True)) == {"hole": True, "gap": False}


def boxed_room() -> np.ndarray:
    """The room with a box whose inside shows through a hole (an interior frontier) and
    no other frontier."""
    data = room()
    data[30:38, 30:50] = -1
    data[30, 30:50] = data[37, 30:50] = 100
    data[30:38, 30] = data[30:38, 49] = 100
    data[37, 43:47] = 0  # the hole
    return data


def test_interior_frontiers_given_up_are_not_chosen_until_new_ground_is_reached() -> None:
    """With only an interior frontier left it is the goal; once interior frontiers are
    given up the choice finds none; reaching a sound goal takes them back."""
    goals, cm = chooser(boxed_room())
    pose = Pose2D(2.2, 2.2, 0.0)
    assert choose(goals, cm, pose) == OK
    assert goals.goal is not None and goals.goal.interior
    goals.interior_given_up = True
    assert choose(goals, cm, pose) == NONE
    data = boxed_room()
    gap(data, slice(20, 28), 69)  # a sound frontier appears
    cm.update(OccupancyGrid(Header(), MapMetaData(RES, *data.shape[::-1], Pose2D()), data))
    assert choose(goals, cm, pose) == OK
    assert goals.goal is not None and not goals.goal.interior
    goals.arrived(10.0)
    assert not goals.interior_given_up


def test_interior_patience_gives_up_a_chase_that_stopped_paying() -> None:
    """exhausted() only after ``patience`` seconds of chase, and only while the known map
    grew by less than ``min_growth`` of itself over the last ``patience`` seconds; reset
    restarts the watch; patience 0 never gives up."""
    from tb_explore.control.explore.patience import InteriorPatience

    watch = InteriorPatience(patience=10.0, min_growth=0.01)  # 1 %: 100 of 10,000 cells
    known = 10_000
    for t in range(10):  # 10 cells a second: 90 in the first 9 s, too early anyway
        assert not watch.exhausted(float(t), known + 10 * t)
    assert watch.exhausted(10.0, known + 99)  # 99 cells in 10 s: under 1 % of 10,099
    watch.reset()
    for t in range(11):  # 20 cells a second pays
        assert not watch.exhausted(float(t), known + 20 * t)
    watch.reset()
    assert not watch.exhausted(0.0, known)
    assert not watch.exhausted(5.0, known + 500)  # a burst, then nothing
    assert not watch.exhausted(12.0, known + 500)  # the burst is within the last 10 s
    assert watch.exhausted(16.0, known + 500)
    big = InteriorPatience(patience=10.0, min_growth=0.01)  # the same gain on a map 10x as big
    assert not big.exhausted(0.0, 10 * known)
    assert big.exhausted(10.0, 10 * known + 200)
    never = InteriorPatience(patience=0.0, min_growth=0.01)
    assert not any(never.exhausted(float(t), known) for t in range(100))


def test_blacklist_radius_refresh_and_retry() -> None:
    """contains() within the radius; refresh lifts entries whose signature changed by at
    least change_cells; retry_oldest skips exhausted entries."""
    bl = Blacklist(radius=0.5, change_cells=10)
    bl.add(1.0, 1.0, 5.0, (100, 10, 50))
    bl.add(3.0, 1.0, 2.0, (100, 10, 50), exhausted=True)
    bl.add(5.0, 1.0, 3.0, (100, 10, 50))
    assert bl.contains(1.3, 1.3) and not bl.contains(1.4, 1.4)
    lifted = bl.refresh(lambda x, y: (120, 10, 30) if x == 5.0 else (100, 10, 50))
    assert [b.x for b in lifted] == [5.0] and len(bl) == 2
    assert bl.retry_oldest().x == 1.0  # the exhausted one (older) is not retried
    assert bl.retry_oldest() is None


def test_a_goal_chosen_again_keeps_its_bumps() -> None:
    """A forced re-choice (after a bump) of the same frontier keeps the goal's bump count,
    so ``max_bumps_per_goal`` can end a bump, back off, retry loop; another frontier starts
    from zero."""
    data = room()
    gap(data, slice(35, 45), 69)
    goals, cm = chooser(data)
    pose = Pose2D(1.5, 2.0, 0.0)
    assert choose(goals, cm, pose) == OK
    assert goals.goal is not None
    goals.goal.bumps = 1
    assert choose(goals, cm, pose, stamp=1.0, force=True) == OK
    assert goals.goal is not None and goals.goal.bumps == 1
    other = room()
    gap(other, slice(35, 45), 10)  # the left wall instead
    cm.update(OccupancyGrid(Header(), MapMetaData(RES, *other.shape[::-1], Pose2D()), other))
    assert choose(goals, cm, pose, stamp=2.0, force=True) == OK
    assert goals.goal is not None and goals.goal.target[0] < 1.0 and goals.goal.bumps == 0
