"""Simulation: sensor rates, command timeout, start checks, determinism, silence, bad shapes."""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from conftest import arena_world, box_model, cylinder_model

from tb_explore.errors import StartPoseError
from tb_explore.msgs import Pose2D, Twist
from tb_explore.world.model import Geometry, Link, Model, Transform

REPO = Path(__file__).resolve().parents[1]


def test_scan_rate_and_sense_semantics(make_sim) -> None:
    """Scans come at 10 Hz of sim time; sense() hands each new scan over once."""
    sim = make_sim(arena_world())
    first = sim.sense()
    assert first.stamp == 0.0 and first.scan is not None and first.depth is not None
    assert first.depth.row_offset == 235 and first.depth.data.shape == (10, 640)
    stamps = []
    for _ in range(10):
        sim.advance(0.1)
        frame = sim.sense()
        assert frame.scan is not None
        stamps.append(frame.scan.header.stamp)
    assert stamps == pytest.approx([0.1 * (i + 1) for i in range(10)])
    assert sim.time == pytest.approx(1.0)
    again = sim.sense()
    assert again.scan is None and again.depth is None
    assert again.latest_scan.header.stamp == pytest.approx(1.0)
    sim.advance(0.05)
    assert sim.sense().scan is None  # next scan at 1.1 s
    sim.advance(0.05)
    assert sim.sense().scan.header.stamp == pytest.approx(1.1)


def test_command_timeout(make_sim) -> None:
    """A single command lapses after 0.6 s: the robot stops on its own."""
    sim = make_sim(arena_world(), start=Pose2D(-1.0, 0.0, 0.0))
    sim.apply(Twist.from_vw(0.25, 0.0))
    sim.advance(0.5)
    assert sim.true_twist()[0] == pytest.approx(0.25, abs=0.01)
    sim.advance(1.5)
    assert abs(sim.true_twist()[0]) < 0.01
    travelled = sim.true_pose().x + 1.0
    assert travelled == pytest.approx(0.25 * 0.6, abs=0.02)


def test_commands_repeated_at_10hz_keep_driving(make_sim) -> None:
    """Refreshed commands never time out."""
    sim = make_sim(arena_world(), start=Pose2D(-1.0, 0.0, 0.0))
    for _ in range(20):
        sim.apply(Twist.from_vw(0.2, 0.0))
        sim.advance(0.1)
    assert sim.true_twist()[0] == pytest.approx(0.2, abs=0.01)
    assert sim.true_pose().x + 1.0 == pytest.approx(0.4, abs=0.02)


def test_start_inside_a_box_is_refused(make_sim) -> None:
    """Starting inside (or overlapping) an obstacle raises StartPoseError, one line."""
    world = arena_world(3.0, (box_model("crate", 1.0, 1.0, 0.6, 0.6, 0.5),))
    with pytest.raises(StartPoseError) as err:
        make_sim(world, start=Pose2D(1.0, 1.0, 0.0))
    assert "crate" in str(err.value) and "\n" not in str(err.value)
    with pytest.raises(StartPoseError):
        make_sim(world, start=Pose2D(1.0 - 0.3 - 0.1, 1.0, 0.0))  # base edge 8 cm into it
    make_sim(world, start=Pose2D(1.0 - 0.3 - 0.2, 1.0, 0.0)).close()  # 2 cm clear: fine


def test_non_finite_start_is_refused(make_sim) -> None:
    """NaN or Inf in the start pose raises StartPoseError."""
    with pytest.raises(StartPoseError):
        make_sim(arena_world(), start=Pose2D(math.nan, 0.0, 0.0))
    with pytest.raises(StartPoseError):
        make_sim(arena_world(), start=Pose2D(0.0, 0.0, math.inf))


def test_world_start_is_the_default(make_sim) -> None:
    """Without a start argument the world's saved start pose is used."""
    world = arena_world()
    world = type(world)(world.name, world.source, world.models, start=Pose2D(0.5, 0.4, 1.0))
    pose = make_sim(world).true_pose()
    assert (pose.x, pose.y, pose.theta) == pytest.approx((0.5, 0.4, 1.0), abs=1e-3)


def drive_pattern(sim) -> tuple[list[Pose2D], list[np.ndarray]]:
    poses, scans = [], []
    for k in range(30):
        sim.apply(Twist.from_vw(0.25 if k % 10 < 6 else 0.0, 0.5 if k % 10 >= 5 else -0.2))
        sim.advance(0.1)
        frame = sim.sense()
        poses.append(sim.true_pose())
        scans.append(frame.scan.ranges)
    return poses, scans


