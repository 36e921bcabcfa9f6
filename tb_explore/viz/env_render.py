"""The Gymnasium environment's picture: the robot's map, its path and pose, as an RGB array.

Numpy only (no matplotlib), so rendering every step stays cheap. Colours follow map_saver's
greys: free near white, occupied black, unknown (and undecided) grey; +y points up.
"""

from __future__ import annotations

import math

import numpy as np

from tb_explore.msgs import OccupancyGrid, Pose2D

FREE_RGB = (254, 254, 254)
OCCUPIED_RGB = (0, 0, 0)
UNKNOWN_RGB = (205, 205, 205)
PATH_RGB = (40, 110, 220)
ROBOT_RGB = (240, 120, 20)
HEADING_RGB = (120, 30, 0)
MARGIN = 0.25  # [m] shown around the world's extent


def _crop(
    grid: OccupancyGrid, extent: tuple[float, float, float, float] | None
) -> tuple[int, int, int, int]:
    """(row0, row1, col0, col1) of the map cells covering ``extent`` plus MARGIN."""
    h, w = grid.data.shape
    if extent is None:
        return 0, h, 0, w
    res = grid.info.resolution
    ox, oy = grid.info.origin.x, grid.info.origin.y
    xmin, xmax, ymin, ymax = extent
    c0 = max(0, int(math.floor((xmin - MARGIN - ox) / res)))
    c1 = min(w, int(math.ceil((xmax + MARGIN - ox) / res)))
    r0 = max(0, int(math.floor((ymin - MARGIN - oy) / res)))
    r1 = min(h, int(math.ceil((ymax + MARGIN - oy) / res)))
    if c1 <= c0 or r1 <= r0:
        return 0, h, 0, w
    return r0, r1, c0, c1


def map_picture(
    grid: OccupancyGrid,
    *,
    extent: tuple[float, float, float, float] | None = None,
    path: np.ndarray | None = None,
    pose: Pose2D | None = None,
    robot_radius: float = 0.178,
    scale: int = 4,
    free_below: int = 19,
    occupied_above: int = 65,
) -> np.ndarray:
    """An RGB picture (uint8, H x W x 3) of ``grid`` cropped to ``extent`` (xmin, xmax, ymin,
    ymax) [m] plus a margin, ``scale`` pixels per cell, with ``path`` ((N, 2) [m], map frame)
    and the robot's disc of ``robot_radius`` [m] and heading at ``pose``.

    A cell is free when its value is in 0..``free_below``, occupied above
    ``occupied_above``, unknown otherwise.
    """
    r0, r1, c0, c1 = _crop(grid, extent)
    data = grid.data[r0:r1, c0:c1]
    cells = np.empty(data.shape + (3,), np.uint8)
    cells[:] = UNKNOWN_RGB
    cells[(data >= 0) & (data <= free_below)] = FREE_RGB
    cells[data > occupied_above] = OCCUPIED_RGB
    img = np.repeat(np.repeat(cells[::-1], scale, axis=0), scale, axis=1)
    height, width = img.shape[:2]
    res = grid.info.resolution
    x0 = grid.info.origin.x + c0 * res  # [m] left edge of the picture
    y1 = grid.info.origin.y + r1 * res  # [m] top edge
    px_per_m = scale / res

    def to_px(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return (y1 - y) * px_per_m, (x - x0) * px_per_m  # (row, col), fractional

    if path is not None and len(path):
        rows, cols = to_px(path[:, 0], path[:, 1])
        ri, ci = np.floor(rows).astype(np.int64), np.floor(cols).astype(np.int64)
        for dr in (0, 1):  # 2 x 2 dots: consecutive 10 Hz poses join into a line
            for dc in (0, 1):
                r, c = ri + dr, ci + dc
                ok = (r >= 0) & (r < height) & (c >= 0) & (c < width)
                img[r[ok], c[ok]] = PATH_RGB
    if pose is not None:
        pr, pc = to_px(np.array(pose.x), np.array(pose.y))
        rad = robot_radius * px_per_m
        lo_r, hi_r = max(0, int(pr - rad) - 1), min(height, int(pr + rad) + 2)
        lo_c, hi_c = max(0, int(pc - rad) - 1), min(width, int(pc + rad) + 2)
        if lo_r < hi_r and lo_c < hi_c:
            rr, cc = np.ogrid[lo_r:hi_r, lo_c:hi_c]
            disc = (rr + 0.5 - pr) ** 2 + (cc + 0.5 - pc) ** 2 <= rad * rad
            img[lo_r:hi_r, lo_c:hi_c][disc] = ROBOT_RGB
        steps = np.linspace(0.0, rad, max(2, int(rad) + 1))
        hr = np.floor(pr - 0.5 - steps * math.sin(pose.theta)).astype(np.int64)
        hc = np.floor(pc - 0.5 + steps * math.cos(pose.theta)).astype(np.int64)
        for dr in (0, 1):  # 2 px wide
            for dc in (0, 1):
                r, c = hr + dr, hc + dc
                ok = (r >= 0) & (r < height) & (c >= 0) & (c < width)
                img[r[ok], c[ok]] = HEADING_RGB
    return np.ascontiguousarray(img)
