"""The world as tb_explore sees it after loading: models made of primitive shapes, world poses.

Everything here is plain data (numpy + stdlib). The SDF loader (``world.sdf``) produces it,
the simulator (``sim``) turns it into PyBullet bodies, and ``world.truth`` rasterises it into
the ground-truth occupancy used by the metrics and plots.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from tb_explore.msgs import Pose2D

GeometryKind = Literal["box", "cylinder", "sphere", "plane", "mesh"]


@dataclass(frozen=True)
class Transform:
    """A rigid pose in the world frame: position [m] and unit quaternion (x, y, z, w)."""

    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quaternion: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)

    def matrix(self) -> np.ndarray:
        """4x4 homogeneous matrix."""
        x, y, z, w = self.quaternion
        rot = np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
            ]
        )
        out = np.eye(4)
        out[:3, :3] = rot
        out[:3, 3] = self.position
        return out


@dataclass(frozen=True)
class Geometry:
    """One collision or visual shape, already placed in the world frame.

    ``size`` by kind: box (sx, sy, sz) [m]; cylinder (radius, length) [m], axis along the
    shape's local z; sphere (radius,) [m]; plane (nx, ny, nz, sx, sy); mesh: (scale x, y, z)
    with ``mesh_path`` an existing file.
    """

    kind: GeometryKind
    pose: Transform
    size: tuple[float, ...]
    mesh_path: str | None = None
    rgba: tuple[float, float, float, float] = (0.7, 0.7, 0.7, 1.0)


@dataclass(frozen=True)
class Link:
    """A rigid link of a model: its world pose and its shapes (world poses too)."""

    name: str
    pose: Transform
    collisions: tuple[Geometry, ...] = ()
    visuals: tuple[Geometry, ...] = ()
    mass: float = 1.0  # [kg] used only when the model is not static


@dataclass(frozen=True)
class Model:
    """A world model (a wall set, a box, a cylinder, the ground plane ...)."""

    name: str
    static: bool
    links: tuple[Link, ...] = ()

    @property
    def is_ground(self) -> bool:
        """True when the model holds only planes (the floor)."""
        shapes = [g for link in self.links for g in link.collisions]
        return bool(shapes) and all(g.kind == "plane" for g in shapes)


@dataclass(frozen=True)
class World:
    """A loaded world: its models and where the robot starts by default."""

    name: str
    source: str  # file the world came from
    models: tuple[Model, ...] = ()
    start: Pose2D | None = None  # saved pose of the robot model, or None (the origin)
    robot: str | None = None  # name of the model taken for the robot and removed, if any
    warnings: tuple[str, ...] = field(default=())  # problems that were skipped, one line each

    @property
    def obstacles(self) -> tuple[Model, ...]:
        """Every model except the floor."""
        return tuple(m for m in self.models if not m.is_ground)