def test_deterministic(make_sim) -> None:
    """Two simulations fed the same commands give identical poses and scans."""
    world = arena_world(3.0, (cylinder_model("c", 1.0, 0.3, 0.2, 0.5),))
    a = drive_pattern(make_sim(world, start=Pose2D(-0.5, 0.0, 0.1)))
    b = drive_pattern(make_sim(world, start=Pose2D(-0.5, 0.0, 0.1)))
    assert a[0] == b[0]
    for sa, sb in zip(a[1], b[1], strict=True):
        np.testing.assert_array_equal(sa, sb)


def test_true_pose_is_footprint_not_com(make_sim) -> None:
    """Turning on the spot keeps base_footprint in place (the CoM sits 1.5 cm behind it)."""
    sim = make_sim(arena_world(), start=Pose2D(0.3, 0.2, 0.0))
    for _ in range(30):
        sim.apply(Twist.from_vw(0.0, math.pi / 6))
        sim.advance(0.1)
    pose = sim.true_pose()
    assert math.hypot(pose.x - 0.3, pose.y - 0.2) < 0.01
    assert pose.theta == pytest.approx(math.pi / 2, abs=0.1)
    assert sim.camera_offset() == Pose2D(-0.118, 0.0, 0.0)


def test_bad_shapes_are_skipped_with_a_warning(make_sim) -> None:
    """A missing mesh and a zero-size box are skipped with warnings; the rest still works."""
    mesh = Geometry("mesh", Transform((1.0, 1.0, 0.5)), (1.0, 1.0, 1.0), mesh_path="/no/such.dae")
    flat = Geometry("box", Transform((1.0, -1.0, 0.5)), (0.0, 1.0, 1.0))
    bad = Model("bad", True, (Link("link", Transform(), (mesh, flat), (mesh,)),))
    sim = make_sim(arena_world(3.0, (bad,)))
    assert len(sim.built.warnings) == 3
    assert any("/no/such.dae" in w for w in sim.built.warnings)
    sim.advance(0.2)
    assert sim.sense().latest_scan is not None


def test_visual_alpha_is_forced_opaque(make_sim) -> None:
    """A transparent visual still shows in the depth image (alpha forced to 1)."""
    pose = Transform((1.5, 0.0, 0.5))
    g = Geometry("box", pose, (0.2, 0.6, 1.0), rgba=(1.0, 0.0, 0.0, 0.0))
    ghost = Model("ghost", True, (Link("link", pose, (g,), (g,)),))
    sim = make_sim(arena_world(3.0, (ghost,)))
    assert sim.sense().latest_scan.ranges[320] == pytest.approx(1.4 + 0.118, abs=0.01)


