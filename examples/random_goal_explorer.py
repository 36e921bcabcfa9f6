"""Random goals on the robot's own map, driven there by the reusable navigation stack.

Each goal is a known-free cell next to unknown space, drawn at random (ctx.rng: same seed,
same run); ``ctx.navigator()`` plans and drives there, backing off after bumps. A goal that
fails is remembered and not drawn again.

Run it:  python -m tb_explore --world maze --strategy examples/random_goal_explorer.py:RandomGoals
"""

from __future__ import annotations

import numpy as np

from tb_explore import Observation, OccupancyGrid, StrategyContext, Twist


def frontier_cells(grid: OccupancyGrid) -> np.ndarray:
    """(row, col) of free cells with an unknown 4-neighbour."""
    data = grid.data
    free = (data >= 0) & (data < 20)
    unknown = data < 0
    edge = np.zeros_like(unknown)
    edge[1:] |= unknown[:-1]
    edge[:-1] |= unknown[1:]
    edge[:, 1:] |= unknown[:, :-1]
    edge[:, :-1] |= unknown[:, 1:]
    return np.argwhere(free & edge)


class RandomGoals:
    """Drives to random frontier cells of its map until none is left."""

    def __init__(self, ctx: StrategyContext) -> None:
        self.rng = ctx.rng
        self.nav = ctx.navigator()
        self.min_distance = float(ctx.params.get("min_distance", 0.8))  # [m] goal from robot
        self.failed: list[tuple[float, float]] = []  # [m] goals that could not be reached
        self.goal: tuple[float, float] | None = None  # [m] the goal being driven to
        self.reached = 0  # goals arrived at
        self.state = "choose"
        self.done = False

    def _choose(self, grid: OccupancyGrid, x: float, y: float) -> tuple[float, float] | None:
        cells = frontier_cells(grid)
        res, origin = grid.info.resolution, grid.info.origin
        pts = np.column_stack(
            (origin.x + (cells[:, 1] + 0.5) * res, origin.y + (cells[:, 0] + 0.5) * res)
        )
        far = np.hypot(pts[:, 0] - x, pts[:, 1] - y) >= self.min_distance
        for fx, fy in self.failed:
            far &= np.hypot(pts[:, 0] - fx, pts[:, 1] - fy) > 0.5
        if not far.any():
            return None
        gx, gy = pts[self.rng.choice(np.flatnonzero(far))]
        return float(gx), float(gy)

    def step(self, obs: Observation) -> Twist:
        """Send a new goal when idle, arrived or failed; otherwise let the navigator drive."""
        if obs.grid is None:
            return Twist()
        if self.nav.status == "failed" and self.goal is not None:
            self.failed.append(self.goal)
        self.reached += self.nav.status == "arrived"
        if self.nav.status in ("idle", "arrived", "failed"):
            pose = obs.odom.pose2d
            self.goal = self._choose(obs.grid, pose.x, pose.y)
            if self.goal is None:
                self.done = obs.stamp > 30.0  # nothing left to explore (after a first look)
                return Twist.from_vw(0.0, 0.5)
            self.nav.go_to(*self.goal)
        self.state = self.nav.status
        return self.nav.step(obs)
