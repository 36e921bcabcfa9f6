"""A costmap layer of your own: a keep-out rectangle the Navigator's plans go around.

``KeepOutLayer`` marks the cells whose centres lie in a world-frame rectangle as obstacles;
the inflation layer then keeps the whole base out of it, as it does with walls.
``KeepOutExplorer`` is ``navigator_explorer.py``'s explorer (a strategy file may import a
module beside it) with the layer added to its Navigator (``nav.costmap.add_layer``) and its
goals kept away from the zone. The zone is the strategy
parameter ``zone`` = ``"x0,y0,x1,y1"`` [m] (map frame). Run:
python -m tb_explore --world practice --strategy examples/keep_out_layer.py:KeepOutExplorer
"""

from __future__ import annotations

import math

import numpy as np
from navigator_explorer import NavigatorExplorer  # beside this file

from tb_explore import StrategyContext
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


class KeepOutExplorer(NavigatorExplorer):
    """The nearest-frontier explorer of ``navigator_explorer.py`` (imported from beside this
    file) with the keep-out layer in its Navigator and no goals near the zone."""

    def __init__(self, ctx: StrategyContext) -> None:
        zone = [float(v) for v in str(ctx.params.get("zone", DEFAULT_ZONE)).split(",")]
        if len(zone) != 4:
            raise ValueError(f"zone must be 'x0,y0,x1,y1', got {ctx.params.get('zone')!r}")
        super().__init__(ctx)
        self.layer = KeepOutLayer(*zone)
        self.nav.costmap.add_layer(self.layer)

    def allowed(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Candidate goals at least 0.3 m [m] outside the zone."""
        x0, y0, x1, y1 = self.layer.box
        return ~((x >= x0 - 0.3) & (x <= x1 + 0.3) & (y >= y0 - 0.3) & (y <= y1 + 0.3))
