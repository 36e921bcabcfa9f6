"""Narrow passages through the navigation layer's public API: a plan through a door keeps off
both jambs, the follower drives it straight and slowly, and frontiers behind a door narrower
than the base are reported as left over."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tb_explore.config import Config, ExploreConfig
from tb_explore.control.explore import unreachable_frontiers
from tb_explore.control.nav import Costmap, PathFollower, plan_to
from tb_explore.control.nav.follower import straight_passages
from tb_explore.msgs import Header, MapMetaData, OccupancyGrid, Pose2D

RES = 0.05  # [m/cell]
RADIUS = 0.178  # [m]
N = 80  # cells: a 4 x 4 m map


def _centers() -> np.ndarray:
    return (np.arange(N) + 0.5) * RES


def _room(door: tuple[float, float], beyond_unknown: bool = False) -> np.ndarray:
    """A walled 4 x 4 m room cut at y = 1.95..2.05 m by a wall with a door from x = door[0]
    to door[1] [m]; a cell is occupied when its centre lies inside a wall."""
    c = _centers()
    data = np.zeros((N, N), np.int8)
    rows = (c > 1.95) & (c < 2.05)
    cols = (c < door[0]) | (c > door[1])
    data[np.ix_(rows, cols)] = 100
    data[:, :2] = data[:, -2:] = data[:2, :] = data[-2:, :] = 100
    if beyond_unknown:
        data[c > 2.05, 2:-2] = -1
    return data


def _costmap(data: np.ndarray) -> Costmap:
    cm = Costmap()
    cm.update(OccupancyGrid(Header(), MapMetaData(RES, N, N, Pose2D()), data))
    return cm


@pytest.mark.parametrize("door", [(1.80, 2.22), (1.79, 2.21), (1.765, 2.185)])
def test_plan_through_a_door_keeps_off_both_jambs(door):
    """A plan through a door with 2-3 cm a side keeps >= 2 cm to both jambs' faces and
    has one straight passage from before the wall to beyond it."""
    cm = _costmap(_room(door))
    pose = Pose2D(1.2, 1.0, 0.0)
    view = cm.crop(pose)
    assert view is not None
    path, why = plan_to(view, 2.6, 3.2, 0.1)
    assert why == "" and len(path) > 10
    x, y = path[:, 0], path[:, 1]
    near = (y > 1.95 - RADIUS) & (y < 2.05 + RADIUS)
    assert near.any()
    assert (x[near] - door[0] - RADIUS).min() >= 0.02 - 1e-9
    assert (door[1] - x[near] - RADIUS).min() >= 0.02 - 1e-9
    [(a, m, b)] = straight_passages(path, cm, RADIUS)
    assert y[a] < 1.95 - RADIUS < 2.05 + RADIUS < y[b]
    assert 1.95 <= y[m] <= 2.05  # the narrowest point lies between the jambs
    assert np.ptp(x[a : b + 1]) < 0.01


def test_follower_drives_a_passage_straight_and_slowly():
    """On the passage's axis and heading along it: passage speed and zero yaw rate; heading
    askew: it turns in place first."""
    cm = _costmap(_room((1.80, 2.22)))
    view = cm.crop(Pose2D(1.2, 1.0, 0.0))
    assert view is not None
    path, _ = plan_to(view, 2.6, 3.2, 0.1)
    [(a, m, b)] = straight_passages(path, cm, RADIUS)
    follower = PathFollower.from_config(Config())
    follower.set_path(path, (2.6, 3.2))
    axis = path[b] - path[a]
    heading = math.atan2(axis[1], axis[0])
    x, y = path[a + 2]
    v, w = follower.command(Pose2D(x, y, heading), cm, {}, 0.0)
    assert follower.in_passage
    assert (v, w) == (Config().limits.slow_linear, 0.0)  # the passage speed
    v, w = follower.command(Pose2D(x, y, heading + math.radians(20.0)), cm, {}, 0.1)
    assert v == 0.0 and w < 0.0


def test_wide_paths_have_no_passage():
    """A plan across open floor is not a narrow passage."""
    cm = _costmap(_room((1.0, 3.0)))
    view = cm.crop(Pose2D(2.0, 1.0, 0.0))
    assert view is not None
    path, _ = plan_to(view, 2.0, 3.2, 0.1)
    assert straight_passages(path, cm, RADIUS) == []


def test_frontiers_behind_a_too_narrow_door_are_left_over():
    """Unknown space behind a 0.30 m door is a frontier the base cannot get through:
    reported with its place and length; a closed room leaves nothing."""
    cfg = ExploreConfig()
    pose = Pose2D(2.0, 1.0, 0.0)
    narrow = _costmap(_room((1.85, 2.15), beyond_unknown=True)).crop(pose, tight=True)
    assert narrow is not None
    [(x, y, length)] = unreachable_frontiers(narrow, cfg)
    assert x == pytest.approx(2.0, abs=0.05) and y == pytest.approx(2.075, abs=0.05)
    assert 0.25 <= length <= 0.45
    closed = _costmap(_room((1.7, 2.3))).crop(pose, tight=True)
    assert closed is not None
    assert unreachable_frontiers(closed, cfg) == []


def test_a_door_the_map_shows_a_cell_too_narrow_is_tried_tight():
    """A 0.40 m door whose occupied cells lie 0.40 m apart (a jamb marked into the opening)
    blocks the normal view: its goal is the frontier seen through the door, from this side.
    Once that is given up on, the choice plans on the tight view and takes a goal behind the
    door, marked tight."""
    from tb_explore.control.explore import OK, FrontierGoals

    cm = _costmap(_room((1.776, 2.174), beyond_unknown=True))
    pose = Pose2D(2.0, 1.0, math.pi / 2)
    view = cm.crop(pose)
    assert view is not None
    door = view.to_cell(2.0, 2.0)
    assert not view.passable[door[0], door[1] - 2 : door[1] + 3].any()
    goals = FrontierGoals(Config(), cm)
    assert goals.choose(view, pose, 0.0, True) == OK
    goal = goals.goal
    assert goal is not None and not goal.tight and goal.target[1] < 1.95
    goals.blacklist_goal(0.0, "reached repeatedly, frontier stays", exhausted=True)
    assert goals.choose(view, pose, 1.0, True) == OK
    goal = goals.goal
    assert goal is not None and goal.tight and goal.target[1] > 1.95  # in the door or beyond


def test_a_near_frontier_behind_a_tight_door_beats_a_far_one_on_cost():
    """With the door's own frontier given up on from this side and another frontier still
    reachable 2 m away on the normal view, a fresh choice compares the two on cost and takes
    the tight door's, which is nearer; the next replan keeps it (its commitment holds)."""
    from tb_explore.control.explore import OK, FrontierGoals

    data = _room((1.776, 2.174), beyond_unknown=True)
    c = _centers()
    data[np.ix_(c < 0.6, (c > 0.1) & (c < 0.6))] = -1  # an unknown corner, far away
    cm = _costmap(data)
    pose = Pose2D(2.0, 1.3, math.pi / 2)
    view = cm.crop(pose)
    assert view is not None
    goals = FrontierGoals(Config(), cm)
    assert goals.choose(view, pose, 0.0, True) == OK
    goal = goals.goal
    assert goal is not None and not goal.tight and goal.target[1] > 1.5  # the door's
    goals.blacklist_goal(0.0, "reached repeatedly, frontier stays", exhausted=True)
    assert goals.choose(view, pose, 1.0, True) == OK
    goal = goals.goal
    assert goal is not None and goal.tight and goal.target[1] > 1.95
    assert goals.choose(view, pose, 2.0, False) == OK
    kept = goals.goal
    assert kept is not None and kept.tight and kept.target == goal.target


