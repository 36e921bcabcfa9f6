"""What a strategy shows of its intentions, for the bag and the live view: its plan and goal.

Which members show them is the strategy contract's (:func:`tb_explore.contract.read_plan`):
``plan`` and ``goal``, else the ``path`` and ``goal`` of the Navigator it holds as ``nav`` or
``navigator``. A member that raises shows nothing (the run is never disturbed by being
watched).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from tb_explore.contract import read_plan


def strategy_plan(strategy: Any) -> tuple[np.ndarray | None, tuple[float, float] | None]:
    """A strategy's plan ((N, 2) world points [m]) and goal ((x, y) [m]), None if it shows none."""
    return read_plan(strategy)
