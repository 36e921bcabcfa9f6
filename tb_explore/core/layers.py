"""Per-cell updates of a costmap layer from an occupancy map (values -1 unknown, 0..100)."""

from __future__ import annotations

import math

import numpy as np

from tb_explore.core._grid_kernels import remember_cells


def remember_obstacles(
    memory: np.ndarray, data: np.ndarray, occupied_value: int, forget: float
) -> int | None:
    """Update the bool obstacle ``memory`` (same shape as the map ``data``) in place: a
    cell of value >= ``occupied_value`` is remembered, a known cell of value below
    ``forget`` is forgotten. Returns the number of known cells (value >= 0) when the
    compiled pass ran (int8 data, 0 < ``forget`` <= 127), else None."""
    if not (
        data.dtype == np.int8
        and 0.0 < forget <= 127.0
        and memory.flags.c_contiguous
        and data.flags.c_contiguous
        and memory.shape == data.shape
    ):
        memory |= data >= occupied_value
        memory &= ~((data >= 0) & (data < forget))
        return None
    # known and below ``forget`` <=> 0 <= value < ceil(forget): one unsigned compare (-1
    # and every other negative value read >= 128 as uint8)
    keep_from = int(math.ceil(forget))
    return int(remember_cells(memory.reshape(-1), data.reshape(-1), int(occupied_value), keep_from))