def test_follower_joins_a_passage_it_is_already_in_without_turning_back():
    """Handed a path whose passage starts behind it (a replan inside the approach), off the
    axis and heading along it: the robot joins the axis ahead and drives out of the
    passage without ever heading more than 90 deg away from the axis."""
    cm = _costmap(_room((1.80, 2.22)))
    view = cm.crop(Pose2D(1.2, 1.0, 0.0))
    assert view is not None
    path, _ = plan_to(view, 2.6, 3.2, 0.1)
    [(a, _, b)] = straight_passages(path, cm, RADIUS)
    axis = (path[b] - path[a]) / np.hypot(*(path[b] - path[a]))
    heading = math.atan2(axis[1], axis[0])
    x, y = path[a] + 0.15 * axis + 0.07 * np.array([-axis[1], axis[0]])
    pose = Pose2D(float(x), float(y), heading)
    follower = PathFollower.from_config(Config())
    follower.set_path(path, (2.6, 3.2))
    dt = 0.1  # [s]
    worst = 0.0
    for k in range(300):
        v, w = follower.command(pose, cm, {}, k * dt)
        th = pose.theta + w * dt
        pose = Pose2D(pose.x + v * dt * math.cos(th), pose.y + v * dt * math.sin(th), th)
        worst = max(worst, abs(math.remainder(pose.theta - heading, 2.0 * math.pi)))
        if float((np.array([pose.x, pose.y]) - path[b]) @ axis) > 0.0:
            break
    else:
        pytest.fail("never left the passage")
    assert worst < math.pi / 2
