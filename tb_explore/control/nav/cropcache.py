"""What a costmap crop computes from its obstacle cells, kept between crops.

The map changes a few cells per scan, and most crops cover the same window as the one
before: the footprint cost, the zone around bump marks and the obstacle distances are local
grid functions of the crop's obstacle cells, so a
:class:`~tb_explore.core.gridcache.LocalGridCache` recomputes them only around the cells
that changed (the same arrays, bit for bit, as computing them afresh).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Hashable
from typing import TYPE_CHECKING

import numpy as np

from tb_explore.core.footprint import footprint_reach
from tb_explore.core.gridcache import LocalGridCache
from tb_explore.core.planning import distance_transform

if TYPE_CHECKING:
    from tb_explore.control.nav.costmap import InflationParams

# (obstacles, unknown or None, resolution [m/cell], params) -> cost
FootprintRule = Callable[[np.ndarray, "np.ndarray | None", float, "InflationParams"], np.ndarray]


class CropCaches:
    """The caches of one costmap's crops. ``place`` names the crop's window and resolution
    (a crop elsewhere recomputes all)."""

    def __init__(self) -> None:
        self._cost: dict[InflationParams, LocalGridCache] = {}
        self._within: dict[float, LocalGridCache] = {}
        self._distance: dict[float, LocalGridCache] = {}

    def footprint_cost(
        self,
        rule: FootprintRule,
        obstacles: np.ndarray,
        unknown: np.ndarray,
        params: InflationParams,
        place: tuple[int, int, float],
    ) -> np.ndarray:
        """``rule(obstacles, unknown, resolution, params)`` (a new array) for a rule built on
        :func:`~tb_explore.core.footprint.footprint_costmap`: its obstacle part from the
        cache, then the unknown cells added as :func:`~tb_explore.core.planning.costmap`
        adds them (blocked when ``params.unknown_cost`` is None)."""
        res = float(place[2])
        cache = self._cost.get(params)
        if cache is None:
            reach = footprint_reach(
                res, params.robot_radius, params.inflation_margin, params.wall_falloff
            )
            cache = self._cost[params] = LocalGridCache(reach)
        cost = cache(lambda obs: rule(obs, None, res, params), obstacles, place).copy()
        unk = np.asarray(unknown, bool)
        if params.unknown_cost is None:
            cost[unk] = np.inf
        else:
            cost[unk & np.isfinite(cost)] += params.unknown_cost
        return cost

    def within(self, mask: np.ndarray, keep: float, place: Hashable) -> np.ndarray:
        """Bool (read-only): cells whose centres lie closer than ``keep`` [cells] to a
        ``mask`` cell's centre (``distance_transform(mask, keep + 1) < keep``)."""
        cache = self._within.get(keep)
        if cache is None:
            cache = self._within[keep] = LocalGridCache(int(math.ceil(keep + 1.0)) + 1)
        return cache(lambda m: distance_transform(m, max_dist=keep + 1.0) < keep, mask, place)

    def distance(self, obstacles: np.ndarray, max_dist: float, place: Hashable) -> np.ndarray:
        """``distance_transform(obstacles, max_dist)`` (read-only), cached per ``max_dist``."""
        cache = self._distance.get(max_dist)
        if cache is None:
            cache = self._distance[max_dist] = LocalGridCache(int(math.ceil(max_dist)) + 1)
        return cache(lambda m: distance_transform(m, max_dist=max_dist), obstacles, place)
