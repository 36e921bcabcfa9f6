"""A costmap layer of your own: a keep-out rectangle the Navigator's plans go around.

``KeepOutLayer`` marks the cells whose centres lie in a world-frame rectangle as obstacles;
the inflation layer then keeps the whole base out of it, as it does with walls.
``KeepOutExplorer`` adds the layer to its Navigator (``nav.costmap.add_layer``) and drives to
the nearest frontier cell outside the zone, again and again. The zone is the strategy
parameter ``zone`` = ``"x0,y0,x1,y1"`` [m] (map frame). Run:
python -m tb_explore --world practice --strategy examples/keep_out_layer.py:KeepOutExplorer
"""

from __future__ import annotations

import math

import numpy as np

from tb_explore import Observation, StrategyContext, Twist
from tb_explore.control.nav import Layer, Window

DEFAULT_ZONE = "-0.4,-1.2,0.4,-0.6"  # [m] x0, y0, x1, y1: across the first way out in practice


class KeepOutLayer(Layer):
    """Obstacle cells wherever a cell's centre lies in the rectangle x0..x1, y0..y1 [m]."""

    name = "keep_out"

    def __init__(self, x0: float, y0: float, x1: float, y1: float) -> None:
        if not all(math.isfinite(v) for v in (x0, y0, x1, y1)) or x0 >= x1 or y0 >= y1:
            raise ValueError(f"keep-out zone needs finite x0 < x1, y0 < y1, got {x0, y0, x1, y1}")
        self.box = (x0, y0, x1, y1)  # [m]

    def obstacles(self, win: Window) -> np.ndarray:
        """The window's cells whose centres lie inside the rectangle."""
        x, y = win.centers()  # [m]
        x0, y0, x1, y1 = self.box
        return (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)

    def contains(self, x: float, y: float) -> bool:
        """Whether world point x, y [m] lies in the rectangle."""
        x0, y0, x1, y1 = self.box
        return x0 <= x <= x1 and y0 <= y <= y1


class KeepOutExplorer:
    """A nearest-frontier explorer whose Navigator never plans through the keep-out zone."""

    def __init__(self, ctx: StrategyContext) -> None:
        zone = [float(v) for v in str(ctx.params.get("zone", DEFAULT_ZONE)).split(",")]
        if len(zone) != 4:
            raise ValueError(f"zone must be 'x0,y0,x1,y1', got {ctx.params.get('zone')!r}")
        self.layer = KeepOutLayer(*zone)
        self.nav = ctx.navigator()
        self.nav.costmap.add_layer(self.layer)
        self.nav.spin()  # a first look around
        self.free_below = 100.0 * ctx.config.mapper.free_threshold  # map values below: free
        self.failed: list[tuple[float, float]] = []  # [m] goals the navigator gave up on
        self.goal: tuple[float, float] | None = None  # [m]
        self.done = False

    @property
    def state(self) -> str:  # recorded in trajectory.csv
        return self.nav.mode

    def nearest_frontier(self, obs: Observation) -> tuple[float, float] | None:
        """The known-free cell beside unknown space nearest the robot (>= 0.6 m away),
        outside the zone and away from failed goals; None when there is none."""
        assert obs.grid is not None
        data, info, pose = obs.grid.data, obs.grid.info, obs.odom.pose2d
        unknown, edge = data < 0, np.zeros(data.shape, bool)
        edge[1:] |= unknown[:-1]
        edge[:-1] |= unknown[1:]
        edge[:, 1:] |= unknown[:, :-1]
        edge[:, :-1] |= unknown[:, 1:]
        rows, cols = np.nonzero((data >= 0) & (data < self.free_below) & edge)
        x = info.origin.x + (cols + 0.5) * info.resolution  # [m]
        y = info.origin.y + (rows + 0.5) * info.resolution
        x0, y0, x1, y1 = self.layer.box
        ok = np.hypot(x - pose.x, y - pose.y) >= 0.6
        ok &= ~((x >= x0 - 0.3) & (x <= x1 + 0.3) & (y >= y0 - 0.3) & (y <= y1 + 0.3))
        for fx, fy in self.failed:
            ok &= np.hypot(x - fx, y - fy) > 0.5
        if not ok.any():
            return None
        k = np.flatnonzero(ok)[np.argmin(np.hypot(x[ok] - pose.x, y[ok] - pose.y))]
        return float(x[k]), float(y[k])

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
