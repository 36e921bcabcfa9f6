"""Reuse of a local grid function's output while its input changes in few cells.

A grid function is *local* with radius ``k`` [cells] when its output at a cell depends only
on the input cells within ``k`` rows and columns of it (not on the grid's size, nor on
where the grid lies): a capped distance transform (:func:`tb_explore.core.planning.
distance_transform` with ``max_dist``: ``k = ceil(max_dist)``), the footprint costmap of
:func:`tb_explore.core.footprint.footprint_costmap` without its unknown cells. A map
changes a few cells per scan, so between two calls only the outputs within ``k`` of the
changed inputs can change; they are recomputed on a window reaching ``k`` further (which
holds every input they depend on) and the rest is kept: the same array, bit for bit, as
calling the function on the whole grid.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable

import numpy as np

GridFunction = Callable[[np.ndarray], np.ndarray]

FULL_SHARE = 0.5  # a window larger than this share of the grid: recompute all of it


class LocalGridCache:
    """The output of a local grid function (radius ``radius`` [cells], see the module
    docstring) for the latest input of each of up to ``slots`` keys, updated where the
    input changed.

    Call it with the bool input and a ``key`` naming everything else the output depends
    on (the function's parameters, the grid's place): a key not among the ``slots`` most
    recently used, or a different shape, recomputes all (several crops of one map, a
    window around the robot and the whole map, each keep their own slot). Returned
    arrays are read-only and stay valid after later calls.
    """

    def __init__(self, radius: int, slots: int = 4) -> None:
        self.radius = int(radius)
        self.slots = max(int(slots), 1)
        self._entries: dict[Hashable, tuple[np.ndarray, np.ndarray]] = {}  # key -> mask, out
        self.full_updates = 0  # calls that recomputed the whole grid
        self.window_updates = 0  # calls that recomputed a window

    def __call__(self, func: GridFunction, mask: np.ndarray, key: Hashable = ()) -> np.ndarray:
        """``func(mask)``, from the cache where the input did not change."""
        m = np.asarray(mask, bool)
        entry = self._entries.pop(key, None)
        if entry is None or entry[0].shape != m.shape:
            return self._store(key, m, func(m))
        old, previous = entry
        diff = m != old
        rows = np.flatnonzero(diff.any(axis=1))
        if rows.size == 0:
            self._entries[key] = entry  # the most recently used, last
            return previous
        cols = np.flatnonzero(diff.any(axis=0))
        h, w = m.shape
        k = self.radius
        lo_r, hi_r, lo_c, hi_c = int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1
        wr0, wr1 = max(lo_r - 2 * k, 0), min(hi_r + 2 * k, h)
        wc0, wc1 = max(lo_c - 2 * k, 0), min(hi_c + 2 * k, w)
        if (wr1 - wr0) * (wc1 - wc0) > FULL_SHARE * h * w:
            return self._store(key, m, func(m))
        part = func(m[wr0:wr1, wc0:wc1])
        r0, r1 = max(lo_r - k, 0), min(hi_r + k, h)
        c0, c1 = max(lo_c - k, 0), min(hi_c + k, w)
        out = previous.copy()
        out[r0:r1, c0:c1] = part[r0 - wr0 : r1 - wr0, c0 - wc0 : c1 - wc0]
        self.window_updates += 1
        return self._store(key, m, out, full=False)

    def _store(
        self, key: Hashable, mask: np.ndarray, out: np.ndarray, full: bool = True
    ) -> np.ndarray:
        if full:
            self.full_updates += 1
            if out.base is not None or not out.flags.writeable:
                out = out.copy()  # the cache owns what it hands out read-only
        out.flags.writeable = False
        self._entries[key] = (mask.copy(), out)
        while len(self._entries) > self.slots:
            del self._entries[next(iter(self._entries))]  # the least recently used
        return out