def test_silent_in_a_subprocess() -> None:
    """Importing, creating and stepping a simulation prints nothing on stdout or stderr, and
    leaves no file open at exit (ResourceWarnings are shown)."""
    code = textwrap.dedent(
        f"""
        import sys
        sys.path.insert(0, {str(REPO / "tests")!r})
        from conftest import arena_world
        import tb_explore.sim.simulation as s
        from tb_explore.config import Config
        from tb_explore.msgs import Twist
        with s.Simulation(arena_world(), Config()) as sim:
            sim.apply(Twist.from_vw(0.2, 0.1))
            sim.advance(0.5)
            sim.render_depth(full=True)
            sim.sense()
        """
    )
    out = subprocess.run(
        [sys.executable, "-W", "always::ResourceWarning", "-c", code],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=REPO,
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout == "" and out.stderr == ""


def test_verbose_passes_pybullet_output_through() -> None:
    """With verbose the capture is off: PyBullet's own lines reach the terminal."""
    code = textwrap.dedent(
        """
        from tb_explore.sim.pybullet_gateway import captured, pybullet
        with captured(verbose=True):
            c = pybullet.connect(pybullet.DIRECT)
            v = pybullet.createVisualShape(pybullet.GEOM_PLANE, physicsClientId=c)
            pybullet.createMultiBody(0, -1, v, physicsClientId=c)
        pybullet.disconnect(c)
        """
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, cwd=REPO
    )
    assert out.returncode == 0
    assert "URDF_GEOM_PLANE" in out.stdout + out.stderr


def test_captured_output_becomes_warnings(caplog: pytest.LogCaptureFixture) -> None:
    """Problem lines caught from PyBullet are logged as warnings; noise is dropped."""
    from tb_explore.sim.pybullet_gateway import report

    with caplog.at_level("WARNING", logger="tb_explore.sim.pybullet"):
        found = report(
            "pybullet build time: Jan 1 2025\n"
            "b3Warning[examples/Importers/ImportURDFDemo/BulletUrdfImporter.cpp,126]:\n"
            "cannot find file foo.obj\n"
        )
    assert len(found) == 1 and "foo.obj" in found[0]
    assert "foo.obj" in caplog.text


def test_real_pybullet_warning_is_logged(caplog: pytest.LogCaptureFixture) -> None:
    """A b3Warning printed by PyBullet's C code inside captured() becomes a log warning."""
    from tb_explore.sim.pybullet_gateway import captured, pybullet

    with caplog.at_level("WARNING", logger="tb_explore.sim.pybullet"), captured():
        c = pybullet.connect(pybullet.DIRECT)
        v = pybullet.createVisualShape(pybullet.GEOM_PLANE, physicsClientId=c)
        pybullet.createMultiBody(0, -1, v, physicsClientId=c)
        pybullet.disconnect(c)
    assert "URDF_GEOM_PLANE" in caplog.text


def test_capture_reports_each_block_once_and_restores_the_descriptors(
    caplog: pytest.LogCaptureFixture, capfd: pytest.CaptureFixture[str]
) -> None:
    """Each capture reads back only what its own block wrote; fds 1 and 2 come back intact."""
    import ctypes
    import os

    from tb_explore.sim.pybullet_gateway import captured

    libc = ctypes.CDLL(None)
    with caplog.at_level("WARNING", logger="tb_explore.sim.pybullet"):
        with captured():
            libc.printf(b"b3Warning: cannot find first.obj\n")  # buffered C stdio
            os.write(2, b"error: second thing failed\n")
        first = caplog.text
        caplog.clear()
        with captured():
            pass  # nothing written: nothing read back
        assert caplog.text == ""
        with captured(), captured():  # nested: the outer block captures
            os.write(1, b"missing third.png\n")
        third = caplog.text
    assert "first.obj" in first and "second thing" in first
    assert "third.png" in third and "first.obj" not in third
    os.write(1, b"after\n")
    assert capfd.readouterr().out == "after\n"


def run_tool(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(REPO / "tools" / args[0]), *args[1:]],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=REPO,
    )


def test_depth_to_scan_tool_json_and_plot(tmp_path: Path) -> None:
    """tools/depth_to_scan --json prints only the LaserScan; --plot writes a PNG."""
    import json

    png = tmp_path / "scan.png"
    out = run_tool("depth_to_scan", "--world", "practice", "--pose", "0", "0", "0.5",
                   "--json", "--plot", str(png))  # fmt: skip
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert len(data["ranges"]) == 640
    assert data["angle_min"] == pytest.approx(-0.521567, abs=1e-6)
    assert sum(r is None for r in data["ranges"]) >= 24
    assert png.stat().st_size > 10_000


def test_depth_to_scan_tool_bad_world() -> None:
    """A world that cannot be loaded gives one line on stderr and exit code 2."""
    out = run_tool("depth_to_scan", "--world", "no_such_world", "--pose", "0", "0", "0")
    assert out.returncode == 2
    assert out.stdout == "" and len(out.stderr.strip().splitlines()) == 1


def test_bench_sensors_smoke() -> None:
    """tools/bench_sensors --json reports scan and step costs with their ratios."""
    import json

    out = run_tool("bench_sensors", "maze", "--rounds", "2", "--scans", "2", "--steps", "24",
                   "--json")  # fmt: skip
    assert out.returncode == 0, out.stderr
    res = json.loads(out.stdout)
    assert res["scan_ms"] > 0 and res["bare_step_us"] > 0 and res["step_ratio"] > 0


CUBE_OBJ = """v -0.5 -0.5 -0.5
v 0.5 -0.5 -0.5
v 0.5 0.5 -0.5
v -0.5 0.5 -0.5
v -0.5 -0.5 0.5
v 0.5 -0.5 0.5
v 0.5 0.5 0.5
v -0.5 0.5 0.5
f 1 3 2
f 1 4 3
f 5 6 7
f 5 7 8
f 1 2 6
f 1 6 5
f 2 3 7
f 2 7 6
f 3 4 8
f 3 8 7
f 4 1 5
f 4 5 8
"""


