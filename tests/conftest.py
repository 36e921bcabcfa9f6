"""Shared test fixtures: hand-built worlds and a simulator fixture that always disconnects."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator

import pytest

from tb_explore.config import Config
from tb_explore.msgs import Pose2D
from tb_explore.world.model import Geometry, Link, Model, Transform, World


def ground_model() -> Model:
    """A 100 x 100 m floor plane at z = 0."""
    g = Geometry("plane", Transform(), (0.0, 0.0, 1.0, 100.0, 100.0))
    return Model("ground_plane", True, (Link("link", Transform(), (g,), ()),))


def box_model(
    name: str,
    x: float,
    y: float,
    sx: float,
    sy: float,
    sz: float,
    yaw: float = 0.0,
    static: bool = True,
    mass: float = 1.0,
) -> Model:
    """A box of size (sx, sy, sz) [m] standing on the floor, centred at (x, y), turned by yaw."""
    q = (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))
    pose = Transform((x, y, sz / 2.0), q)
    g = Geometry("box", pose, (sx, sy, sz))
    return Model(name, static, (Link("link", pose, (g,), (g,), mass),))


def cylinder_model(name: str, x: float, y: float, radius: float, height: float) -> Model:
    """A static upright cylinder on the floor."""
    pose = Transform((x, y, height / 2.0))
    g = Geometry("cylinder", pose, (radius, height))
    return Model(name, True, (Link("link", pose, (g,), (g,)),))


def arena_world(half: float = 3.0, extra: tuple[Model, ...] = (), name: str = "arena") -> World:
    """A floor and four 1 m high walls, 0.1 m thick, with inner faces at +/- (half - 0.05)."""
    t, h = 0.1, 1.0
    walls = (
        box_model("wall_n", 0.0, half, 2 * half, t, h),
        box_model("wall_s", 0.0, -half, 2 * half, t, h),
        box_model("wall_e", half, 0.0, t, 2 * half, h),
        box_model("wall_w", -half, 0.0, t, 2 * half, h),
    )
    return World(name, "<test>", (ground_model(), *walls, *extra))


@pytest.fixture
def make_sim() -> Iterator[Callable[..., object]]:
    """Factory ``make_sim(world, start=None, config=None, **kw)``; every sim is closed after."""
    from tb_explore.sim.simulation import Simulation

    sims: list[Simulation] = []

    def factory(
        world: World, start: Pose2D | None = None, config: Config | None = None, **kw: object
    ) -> Simulation:
        sim = Simulation(world, config or Config(), start=start, **kw)
        sims.append(sim)
        return sim

    yield factory
    for sim in sims:
        sim.close()
