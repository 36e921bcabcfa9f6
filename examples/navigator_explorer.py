"""Explore by sending the Navigator goals of your own choosing: the nearest frontier cell.

A full turn first; then each goal is the known-free cell beside unknown space nearest to the
robot (at least ``min_distance`` [m] away); ``ctx.navigator()`` drives there (planning, bump
back-off, recovery) and ends ``arrived`` or ``failed``. Done when no such cell is left. Run:
python -m tb_explore --world maze --strategy examples/navigator_explorer.py:NavigatorExplorer
"""

from __future__ import annotations

import numpy as np

from tb_explore import Observation, StrategyContext, Twist


class NavigatorExplorer:
    """Drives to the nearest frontier cell of its map, again and again."""

    def __init__(self, ctx: StrategyContext) -> None:
        self.nav = ctx.navigator()
        self.nav.spin()  # a first look around: one full turn
        self.min_distance = float(ctx.params.get("min_distance", 0.6))  # [m]
        self.free_below = 100.0 * ctx.config.mapper.free_threshold  # map values below: free
        self.failed: list[tuple[float, float]] = []  # [m] goals the navigator gave up on
        self.goal: tuple[float, float] | None = None  # [m]
        self.done = False

    @property
    def state(self) -> str:  # recorded in trajectory.csv
        return self.nav.mode

    def allowed(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Which candidate goals at world points x, y [m] may be chosen (all, here)."""
        return np.ones(x.shape, bool)

    def nearest_frontier(self, obs: Observation) -> tuple[float, float] | None:
        data, info, pose = obs.grid.data, obs.grid.info, obs.odom.pose2d
        unknown, edge = data < 0, np.zeros(data.shape, bool)  # edge: an unknown 4-neighbour
        edge[1:] |= unknown[:-1]
        edge[:-1] |= unknown[1:]
        edge[:, 1:] |= unknown[:, :-1]
        edge[:, :-1] |= unknown[:, 1:]
        rows, cols = np.nonzero((data >= 0) & (data < self.free_below) & edge)
        x = info.origin.x + (cols + 0.5) * info.resolution  # [m] world frame
        y = info.origin.y + (rows + 0.5) * info.resolution
        d = np.hypot(x - pose.x, y - pose.y)
        ok = (d >= self.min_distance) & self.allowed(x, y)
        for fx, fy in self.failed:
            ok &= np.hypot(x - fx, y - fy) > 0.5
        k = np.flatnonzero(ok)[np.argmin(d[ok])] if ok.any() else None
        return None if k is None else (float(x[k]), float(y[k]))

    def step(self, obs: Observation) -> Twist:
        """A new goal whenever the last one ended; the navigator's command."""
        if self.nav.status == "failed" and self.goal is not None:
            self.failed.append(self.goal)
        if obs.grid is not None and self.nav.status in ("arrived", "failed"):
            self.goal = self.nearest_frontier(obs)
            self.done = self.goal is None
            if self.goal is not None:
                self.nav.go_to(*self.goal)
        return self.nav.step(obs)