def test_meshes_multi_shape_links_and_dynamic_models(make_sim, tmp_path: Path) -> None:
    """A mesh, a two-box link and a pushable box all collide and show in the scan."""
    obj = tmp_path / "cube.obj"
    obj.write_text(CUBE_OBJ)
    mesh_pose = Transform((1.5, 0.8, 0.5))
    mesh = Geometry("mesh", mesh_pose, (0.4, 0.4, 1.0), mesh_path=str(obj))
    a = Geometry("box", Transform((1.5, -0.8, 0.5)), (0.3, 0.3, 1.0))
    b = Geometry("box", Transform((2.5, -0.8, 0.5)), (0.3, 0.3, 1.0))
    models = (
        Model("mesh", True, (Link("link", mesh_pose, (mesh,), (mesh,)),)),
        Model("pair", True, (Link("link", Transform((2.0, -0.8, 0.5)), (a, b), (a, b)),)),
        box_model("crate", 0.6, 0.0, 0.3, 0.3, 0.3, static=False, mass=0.5),
    )
    sim = make_sim(arena_world(3.5, models))
    assert sim.built.warnings == ()
    pts = []
    for theta in (math.atan2(0.8, 1.5 + 0.118), math.atan2(-0.8, 1.5 + 0.118)):
        sim2 = make_sim(arena_world(3.5, models[:2]), start=Pose2D(0.0, 0.0, theta))
        pts.append(float(np.nanmin(sim2.sense().latest_scan.ranges[300:340])))
    assert pts[0] == pytest.approx(math.hypot(1.618, 0.8) - 0.2, abs=0.06)  # mesh cube face
    assert pts[1] == pytest.approx(math.hypot(1.618, 0.8) - 0.15, abs=0.06)  # first box
    for _ in range(30):  # push the crate
        sim.apply(Twist.from_vw(0.2, 0.0))
        sim.advance(0.1)
    assert sim.true_pose().x > 0.35  # the robot went past the crate's old face at 0.45 - 0.178
    from tb_explore.sim.pybullet_gateway import pybullet

    crate = next(b for b, n in sim.built.names.items() if n == "crate/link")
    (x, _, _), _ = pybullet.getBasePositionAndOrientation(crate, physicsClientId=sim.client)
    assert x > 0.7  # pushed along


def _reference_view_matrix(position: np.ndarray, rotation: np.ndarray) -> list[float]:
    """The view matrix as first written (column_stack / eye): the fast one must equal it."""
    forward, left, up = rotation[:, 0], rotation[:, 1], rotation[:, 2]
    gl = np.column_stack((-left, up, -forward))
    v = np.eye(4)
    v[:3, :3] = gl.T
    v[:3, 3] = -gl.T @ np.asarray(position, dtype=float)
    return v.T.ravel().tolist()


def test_view_matrix_is_bit_identical_to_the_reference() -> None:
    """Every float of the view matrix equals the straightforward construction, bit for bit."""
    from tb_explore.sim.camera import mount_rotation, view_matrix
    from tb_explore.sim.pybullet_gateway import pybullet

    rng = np.random.default_rng(4)
    for _ in range(500):
        quat = rng.normal(size=4)
        rot = np.asarray(pybullet.getMatrixFromQuaternion(quat / np.linalg.norm(quat)))
        rot = rot.reshape(3, 3) @ mount_rotation(0.0, rng.uniform(-0.1, 0.1))
        pos = rng.uniform(-5.0, 5.0, 3)
        got, want = view_matrix(pos, rot), _reference_view_matrix(pos, rot)
        assert np.array_equal(np.array(got).view(np.int64), np.array(want).view(np.int64))


def test_true_twist_is_bit_identical_to_the_numpy_formula(make_sim) -> None:
    """The plain-float ground-truth twist equals lin + ang x arm computed with np.cross."""
    from tb_explore.sim.pybullet_gateway import pybullet

    sim = make_sim(arena_world(), start=Pose2D(-1.0, 0.2, 0.4))
    checked = 0
    for k in range(40):
        sim.apply(Twist.from_vw(0.25 if k % 10 < 7 else -0.1, 0.5 if k % 6 < 3 else -0.4))
        sim.advance(0.1)
        lin, ang = pybullet.getBaseVelocity(sim.body, physicsClientId=sim.client)
        com, _ = pybullet.getBasePositionAndOrientation(sim.body, physicsClientId=sim.client)
        pos, orn = sim._footprint()
        vel = np.asarray(lin) + np.cross(ang, np.subtract(pos, com))
        yaw = math.atan2(2.0 * (orn[3] * orn[2] + orn[0] * orn[1]),
                         1.0 - 2.0 * (orn[1] ** 2 + orn[2] ** 2))  # fmt: skip
        want = (float(vel[0] * math.cos(yaw) + vel[1] * math.sin(yaw)), float(ang[2]))
        assert sim.true_twist() == want
        checked += want[0] != 0.0
    assert checked > 30


