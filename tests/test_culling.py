"""Render shortcuts: the scan band is bit-identical with and without each of them."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from conftest import arena_world, box_model, cylinder_model

from tb_explore.config import Config
from tb_explore.msgs import Pose2D
from tb_explore.sim import _cull_kernel as kern
from tb_explore.sim.camera import mount_rotation
from tb_explore.sim.culling import CLIP_TOL, Shortcuts, _nearest
from tb_explore.sim.pybullet_gateway import pybullet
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
    """The published band depth with the robot placed at ``pose`` and the camera mounted
    pitched down by ``pitch`` [rad] more than the URDF says."""
    sim._place(pose)
    sim._cam_rot = mount_rotation(sim.robot.camera_yaw, sim.robot.camera_pitch + pitch)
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
    """A camera mounted 6 deg down sees the floor in its band: the floor shortcut draws it."""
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


def test_lean_robot_leaves_no_file_behind(make_sim, tmp_path, monkeypatch) -> None:
    """The lean URDF goes through a temporary folder that is gone once the robot is loaded
    (every run used to leave one in /tmp)."""
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    sim = make_sim(arena_world(3.0), shortcuts=Shortcuts(lean_robot=True))
    assert sim.lean is not None
    assert list(tmp_path.iterdir()) == []


def test_lean_robot_refused_under_an_overhang(make_sim) -> None:
    """A slab floating at plate height (a table top) keeps the full collision shapes."""
    from tb_explore.world.model import Geometry, Link, Transform

    pose = Transform((1.5, 0.0, 0.3))
    slab = Geometry("box", pose, (0.6, 0.6, 0.05))
    table = Model("table", True, (Link("top", pose, (slab,), (slab,)),))
    sim = make_sim(arena_world(3.0, (table,)))
    assert sim.lean is None
    assert make_sim(arena_world(3.0)).lean is not None


# ---------------------------------------------------------------- reference bounds (3D)
def _distinct_axes(planes: tuple[int, ...]) -> bool:
    faces = [x for x in planes if x < 6]
    return len({x % 3 for x in faces}) == len(faces)


TRIPLES = np.array(
    [
        (i, j, k)
        for i in range(9)
        for j in range(i + 1, 9)
        for k in range(j + 1, 9)
        if _distinct_axes((i, j, k)) and (i, j, k) != (6, 7, 8)
    ]
)  # the triples of a clipped box's 9 planes (faces 0-5, near/left/right 6-8) that can meet


def reference_bounds(corners: np.ndarray, pos: np.ndarray, rot: np.ndarray, k: np.ndarray):
    """(outside, empty, cmin, cmax, zc) by enumerating the vertices of each clipped 3D box.

    The box's 6 faces and the 3 planes of the columns' view (near, left, right), meeting
    three at a time; a vertex counts when it satisfies all 9 planes.
    """
    near_in, left, right = k[kern.K_NEAR_IN], k[kern.K_LEFT], k[kern.K_RIGHT]
    fa = np.array([[-1.0, 0.0, 0.0], [-left, 1.0, 0.0], [right, -1.0, 0.0]])
    fb = np.array([-near_in, 0.0, 0.0])
    rows = np.array([[-k[kern.K_UP], 0.0, 1.0], [k[kern.K_DOWN], 0.0, -1.0]])
    q = (corners - pos) @ rot
    planes = np.vstack([fa, rows])
    outside = ((q @ planes.T - np.r_[fb, 0.0, 0.0]) > 0.0).all(axis=1).any(axis=1)
    edges = np.stack([q[:, 4] - q[:, 0], q[:, 2] - q[:, 0], q[:, 1] - q[:, 0]], axis=1)
    length = np.linalg.norm(edges, axis=2)
    axes = edges / np.where(length > 0, length, 1.0)[..., None]  # rows: unit box axes
    c = np.einsum("ijk,ik->ij", axes, q.mean(axis=1))
    half = length / 2.0
    n = len(corners)
    a = np.empty((n, 9, 3))
    b = np.empty((n, 9))
    a[:, 0:3], b[:, 0:3] = axes, c + half
    a[:, 3:6], b[:, 3:6] = -axes, half - c
    a[:, 6:], b[:, 6:] = fa, fb
    t = TRIPLES
    m3 = np.stack([a[:, t[:, 0]], a[:, t[:, 1]], a[:, t[:, 2]]], axis=2)  # (n, 84, 3, 3)
    rhs = np.stack([b[:, t[:, 0]], b[:, t[:, 1]], b[:, t[:, 2]]], axis=2)
    det = np.linalg.det(m3)
    ok = np.abs(det) > 1e-12
    m3[~ok] = np.eye(3)
    x = np.linalg.solve(m3, rhs[..., None])[..., 0]  # (n, 84, 3)
    slack = np.einsum("ntj,nkj->ntk", x, a) - b[:, None, :]
    ok &= (slack <= 1e-9 * (1.0 + np.abs(b[:, None, :]))).all(axis=2)
    empty = ~ok.any(axis=1)
    fx = np.where(ok, x[..., 0], 1.0)
    u = k[kern.K_CX] - k[kern.K_FX] * x[..., 1] / fx
    cmin = np.where(ok, u, np.inf).min(axis=1)
    cmax = np.where(ok, u, -np.inf).max(axis=1)
    zc = np.where(ok, x[..., 0], np.inf).min(axis=1)
    return outside, empty, cmin, cmax, zc


def random_boxes(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 8, 3) corners of boxes of random size, place and attitude (a third upright)."""
    out = np.empty((n, 8, 3))
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    for i in range(n):
        half = rng.uniform(0.005, 1.5, 3)
        if i % 3 == 0:
            yaw = rng.uniform(-math.pi, math.pi)
            quat = np.array([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])
        else:
            quat = rng.normal(size=4)
        rot = np.array(pybullet.getMatrixFromQuaternion(quat / np.linalg.norm(quat))).reshape(3, 3)
        center = np.r_[rng.uniform(-4.0, 4.0, 2), rng.uniform(-0.5, 1.5)]
        out[i] = (signs * half) @ rot.T + center
    return out


