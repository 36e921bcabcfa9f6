"""Render shortcuts: the scan band is bit-identical with and without each of them."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from conftest import arena_world, box_model, cylinder_model

from tb_explore.config import Config
from tb_explore.msgs import Pose2D
from tb_explore.sim.culling import Shortcuts, _nearest
from tb_explore.sim.quiet import pybullet
from tb_explore.world.model import Model

ONLY = {
    name: dataclasses.replace(Shortcuts.none(), **{name: True})
    for name in ("floor", "robot", "far", "occluded", "duplicates")
}


def cluttered_world():
    """Arena with boxes behind boxes, a duplicate, a wall beside the start and a far pillar."""
    extra: tuple[Model, ...] = (
        box_model("front", 1.0, 0.0, 0.2, 1.2, 0.6),
        box_model("behind", 1.8, 0.1, 0.3, 0.5, 0.8),  # hidden by "front" from the origin
        box_model("behind_twin", 1.8, 0.1, 0.3, 0.5, 0.8),  # exact duplicate
        box_model("side", 0.0, 0.6, 2.5, 0.1, 0.5),  # runs past the camera: straddles it
        box_model("low", -1.0, -1.0, 0.6, 0.6, 0.15),  # under the scan plane
        cylinder_model("pillar", 2.4, -1.5, 0.15, 1.0),
        cylinder_model("post", -2.0, 1.0, 0.1, 1.0),
        box_model("turned", 1.2, -1.6, 0.4, 0.3, 0.7, yaw=0.6),
    )
    return arena_world(6.0, extra)  # far walls beyond 5 m from much of the room


def poses(n: int, seed: int = 3) -> list[Pose2D]:
    rng = np.random.default_rng(seed)
    fixed = [Pose2D(0.0, 0.0, 0.0), Pose2D(0.0, 0.0, math.pi), Pose2D(-0.5, 0.3, 0.2)]
    xy = rng.uniform(-2.5, 2.5, (n, 2))
    theta = rng.uniform(-math.pi, math.pi, n)
    rand = [Pose2D(float(x), float(y), float(t)) for (x, y), t in zip(xy, theta, strict=True)]
    return fixed + rand


def band_at(sim, pose: Pose2D, pitch: float = 0.0) -> np.ndarray:
    """The published band depth with the robot placed at ``pose`` (pitched down by ``pitch``)."""
    sim._place(pose)
    if pitch:
        pos, orn = pybullet.getBasePositionAndOrientation(sim.body, physicsClientId=sim.client)
        tilt = pybullet.getQuaternionFromEuler([0.0, pitch, pose.theta])
        pybullet.resetBasePositionAndOrientation(
            sim.body, [pos[0], pos[1], pos[2] + 0.05], tilt, physicsClientId=sim.client
        )
    return sim.render_depth().data


@pytest.mark.parametrize("name", [*ONLY, "all"])
def test_band_identical_with_each_shortcut(make_sim, name: str) -> None:
    """Along a path of poses the band depth equals the plain render bit for bit."""
    world = cluttered_world()
    plain = make_sim(world, shortcuts=Shortcuts.none())
    cut = make_sim(world, shortcuts=Shortcuts() if name == "all" else ONLY[name])
    for pose in poses(25):
        a, b = band_at(plain, pose), band_at(cut, pose)
        np.testing.assert_array_equal(a, b, err_msg=f"{name} at {pose}")
    stats = cut.cull_stats
    if name in ("all", "occluded", "far", "duplicates"):
        assert stats.drawn_parts < stats.renders * len(cut.built.parts)  # something was culled


def test_band_identical_while_tilted(make_sim) -> None:
    """Pitched 6 deg down the band sees the floor: the floor shortcut then draws it."""
    world = cluttered_world()
    plain = make_sim(world, shortcuts=Shortcuts.none())
    cut = make_sim(world)
    seen_floor = 0
    for pose in poses(8, seed=5):
        a = band_at(plain, pose, pitch=math.radians(6.0))
        b = band_at(cut, pose, pitch=math.radians(6.0))
        np.testing.assert_array_equal(a, b)
        seen_floor += int(cut._culler._floor_shown[0])
    assert seen_floor > 0


def test_sequence_of_a_driven_run_is_identical(make_sim) -> None:
    """Driving with the same commands gives the same scans with and without shortcuts."""
    from tb_explore.msgs import Twist

    world = cluttered_world()
    sims = [make_sim(world, start=Pose2D(-0.8, -0.3, 0.3), shortcuts=s) for s in (
        Shortcuts.none(), Shortcuts())]  # fmt: skip
    scans: list[list[np.ndarray]] = [[], []]
    for k in range(40):
        cmd = Twist.from_vw(0.2 if k % 8 < 5 else 0.0, 0.5 if k % 8 >= 4 else -0.1)
        for sim, out in zip(sims, scans, strict=True):
            sim.apply(cmd)
            sim.advance(0.1)
            out.append(sim.sense().scan.ranges)
    for a, b in zip(*scans, strict=True):
        np.testing.assert_array_equal(a, b)
    assert sims[0].true_pose() == sims[1].true_pose()


def test_part_bounds_hold_for_every_part(make_sim) -> None:
    """Each part drawn alone writes only inside its predicted columns, no nearer than zmin."""
    sim = make_sim(cluttered_world(), shortcuts=Shortcuts(occluded=True))
    cul = sim._culler
    cam = sim._camera
    near, far = cam.cfg.clip_near, cam.cfg.clip_far
    checked = 0
    for pose in poses(10, seed=11):
        sim._place(pose)
        pos, rot = sim._camera_pose()
        never, c0, c1, zmin = cul._classify(pos, rot)
        cul.show_all()
        for k in range(len(cul._floors)):
            cul._show_floor(k, False)
        cul._show_robot(False)
        for i in range(len(cul._parts)):
            cul._show_part(i, False)
        for i in range(len(cul._parts)):
            cul._show_part(i, True)
            buf = cam.render_buffer(pos, rot)
            cul._show_part(i, False)
            drawn = buf < 1.0 - 1e-6
            if never[i]:
                z = far * near / (far - (far - near) * buf[drawn])
                assert drawn.sum() == 0 or z.min() >= cam.cfg.max_depth  # NaN when published
                continue
            cols = np.flatnonzero(drawn.any(axis=0))
            if cols.size:
                checked += 1
                assert c0[i] <= cols.min() and cols.max() <= c1[i]
                z = far * near / (far - (far - near) * buf[drawn])
                assert z.min() >= _nearest(zmin[i])  # the margin the culler relies on
        cul.show_all()
    assert checked > 20


def test_shortcuts_off_in_gui_default() -> None:
    """Shortcuts.none() turns everything off; the default turns everything on."""
    assert not Shortcuts.none().any and Shortcuts().any
    assert Config().sim.physics_hz == 240.0


def test_lean_robot_drives_bit_identically(make_sim) -> None:
    """Dropping the shielded collision shapes changes nothing while driving in a room."""
    from tb_explore.msgs import Twist

    world = cluttered_world()
    full = make_sim(world, start=Pose2D(-0.8, -0.3, 0.3), shortcuts=Shortcuts.none())
    lean = make_sim(world, start=Pose2D(-0.8, -0.3, 0.3), shortcuts=Shortcuts(lean_robot=True))
    assert full.lean is None and lean.lean is not None
    assert "plate_top_link" in lean.lean.links and "wheel_left_link" not in lean.lean.links
    for k in range(30):
        cmd = Twist.from_vw(0.25 if k % 10 < 6 else 0.0, 0.5 if k % 10 >= 5 else -0.2)
        for sim in (full, lean):
            sim.apply(cmd)
            sim.advance(0.1)
        assert full.true_pose() == lean.true_pose()


def test_lean_robot_refused_under_an_overhang(make_sim) -> None:
    """A slab floating at plate height (a table top) keeps the full collision shapes."""
    from tb_explore.world.model import Geometry, Link, Transform

    pose = Transform((1.5, 0.0, 0.3))
    slab = Geometry("box", pose, (0.6, 0.6, 0.05))
    table = Model("table", True, (Link("top", pose, (slab,), (slab,)),))
    sim = make_sim(arena_world(3.0, (table,)))
    assert sim.lean is None
    assert make_sim(arena_world(3.0)).lean is not None
