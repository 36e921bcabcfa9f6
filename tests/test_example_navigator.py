"""The Navigator example strategy explores: through the public run API, and on a hand-drawn
map with ideal kinematics."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import tb_explore
from tb_explore.config import Config
from tb_explore.control.base import Observation
from tb_explore.msgs import (
    Header,
    MapMetaData,
    OccupancyGrid,
    Odometry,
    Point,
    Pose,
    Pose2D,
    Quaternion,
)
from tb_explore.strategy import StrategyContext
from tb_explore.trial.registry import resolve_strategy

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "navigator_explorer.py"
SPEC = f"{EXAMPLE}:NavigatorExplorer"


@pytest.mark.slow
def test_navigator_example_explores_the_maze() -> None:
    """30 s in the maze: a first turn, then driving to goals; the map grows."""
    res = tb_explore.run("maze", SPEC, time_limit=30)
    states = list(res.trajectory["state"])
    assert states[0] == "spin" and "navigate" in states
    assert res.summary["distance_m"] > 1.0
    assert res.summary["coverage"] > 0.1
    assert res.error is None


def test_navigator_example_drives_to_the_nearest_frontier_cell() -> None:
    """In a known room with one opening onto unknown space, it turns once, then drives to
    the opening and arrives there."""
    data = np.full((80, 80), -1, np.int8)
    data[10:70, 10:70] = 100
    data[11:69, 11:69] = 0
    data[35:45, 69] = 0  # the opening, x = 3.45 m
    grid = OccupancyGrid(Header(), MapMetaData(0.05, 80, 80, Pose2D()), data)
    cls = resolve_strategy(SPEC)
    agent = cls(StrategyContext.create(Config()))
    pose, stamp, first_goal = Pose2D(1.5, 2.0, 0.0), 0.0, None
    while first_goal is None or agent.nav.status != "arrived":
        q = Quaternion.from_yaw(pose.theta)
        odom = Odometry(pose=Pose(Point(pose.x, pose.y, 0.0), q))
        cmd = agent.step(Observation(stamp, None, (), odom, grid))
        first_goal = first_goal or agent.goal
        th = pose.theta + cmd.w * 0.1
        pose = Pose2D(pose.x + cmd.v * 0.1 * math.cos(th), pose.y + cmd.v * 0.1 * math.sin(th), th)
        stamp = round(stamp + 0.1, 6)
        assert stamp < 60.0
    assert first_goal is not None and first_goal[0] > 3.3 and 1.7 < first_goal[1] < 2.3
    assert math.hypot(pose.x - first_goal[0], pose.y - first_goal[1]) < 0.3