def random_camera(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A camera near the origin at 0.3 m, any heading, tilted by up to 0.3 rad."""
    pos = np.r_[rng.uniform(-0.5, 0.5, 2), 0.3]
    roll, pitch = rng.uniform(-0.3, 0.3, 2) * (rng.uniform() < 0.7)
    quat = pybullet.getQuaternionFromEuler([roll, pitch, rng.uniform(-math.pi, math.pi)])
    return pos, np.array(pybullet.getMatrixFromQuaternion(quat)).reshape(3, 3)


def classify_fresh(cul, corners: np.ndarray, pos: np.ndarray, rot: np.ndarray):
    """The classify kernel on ``corners`` with nothing hidden, guessed or duplicated before:
    returns its outputs (never, c0, c1, zmin) and the raw bounds (c0, c1, z) per part."""
    n = corners.shape[0]
    zeros = np.zeros(n, dtype=bool)
    outs = [np.zeros(n, dtype=bool), np.zeros(n, np.int64), np.zeros(n, np.int64), np.zeros(n)]
    raw = np.zeros((n, 3))
    kern.classify(
        corners,
        pos,
        rot,
        cul._k,
        kern.EDGES,
        cul._plane_data,
        cul._corner_rays,
        zeros,
        zeros,
        zeros,
        *outs,
        raw,
        np.zeros(n, dtype=bool),
        np.zeros(1, dtype=bool),
    )
    return outs, raw


def test_kernel_bounds_equal_the_3d_vertex_enumeration(make_sim) -> None:
    """The 2D clipping gives the same columns and nearest depth as clipping the 3D box."""
    cul = make_sim(arena_world(3.0))._culler
    rng = np.random.default_rng(7)
    n = 60
    clipped = empty_seen = 0
    for _ in range(40):
        corners = random_boxes(rng, n)
        pos, rot = random_camera(rng)
        outs, raw = classify_fresh(cul, corners, pos, rot)
        outside, empty, cmin, cmax, zc = reference_bounds(corners, pos, rot, cul._k)
        assert (np.isinf(raw[outside]).all()) and (outs[0][outside]).all()
        inside = ~outside
        np.testing.assert_array_equal(np.isinf(raw[inside, 2]), empty[inside])
        both = inside & ~empty
        for got, ref in ((raw[:, 0], cmin), (raw[:, 1], cmax)):  # [px]
            np.testing.assert_allclose(got[both], ref[both], rtol=0, atol=1e-6)
        np.testing.assert_allclose(raw[both, 2], zc[both], rtol=0, atol=1e-9)  # [m]
        clipped += int(both.sum())
        empty_seen += int((inside & empty).sum())
    assert clipped > 300 and empty_seen > 10  # both cases exercised


def test_kernel_bounds_are_conservative_at_the_tolerance(make_sim) -> None:
    """A box just touching the view is kept (the tolerance accepts, never rejects)."""
    cul = make_sim(arena_world(3.0))._culler
    k = cul._k
    # a thin box whose near face lies exactly on the left boundary ray, 2 m ahead
    left = k[kern.K_LEFT]
    d = np.array([1.0, left, 0.0]) / math.hypot(1.0, left)  # along the left boundary
    normal = np.array([-d[1], d[0], 0.0])  # points out of the view
    signs = np.array([[sx, sy, sz] for sx in (0, 1) for sy in (0, 1) for sz in (-1, 1)])
    corners = (
        2.0 * d
        + signs[:, :1] * 0.5 * d
        + signs[:, 1:2] * 0.3 * normal
        + signs[:, 2:] * np.array([0.0, 0.0, 0.2])
    )[None]
    assert CLIP_TOL > 0
    outs, raw = classify_fresh(cul, corners, np.zeros(3), np.eye(3))
    assert not outs[0][0] and outs[1][0] == 0  # kept, at the left edge
    assert raw[0, 2] == pytest.approx(2.0 * d[0], abs=1e-9)


def test_occlusion_kernel_matches_a_plain_computation(make_sim) -> None:
    """Reveal and guess from the kernel equal a direct numpy computation on random data."""
    cul = make_sim(arena_world(3.0))._culler
    k = cul._k
    rng = np.random.default_rng(2)
    near, far, w, n = k[kern.K_CLIP_NEAR], k[kern.K_CLIP_FAR], 640, 30
    for _ in range(30):
        buf = rng.uniform(0.9, 1.0, (10, w))
        buf[:, rng.integers(0, w, 100)] = 1.0  # background columns
        c0 = rng.integers(0, w, n)
        c1 = np.minimum(c0 + rng.integers(0, 200, n), w - 1)
        zmin = rng.uniform(0.5, 12.0, n)
        never, dup, shown = rng.uniform(size=(3, n)) < [[0.2], [0.1], [0.5]]
        reveal = np.zeros(n, np.int64)
        guess = np.zeros(n, dtype=bool)
        count = kern.occlusion(buf, c0, c1, zmin, never, dup, shown, k, np.zeros(w), reveal, guess)
        d = buf.max(axis=0)
        col = np.where(d >= 1 - 1e-6, np.inf, far * near / (far - (far - near) * d))
        want_reveal, want_guess = [], np.zeros(n, dtype=bool)
        for i in range(n):
            if never[i] or dup[i]:
                continue
            limit = _nearest(zmin[i])
            hidden = col[c0[i] : c1[i] + 1].max() < limit
            if not hidden and not shown[i]:
                want_reveal.append(i)
            g = col[max(c0[i] - 40, 0) : min(c1[i] + 40, w - 1) + 1].max()
            want_guess[i] = hidden and g < limit - 0.05
        assert reveal[:count].tolist() == want_reveal
        np.testing.assert_array_equal(guess, want_guess)


def test_tiny_near_plane_turns_per_view_culling_off(make_sim) -> None:
    """With clip_near under a millimetre the view's margin plane would sit behind the camera:
    the culler then classifies nothing per view (and the band still matches)."""
    cfg = Config()
    cfg = dataclasses.replace(cfg, camera=dataclasses.replace(cfg.camera, clip_near=0.001))
    world = cluttered_world()
    plain = make_sim(world, config=cfg, shortcuts=Shortcuts.none())
    cut = make_sim(world, config=cfg)
    assert not cut._culler._per_view
    for pose in poses(3):
        np.testing.assert_array_equal(band_at(plain, pose), band_at(cut, pose))
