"""The unknown space behind a frontier: how far it reaches and what bounds it.

Used to tell a frontier that leads only into the inside of obstacles (see
:func:`tb_explore.control.explore.scoring.interior_flags`). Grids are indexed
``[row, col]``; cells are ``(row, col)`` integer pairs.
"""

from __future__ import annotations

import numpy as np

from tb_explore.core._grid_kernels import flood_behind


def unknown_behind(
    space: np.ndarray,
    roomy: np.ndarray,
    obstacles: np.ndarray,
    known_free: np.ndarray,
    cells: np.ndarray,
    window: tuple[int, int, int, int],
    steps: int,
) -> tuple[bool, int, int]:
    """Follow the ``space`` cells (bool grid) among ``cells`` (K, 2), 4-connected through
    ``space`` within ``window`` (r0, r1, c0, c1; it holds ``cells``), up to ``steps``
    cells deep. Returns ``(True, 0, 0)`` when the followed space reaches a ``roomy``
    cell, else ``(False, obstacles, known free)``: the counts of ``obstacles`` and
    ``known_free`` cells on the ring around the followed space and ``cells`` (those
    one 4-neighbour away, or among ``cells``, and not followed)."""
    r0, r1, c0, c1 = (int(v) for v in window)
    found, n_obst, n_free = flood_behind(
        np.ascontiguousarray(space, bool),
        np.ascontiguousarray(roomy, bool),
        np.ascontiguousarray(obstacles, bool),
        np.ascontiguousarray(known_free, bool),
        np.ascontiguousarray(cells, np.int64).reshape(-1, 2),
        r0,
        r1,
        c0,
        c1,
        int(steps),
    )
    return bool(found), int(n_obst), int(n_free)
