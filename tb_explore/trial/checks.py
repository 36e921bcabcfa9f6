"""Checks of a world against a run's config that warn rather than refuse.

``world_warnings`` lists every one-line warning a run's summary.json carries in
``world_warnings``: the loader's (skipped shapes, missing includes), the simulator's (meshes
PyBullet cannot use, the ground plane added to a world without one) and a map too small for
the world (the mapper's square of side ``mapper.size`` centred on the start pose does not
reach every obstacle: what lies beyond is never mapped).
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from tb_explore.config import Config
from tb_explore.msgs import Pose2D
from tb_explore.world.model import Geometry, World


def _rotation(q: tuple[float, ...]) -> np.ndarray:
    x, y, z, w = (float(v) for v in q)
    n = math.sqrt(x * x + y * y + z * z + w * w) or 1.0
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def geometry_xy_bounds(g: Geometry) -> tuple[float, float, float, float] | None:
    """(xmin, xmax, ymin, ymax) [m] of a box around a primitive shape in the world frame;
    None for planes, meshes and shapes with bad numbers."""
    if g.kind == "box" and len(g.size) >= 3:
        half = np.array(g.size[:3], dtype=float) / 2.0
    elif g.kind == "cylinder" and len(g.size) >= 2:
        half = np.array([g.size[0], g.size[0], g.size[1] / 2.0], dtype=float)
    elif g.kind == "sphere" and len(g.size) >= 1:
        half = np.full(3, float(g.size[0]))
    else:
        return None
    if not np.all(np.isfinite(half)) or not all(math.isfinite(v) for v in g.pose.position):
        return None
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    corners = (signs * half) @ _rotation(g.pose.quaternion).T + np.asarray(g.pose.position)
    return (
        float(corners[:, 0].min()),
        float(corners[:, 0].max()),
        float(corners[:, 1].min()),
        float(corners[:, 1].max()),
    )


def world_xy_extent(world: World) -> tuple[float, float, float, float] | None:
    """(xmin, xmax, ymin, ymax) [m] around every obstacle's primitive shapes; None when
    the world has none."""
    bounds = [
        b
        for model in world.obstacles
        for link in model.links
        for g in link.collisions
        if (b := geometry_xy_bounds(g)) is not None
    ]
    if not bounds:
        return None
    arr = np.array(bounds)
    return (
        float(arr[:, 0].min()),
        float(arr[:, 1].max()),
        float(arr[:, 2].min()),
        float(arr[:, 3].max()),
    )


def map_size_warning(world: World, cfg: Config, start: Pose2D) -> str | None:
    """A warning when the map (side ``mapper.size`` [m] centred on ``start``) does not hold
    every obstacle of the world, else None."""
    extent = world_xy_extent(world)
    if extent is None:
        return None
    xmin, xmax, ymin, ymax = extent
    half = cfg.mapper.size / 2.0
    slack = cfg.mapper.resolution  # a cell: the map's edge is rounded to whole cells
    reach = max(start.x - xmin, xmax - start.x, start.y - ymin, ymax - start.y)
    if reach <= half + slack:
        return None
    need = math.ceil(2.0 * reach + 2.0 * cfg.mapper.resolution)
    return (
        f"the map ({cfg.mapper.size:g} m square centred on the start) does not cover the world "
        f"(x {xmin:.1f}..{xmax:.1f} m, y {ymin:.1f}..{ymax:.1f} m): what lies beyond it is "
        f"never mapped; set mapper.size to at least {need} m"
    )


def world_warnings(
    world: World, cfg: Config, start: Pose2D, built_warnings: Iterable[str] = ()
) -> list[str]:
    """Every warning about the world a run should report, once each, in order: the loader's,
    the simulator's (``built_warnings``: ``Simulation.built.warnings``) and the map size's."""
    out: list[str] = []
    for line in (*world.warnings, *built_warnings):
        if line not in out:
            out.append(line)
    size = map_size_warning(world, cfg, start)
    if size is not None:
        out.append(size)
    return out
