"""What a strategy shows of its intentions: its plan and its goal, read defensively.

The convention (every part optional; a strategy that shows nothing is fine):

- ``strategy.plan``: the planned path, an (N, 2) array of world (map frame) x, y [m];
  also read from ``strategy.navigator_path``, or from ``strategy.navigator.path`` (or
  ``strategy.nav.path``), the ``Navigator``'s plan;
- ``strategy.goal``: the goal, world (x, y) [m]: a tuple, an array, or an object with
  ``x``/``y`` or ``target``; also read from ``strategy.navigator.goal``.

A property that raises shows nothing (the run is never disturbed by being watched).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def _as_xy(value: Any) -> tuple[float, float] | None:
    """A world point (x, y) [m] from a tuple, array or object with x/y or target."""
    if value is None:
        return None
    for attr in ("target", "position"):
        inner = getattr(value, attr, None)
        if inner is not None and inner is not value:
            return _as_xy(inner)
    if hasattr(value, "x") and hasattr(value, "y"):
        x, y = float(value.x), float(value.y)
    else:
        try:
            arr = np.asarray(value, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            return None
        if arr.size < 2:
            return None
        x, y = float(arr[0]), float(arr[1])
    return (x, y) if math.isfinite(x) and math.isfinite(y) else None


def _as_path(value: Any) -> np.ndarray | None:
    """An (N, 2) array of world points [m], or None."""
    if value is None:
        return None
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return None
    if arr.ndim != 2 or arr.shape[1] < 2 or len(arr) == 0:
        return None
    return arr[:, :2]


def strategy_plan(strategy: Any) -> tuple[np.ndarray | None, tuple[float, float] | None]:
    """A strategy's plan ((N, 2) world points [m]) and goal ((x, y) [m]), None if it shows none."""
    if strategy is None:
        return None, None
    navigator = getattr(strategy, "navigator", None) or getattr(strategy, "nav", None)
    plan = None
    for source in (strategy, navigator):
        if source is None:
            continue
        for attr in ("plan", "navigator_path", "path"):
            if source is strategy and attr == "path":
                continue  # a strategy's own "path" may be anything; navigator.path is the plan
            try:
                plan = _as_path(getattr(source, attr, None))
            except Exception:  # a property of the user's strategy failed: show no plan
                plan = None
            if plan is not None:
                break
        if plan is not None:
            break
    goal = None
    for source in (strategy, navigator):
        if source is None:
            continue
        try:
            goal = _as_xy(getattr(source, "goal", None))
        except Exception:
            goal = None
        if goal is not None:
            break
    return plan, goal
