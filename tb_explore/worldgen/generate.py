"""Random contest-like worlds: a walled 6 x 6 m arena with rooms, open space, clutter or a maze.

Every world holds boxes and cylinders (key obstacles, tall enough for the scan), one low
obstacle under the scan plane (like the course's red brick wall) and a start pose with room
around it, stored as a geometry-free ``mobile_base`` model that the loader turns into the
default start. World ``i`` of a batch depends only on (kind, seed, i).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tb_explore.msgs import Pose2D
from tb_explore.worldgen.sdf_writer import BoxSpec, CylinderSpec, Shape, world_xml

KINDS = ("rooms", "open", "clutter", "maze")

HALF = 3.0  # [m] half side of the arena's free interior
WALL_T = 0.1  # [m] wall thickness
WALL_H = 0.5  # [m] wall height (above the 0.28 m scan plane)
GAP = 0.65  # [m] smallest gap left between obstacles (the robot is 0.356 m wide)
START_CLEARANCE = 0.5  # [m] free radius around the start
WALL_RGBA = (0.75, 0.72, 0.65, 1.0)
LOW_RGBA = (0.7, 0.15, 0.1, 1.0)


@dataclass(frozen=True)
class _Rect:
    """Axis-aligned rectangle used for clearance checks [m]."""

    x0: float
    y0: float
    x1: float
    y1: float

    def distance(self, x: float, y: float) -> float:
        dx = max(self.x0 - x, 0.0, x - self.x1)
        dy = max(self.y0 - y, 0.0, y - self.y1)
        return math.hypot(dx, dy)


def _wall(name: str, x0: float, y0: float, x1: float, y1: float) -> BoxSpec:
    """An axis-aligned wall from (x0, y0) to (x1, y1) (one of the two must be equal)."""
    if abs(y1 - y0) < 1e-9:
        return BoxSpec(
            name, (x0 + x1) / 2, y0, 0.0, abs(x1 - x0) + WALL_T, WALL_T, WALL_H, WALL_RGBA
        )
    return BoxSpec(name, x0, (y0 + y1) / 2, 0.0, WALL_T, abs(y1 - y0) + WALL_T, WALL_H, WALL_RGBA)


def _rect_of(shape: Shape) -> tuple[float, float, float]:
    """(x, y, bounding radius) [m] of a shape."""
    if isinstance(shape, CylinderSpec):
        return shape.x, shape.y, shape.radius
    return shape.x, shape.y, 0.5 * math.hypot(shape.sx, shape.sy)


def _wall_rects(walls: list[BoxSpec]) -> list[_Rect]:
    return [_Rect(w.x - w.sx / 2, w.y - w.sy / 2, w.x + w.sx / 2, w.y + w.sy / 2) for w in walls]


class _Placer:
    """Rejection sampling of obstacles that keep a drivable gap to walls and each other."""

    def __init__(self, rng: np.random.Generator, walls: list[BoxSpec]) -> None:
        self.rng = rng
        self.rects = _wall_rects(walls)
        self.placed: list[Shape] = []

    def clearance(self, x: float, y: float, r: float) -> float:
        """Free distance [m] between a disc (x, y, r) and everything placed so far."""
        best = min((rect.distance(x, y) for rect in self.rects), default=math.inf) - r
        for shape in self.placed:
            sx, sy, sr = _rect_of(shape)
            best = min(best, math.hypot(x - sx, y - sy) - sr - r)
        return best

    def _random_shape(self, name: str, x: float, y: float, low: bool) -> Shape:
        rng = self.rng
        if low:
            return BoxSpec(
                name, x, y, float(rng.uniform(-math.pi, math.pi)), 1.0, 0.2, 0.2, LOW_RGBA
            )
        if rng.random() < 0.5:
            r = float(rng.uniform(0.12, 0.3))
            return CylinderSpec(name, x, y, r, float(rng.uniform(0.5, 0.8)))
        sx, sy = float(rng.uniform(0.2, 0.9)), float(rng.uniform(0.2, 0.9))
        yaw = float(rng.choice([0.0, float(rng.uniform(-math.pi, math.pi))]))
        return BoxSpec(name, x, y, yaw, sx, sy, float(rng.uniform(0.4, 0.8)))

    def place(self, name: str, low: bool = False, tries: int = 300) -> bool:
        """Place one obstacle somewhere it fits; False when no spot was found."""
        for _ in range(tries):
            x, y = (float(v) for v in self.rng.uniform(-HALF + 0.3, HALF - 0.3, size=2))
            shape = self._random_shape(name, x, y, low)
            _, _, r = _rect_of(shape)
            if self.clearance(x, y, r) >= GAP:
                self.placed.append(shape)
                return True
        return False


def _perimeter() -> list[BoxSpec]:
    h = HALF + WALL_T / 2
    return [
        _wall("wall_south", -h, -h, h, -h),
        _wall("wall_north", -h, h, h, h),
        _wall("wall_west", -h, -h, -h, h),
        _wall("wall_east", h, -h, h, h),
    ]


def _split_wall(
    name: str, fixed: float, a: float, b: float, door: tuple[float, float], vertical: bool
) -> list[BoxSpec]:
    """A wall along x = fixed (vertical) or y = fixed from a to b, with a doorway."""
    parts = []
    for i, (s, e) in enumerate(((a, door[0]), (door[1], b))):
        if e - s > 0.05:
            if vertical:
                parts.append(_wall(f"{name}_{i}", fixed, s, fixed, e))
            else:
                parts.append(_wall(f"{name}_{i}", s, fixed, e, fixed))
    return parts


def _door(rng: np.random.Generator, a: float, b: float) -> tuple[float, float]:
    width = float(rng.uniform(0.9, 1.2))
    s = float(rng.uniform(a + 0.3, b - 0.3 - width))
    return s, s + width


def _rooms(rng: np.random.Generator) -> list[BoxSpec]:
    xs = float(rng.uniform(-0.8, 0.8))
    walls = _split_wall("room_x", xs, -HALF, HALF, _door(rng, -HALF, HALF), vertical=True)
    for side, (a, b) in (("w", (-HALF, xs)), ("e", (xs, HALF))):
        if rng.random() < 0.8:
            ys = float(rng.uniform(-1.0, 1.0))
            walls += _split_wall(f"room_{side}", ys, a, b, _door(rng, a, b), vertical=False)
    return walls


def _maze(rng: np.random.Generator, n: int = 4) -> list[BoxSpec]:
    """A spanning-tree maze on an n x n grid of cells, with a few extra openings (loops)."""
    cell = 2 * HALF / n
    visited = np.zeros((n, n), bool)
    open_edges: set[tuple[tuple[int, int], tuple[int, int]]] = set()
    stack = [(int(rng.integers(n)), int(rng.integers(n)))]
    visited[stack[0]] = True
    while stack:
        i, j = stack[-1]
        nbrs = [
            (i + di, j + dj)
            for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1))
            if 0 <= i + di < n and 0 <= j + dj < n and not visited[i + di, j + dj]
        ]
        if not nbrs:
            stack.pop()
            continue
        nxt = nbrs[int(rng.integers(len(nbrs)))]
        visited[nxt] = True
        open_edges.add(tuple(sorted(((i, j), nxt))))  # type: ignore[arg-type]
        stack.append(nxt)
    walls: list[BoxSpec] = []
    for i in range(n):
        for j in range(n):
            for di, dj in ((1, 0), (0, 1)):
                a, b = (i, j), (i + di, j + dj)
                if b[0] >= n or b[1] >= n or (a, b) in open_edges:
                    continue
                if rng.random() < 0.2:  # an extra opening makes a loop
                    continue
                if di:  # wall between column i and i+1: vertical line
                    x = -HALF + (i + 1) * cell
                    walls.append(
                        _wall(f"maze_v{i}_{j}", x, -HALF + j * cell, x, -HALF + (j + 1) * cell)
                    )
                else:
                    y = -HALF + (j + 1) * cell
                    walls.append(
                        _wall(f"maze_h{i}_{j}", -HALF + i * cell, y, -HALF + (i + 1) * cell, y)
                    )
    return walls


_OBSTACLES = {"rooms": (4, 7), "open": (2, 4), "clutter": (9, 14), "maze": (1, 3)}


def generate_world(kind: str, seed: int, index: int = 0) -> tuple[str, str, Pose2D]:
    """(name, SDF text, start pose) of world ``index`` of kind ``kind`` for ``seed``."""
    if kind not in KINDS:
        raise ValueError(f"unknown world kind '{kind}' (choose from {', '.join(KINDS)})")
    rng = np.random.default_rng([KINDS.index(kind), seed, index])
    walls = _perimeter()
    if kind == "rooms":
        walls += _rooms(rng)
    elif kind == "maze":
        walls += _maze(rng)
    placer = _Placer(rng, walls)
    placer.place("low_brick_wall", low=True, tries=2000)
    lo, hi = _OBSTACLES[kind]
    for k in range(int(rng.integers(lo, hi + 1))):
        placer.place(f"obstacle_{k}")
    start = None
    for _ in range(2000):
        x, y = (float(v) for v in rng.uniform(-HALF + 0.5, HALF - 0.5, size=2))
        if placer.clearance(x, y, 0.0) >= START_CLEARANCE:
            start = Pose2D(x, y, float(rng.uniform(-math.pi, math.pi)))
            break
    if start is None:  # pragma: no cover - the arena always has room for the robot
        raise RuntimeError("no free start pose found")
    name = f"{kind}_{seed}_{index:03d}"
    comment = f"generated by tb_explore: kind={kind} seed={seed} index={index}"
    return name, world_xml(name, walls + placer.placed, start, comment), start


def write_worlds(kind: str, count: int, seed: int, out_dir: Path) -> list[Path]:
    """Write ``count`` worlds into ``out_dir`` and return their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for index in range(count):
        name, text, _ = generate_world(kind, seed, index)
        path = out_dir / f"{name}.sdf"
        path.write_text(text, encoding="utf-8")
        paths.append(path)
    return paths
