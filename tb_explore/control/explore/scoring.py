"""Frontier scoring: the goal cost, its lower bound, the initial turn, obstacle interiors.

A frontier's cost is ``distance_weight * path [m] - gain_weight * min(size [m], max_gain)
+ turn_weight * |initial turn| [rad]``, plus ``interior_penalty`` when it leads only inside
obstacles (lower is better). Cells are a costmap view's local ``(row, col)``.
"""

from __future__ import annotations

import math

import numpy as np

from tb_explore.config import ExploreConfig
from tb_explore.control.nav.view import Cell, CostmapView
from tb_explore.core.frontier import Frontier
from tb_explore.core.geometry import angle_diff
from tb_explore.core.interior import unknown_behind
from tb_explore.msgs import Pose2D


def frontier_cost(
    cfg: ExploreConfig,
    frontier: Frontier,
    resolution: float,
    path_m: float,
    turn: float,
    interior: bool = False,
) -> float:
    """The goal cost of a frontier reached by a path of ``path_m`` [m] starting with a turn
    of ``turn`` [rad]; ``resolution`` [m/cell] measures the frontier's size."""
    gain = min(frontier.size * resolution, cfg.max_gain)
    return (
        cfg.distance_weight * path_m
        - cfg.gain_weight * gain
        + cfg.turn_weight * abs(turn)
        + (cfg.interior_penalty if interior else 0.0)
    )


def can_prune(cfg: ExploreConfig) -> bool:
    """Whether :func:`lower_bound` holds: only when distance and turns never lower a cost."""
    return cfg.distance_weight >= 0.0 and cfg.turn_weight >= 0.0


def lower_bound(
    cfg: ExploreConfig,
    frontier: Frontier,
    target: Cell,
    robot: Cell,
    resolution: float,
    interior: bool = False,
) -> float:
    """The least cost a plan from ``robot`` to ``target`` can give the frontier: an octile
    path, no turn."""
    dr = abs(target[0] - robot[0])
    dc = abs(target[1] - robot[1])
    octile = max(dr, dc) + (math.sqrt(2.0) - 1.0) * min(dr, dc)  # [cells]
    gain = min(frontier.size * resolution, cfg.max_gain)
    penalty = cfg.interior_penalty if interior else 0.0
    return cfg.distance_weight * octile * resolution - cfg.gain_weight * gain + penalty


def initial_turn(pose: Pose2D, pts: np.ndarray, lookahead: float) -> float:
    """The turn [rad] from the robot's heading towards the first path point (world (N, 2)
    [m]) at least ``lookahead`` [m] away (the last point if none is)."""
    d = np.hypot(pts[:, 0] - pose.x, pts[:, 1] - pose.y)
    beyond = np.flatnonzero(d >= lookahead)
    tx, ty = pts[int(beyond[0])] if beyond.size else pts[-1]
    if math.hypot(tx - pose.x, ty - pose.y) < 1e-6:
        return 0.0
    return angle_diff(math.atan2(ty - pose.y, tx - pose.x), pose.theta)


def interior_flags(view: CostmapView, frontiers: list[Frontier], cfg: ExploreConfig) -> list[bool]:
    """Which frontiers lead only into the inside of obstacles.

    The unknown space behind a frontier is followed (4-connected, through unknown cells) up
    to ``interior_depth``. It is an obstacle's inside, seen through a gap in its outline,
    when none of it lies farther than ``interior_clearance`` from a known obstacle and known
    obstacles make at least ``interior_share`` of the known cells around it. The camera
    cannot see into such space from anywhere the robot can stand (and it holds no floor
    worth mapping); an unknown sliver between free cells (a shadow) is not inside anything.
    """
    res = view.resolution
    k = cfg.interior_clearance / res  # [cells]
    steps = int(round(cfg.interior_depth / res))
    if not frontiers:
        return []
    space = view.unknown & ~view.obstacles
    roomy = space & (view.obstacle_distance(k + 1.0) > k)
    known_free = view.free & ~view.obstacles
    h, w = space.shape
    flags = []
    for f in frontiers:
        cells = f.cells
        r0 = max(int(cells[:, 0].min()) - steps - 2, 0)
        r1 = min(int(cells[:, 0].max()) + steps + 3, h)
        c0 = max(int(cells[:, 1].min()) - steps - 2, 0)
        c1 = min(int(cells[:, 1].max()) + steps + 3, w)
        found, n_obst, n_free = unknown_behind(
            space, roomy, view.obstacles, known_free, cells, (r0, r1, c0, c1), steps
        )
        if found:
            flags.append(False)
            continue
        flags.append(n_obst >= cfg.interior_share * max(n_obst + n_free, 1))
    return flags