@pytest.mark.parametrize("yaw", [0.0, 0.7, math.pi / 2])
def test_scan_ranges_match_the_static_camera_tf(make_sim, yaw: float) -> None:
    """Returns projected from base_footprint + the URDF camera offset land on the wall face.

    The simulated base leans ~1 deg back onto its rear caster; a camera riding that lean
    sat 4.8 mm behind its URDF position and every return landed 4.5-4.8 mm inside walls.
    """
    from tb_explore.core.geometry import pose2d_compose

    sim = make_sim(arena_world(3.0), start=Pose2D(1.0, 0.5, yaw))
    sim.advance(0.5)
    scan, _ = sim.scan_now()
    cam = pose2d_compose(sim.true_pose(), sim.camera_offset())
    r = np.asarray(scan.ranges)
    a = cam.theta + scan.angle_min + scan.angle_increment * np.arange(r.size)
    x, y = cam.x + r * np.cos(a), cam.y + r * np.sin(a)
    face = 2.95  # inner faces at +/- 2.95 m
    depth = np.maximum(np.abs(x), np.abs(y))[np.isfinite(r)] - face  # [m] into the wall
    assert depth.size > 300
    assert np.abs(np.median(depth)) < 0.001
    assert np.abs(depth).max() < 0.005  # (grazing returns near the corners)


def test_wheels_ramp_to_a_new_speed_over_wheel_ramp(make_sim) -> None:
    """A step command reaches the wheels over ``sim.wheel_ramp`` (0.1 s): after four physics
    steps the base has a sixth of the new speed (with 0: nearly all of it), after the
    ramp all of it."""
    from tb_explore.config import config_from_dict

    ramped = make_sim(arena_world(), start=Pose2D(-1.0, 0.0, 0.0))
    at_once = make_sim(
        arena_world(),
        start=Pose2D(-1.0, 0.0, 0.0),
        config=config_from_dict({"sim": {"wheel_ramp": 0.0}}),
    )
    for sim in (ramped, at_once):
        sim.apply(Twist.from_vw(0.2, 0.0))
        sim.advance(4 / 240)
    assert ramped.true_twist()[0] < 0.06
    assert at_once.true_twist()[0] > 0.15
    ramped.advance(0.15)
    assert ramped.true_twist()[0] == pytest.approx(0.2, abs=0.005)


def test_wheel_ramp_sends_each_step_its_target_and_restarts_from_the_sent_one(
    make_sim, monkeypatch
) -> None:
    """Every physics step of a ramp gets ``a + (b - a) * (i / 24)`` (the last one ``b``
    exactly); a new command mid-ramp starts its ramp from the last target sent."""
    import tb_explore.sim.simulation as simulation

    sim = make_sim(arena_world(), start=Pose2D(-1.0, 0.0, 0.0))
    sent: list[tuple[float, float]] = []
    events: list[str] = []  # "t": targets sent, "s": a physics step
    pb = simulation.pybullet
    control, step = pb.setJointMotorControlArray, pb.stepSimulation

    def record(*args: object, **kw: object) -> None:
        sent.append(tuple(kw["targetVelocities"]))  # type: ignore[arg-type]
        events.append("t")
        control(*args, **kw)

    def stepped(*args: object, **kw: object) -> None:
        events.append("s")
        step(*args, **kw)

    monkeypatch.setattr(pb, "setJointMotorControlArray", record)
    monkeypatch.setattr(pb, "stepSimulation", stepped)
    radius = sim.robot.wheel_radius
    sim.apply(Twist.from_vw(0.2, 0.0))
    sim.advance(10 / 240)
    b = 0.2 / radius
    assert sent == [(b * (i / 24), b * (i / 24)) for i in range(1, 11)]
    sim.apply(Twist.from_vw(0.0, 0.0))  # from the 10th target back to 0 over 24 steps
    sim.advance(30 / 240)
    a = sent[9][0]
    assert sent[10:] == [(a + (0.0 - a) * (i / 24),) * 2 for i in range(1, 24)] + [(0.0, 0.0)]
    # one target before each physics step of a ramp, none after it
    assert "".join(events) == "ts" * 34 + "s" * 6
