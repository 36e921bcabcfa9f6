"""LocalGridCache: the same arrays, bit for bit, as calling the local function on the whole
grid, while the input changes in few cells."""

from __future__ import annotations

import numpy as np

from tb_explore.control.nav.costmap import InflationParams, inflation_cost
from tb_explore.core.footprint import footprint_reach
from tb_explore.core.gridcache import LocalGridCache
from tb_explore.core.planning import distance_transform

RES = 0.05


def _changes(rng: np.random.Generator, shape: tuple[int, int], steps: int):
    """A random obstacle mask, then ``steps`` versions each differing in a small patch."""
    mask = rng.random(shape) < 0.08
    yield mask.copy()
    h, w = shape
    for _ in range(steps):
        r, c = int(rng.integers(0, h)), int(rng.integers(0, w))
        patch = mask[max(r - 2, 0) : r + 3, max(c - 2, 0) : c + 3]
        patch[...] = rng.random(patch.shape) < 0.3
        yield mask.copy()


def test_distance_transform_cached_equals_direct() -> None:
    rng = np.random.default_rng(4)
    cache = LocalGridCache(7)
    for mask in _changes(rng, (90, 120), 40):
        got = cache(lambda m: distance_transform(m, max_dist=6.0), mask)
        assert np.array_equal(got, distance_transform(mask, max_dist=6.0))
    assert cache.window_updates > 30  # most updates were windows, not the whole grid


def test_footprint_cost_cached_equals_direct() -> None:
    rng = np.random.default_rng(7)
    for params in (InflationParams(), InflationParams(robot_radius=0.153, unknown_cost=None)):
        reach = footprint_reach(RES, params.robot_radius, params.inflation_margin,
                                params.wall_falloff)  # fmt: skip
        cache = LocalGridCache(reach)
        for mask in _changes(rng, (110, 100), 25):
            got = cache(lambda m, p=params: inflation_cost(m, None, RES, p), mask)
            want = inflation_cost(mask, None, RES, params)
            assert np.array_equal(got, want)
        assert cache.window_updates > 0


def test_radius_too_small_is_detected() -> None:
    """The check can fail: with a radius smaller than the function's reach the cached
    output differs from the direct one."""
    rng = np.random.default_rng(1)
    cache = LocalGridCache(1)
    differs = False
    for mask in _changes(rng, (80, 80), 30):
        got = cache(lambda m: distance_transform(m, max_dist=6.0), mask)
        differs |= not np.array_equal(got, distance_transform(mask, max_dist=6.0))
    assert differs


def test_key_or_shape_change_recomputes_and_outputs_are_read_only() -> None:
    cache = LocalGridCache(3)
    a = np.zeros((20, 20), bool)
    a[5, 5] = True
    out = cache(lambda m: distance_transform(m, max_dist=2.0), a, key=1)
    assert not out.flags.writeable
    cache(lambda m: distance_transform(m, max_dist=2.0), a, key=2)
    cache(lambda m: distance_transform(m, max_dist=2.0), np.zeros((10, 10), bool), key=2)
    assert cache.full_updates == 3
    b = a.copy()
    b[15, 15] = True
    new = cache(lambda m: distance_transform(m, max_dist=2.0), b, key=2)
    assert new.shape == (20, 20) and out[15, 15] == 2.0  # the earlier output is unchanged


def test_each_key_keeps_its_slot_and_the_least_recently_used_is_dropped() -> None:
    """Crops of two places taken in turn update their own windows (no full recompute) and
    stay exact; a key beyond ``slots`` drops the one used longest ago."""
    rng = np.random.default_rng(2)

    def func(m: np.ndarray) -> np.ndarray:
        return distance_transform(m, max_dist=3.0)

    cache = LocalGridCache(4, slots=2)
    masks = {key: list(_changes(rng, (60, 60), 10)) for key in ("window", "whole")}
    for step in range(10):
        for key in ("window", "whole"):
            got = cache(func, masks[key][step], key=key)
            assert np.array_equal(got, func(masks[key][step]))
    assert cache.full_updates == 2 and cache.window_updates > 0
    cache(func, masks["window"][-1], key="third")  # "window" was used longest ago: dropped
    cache(func, masks["whole"][-1], key="whole")
    assert cache.full_updates == 3
    cache(func, masks["window"][-1], key="window")
    assert cache.full_updates == 4
