"""The SDF world loader: course worlds as Gazebo shows them, bundled worlds, hostile files."""

from __future__ import annotations

import logging
import math
import os
from pathlib import Path

import numpy as np
import pytest

from tb_explore.errors import WorldError
from tb_explore.world.model import Geometry, World
from tb_explore.world.sdf import load_world
from tb_explore.world.transforms import rpy_matrix

COURSE = Path("/work/shared/gazebo_worlds")
PRACTICE_2021 = COURSE / "mie443_2021_practice.world"
DATA = Path(__file__).parent / "data"
needs_course = pytest.mark.skipif(not PRACTICE_2021.exists(), reason="course worlds not present")


def write(tmp_path: Path, body: str, name: str = "w.sdf", wrap: bool = True) -> Path:
    """Write an SDF file (``body`` inside <sdf><world> unless ``wrap`` is False)."""
    text = f"<sdf version='1.6'><world name='t'>{body}</world></sdf>" if wrap else body
    path = tmp_path / name
    path.write_text(text)
    return path


def box_model(
    name: str = "b", pose: str = "0 0 0.5 0 0 0", size: str = "1 1 1", extra: str = ""
) -> str:
    return (
        f"<model name='{name}'><static>1</static><pose>{pose}</pose><link name='link'>"
        f"<collision name='c'><geometry><box><size>{size}</size></box></geometry></collision>"
        f"</link>{extra}</model>"
    )


def model(world: World, name: str):
    found = [m for m in world.models if m.name == name]
    assert len(found) == 1, f"{name} not in {[m.name for m in world.models]}"
    return found[0]


def rot(g: Geometry) -> np.ndarray:
    return g.pose.matrix()[:3, :3]


# --------------------------------------------------------------------------- course worlds


@needs_course
def test_practice_world_uses_state_poses_and_drops_robot_and_runaways():
    """2021 practice: <state> poses win, mobile_base -> start, runaway boxes gone."""
    w = load_world(str(PRACTICE_2021), model_path=[])
    names = {m.name for m in w.models}
    assert "mobile_base" not in names
    assert "shortBox_0_0" not in names and "shortBox_0_0_0" not in names
    assert w.start is not None
    assert w.start.x == pytest.approx(0.637452)
    assert w.start.y == pytest.approx(-1.92654)
    assert w.start.theta == pytest.approx(0.506209, abs=1e-6)
    cyl = model(w, "cylinder_1").links[0].collisions[0]
    assert cyl.kind == "cylinder" and cyl.size == pytest.approx((0.3, 0.6))
    assert cyl.pose.position == pytest.approx((-2.12191, -1.51039, 0.3))
    walls = model(w, "walls_2")
    assert {lk.name for lk in walls.links} == {"Wall_0", "Wall_3", "Wall_5", "Wall_6"}
    wall0 = next(lk for lk in walls.links if lk.name == "Wall_0").collisions[0]
    assert wall0.pose.position == pytest.approx((-0.022836, -2.97972, 0.3))  # link state + 0.3 up
    wall3 = next(lk for lk in walls.links if lk.name == "Wall_3").collisions[0]
    assert wall3.pose.position == pytest.approx((2.97716, 0.02028, 0.3))
    assert rot(wall3) @ np.array([1.0, 0, 0]) == pytest.approx([0, 1, 0], abs=1e-4)
    box = model(w, "box_1_clone_clone").links[0].collisions[0]
    assert box.pose.position == pytest.approx((-1.87033, 2.11757, 0.250001))
    yaw = math.atan2(rot(box)[1, 0], rot(box)[0, 0])
    assert yaw == pytest.approx(-0.78, abs=1e-5)
    low = model(w, "invisibleWall").links[0].collisions[0]
    assert low.size == pytest.approx((1.01, 1.0, 0.2))
    assert low.pose.position == pytest.approx((-2.38151, -0.100183, 0.1))
    assert all(m.static for m in w.models)
    assert w.warnings == ()


@needs_course
@pytest.mark.parametrize("name", sorted(p.name for p in COURSE.glob("*.world")))
def test_every_course_world_loads(name):
    """All course files load without warnings, with walls and a ground plane."""
    w = load_world(str(COURSE / name), model_path=[])
    assert w.warnings == ()
    assert any(m.is_ground for m in w.models)
    assert len(w.obstacles) >= 4
    for m in w.models:
        for lk in m.links:
            for g in lk.collisions:
                assert all(abs(c) < 10 for c in g.pose.position)


@needs_course
def test_2020_world_has_no_robot_and_applies_state_scale():
    """2020 world: no saved robot (start None); the state's model scale stretches box_1."""
    w = load_world(str(COURSE / "mie443_2020_world_1.world"), model_path=[])
    assert w.start is None
    box = model(w, "box_1").links[0].collisions[0]
    assert box.size == pytest.approx((0.16, 1.9931, 0.5))
    assert box.pose.position == pytest.approx((0.645059, 4e-06, 0.250001))
    top = model(w, "border_Top").links[0].collisions[0]
    assert top.size == pytest.approx((4.88, 0.02, 0.6))


@needs_course
def test_empty_world_border_walls():
    """2021 'empty': four thin walls at +/-2.5 m and the saved robot start."""
    w = load_world(str(COURSE / "mie443_2021_empty.world"), model_path=[])
    assert len(w.obstacles) == 4
    xs = sorted(abs(m.links[0].collisions[0].pose.position[0]) for m in w.obstacles)
    ys = sorted(abs(m.links[0].collisions[0].pose.position[1]) for m in w.obstacles)
    assert xs[-2:] == pytest.approx([2.5, 2.5], abs=1e-4)
    assert ys[-2:] == pytest.approx([2.5, 2.5], abs=0.02)
    assert w.start is not None and w.start.x == pytest.approx(2.26271)


# --------------------------------------------------------------------------- semantics


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("true", True),
        ("1", True),
        ("false", False),
        ("0", False),
        (" TRUE\n", True),
        ("False", False),
        (None, False),
    ],
)
def test_static_parsing(tmp_path, text, expected):
    """<static> true/1 are static, false/0 (and absent) are not; case/space tolerant."""
    static = "" if text is None else f"<static>{text}</static>"
    body = (
        f"<model name='m'>{static}<link name='l'><collision name='c'><geometry>"
        "<sphere><radius>0.2</radius></sphere></geometry></collision></link></model>"
    )
    w = load_world(str(write(tmp_path, body)), model_path=[])
    assert model(w, "m").static is expected


def test_pose_composition_with_rotated_model(tmp_path):
    """No state: link world = model pose * link pose; collision pose relative to the link."""
    body = (
        f"<model name='m'><static>1</static><pose frame=''>1 2 0 0 0 {math.pi / 2}</pose>"
        "<link name='l'><pose>1 0 0.5 0 0 0</pose>"
        "<collision name='c'><pose frame=''>0 1 0 0 0 0</pose><geometry><box><size>1 2 3</size>"
        "</box></geometry></collision></link></model>"
    )
    w = load_world(str(write(tmp_path, body)), model_path=[])
    link = model(w, "m").links[0]
    assert link.pose.position == pytest.approx((1.0, 3.0, 0.5))
    col = link.collisions[0]
    assert col.pose.position == pytest.approx((0.0, 3.0, 0.5))
    assert rot(col) @ np.array([1.0, 0, 0]) == pytest.approx([0, 1, 0], abs=1e-12)


def test_rpy_is_fixed_axis_rz_ry_rx(tmp_path):
    """SDF rpy: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = 0.3, -0.4, 1.1
    body = f"<model name='m'><static>1</static><pose>0 0 1 {r} {p} {y}</pose>" + (
        "<link name='l'><collision name='c'><geometry><box><size>1 1 1</size></box>"
        "</geometry></collision></link></model>"
    )
    w = load_world(str(write(tmp_path, body)), model_path=[])
    got = rot(model(w, "m").links[0].collisions[0])
    rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    assert got == pytest.approx(rz @ ry @ rx, abs=1e-12)
    assert rpy_matrix(r, p, y) == pytest.approx(rz @ ry @ rx, abs=1e-12)


@pytest.mark.parametrize("pose", ["<pose/>", "<pose frame=''></pose>", "<pose>  \n </pose>", ""])
def test_empty_pose_variants_are_identity(tmp_path, pose):
    """Empty / whitespace / absent poses mean the identity."""
    body = f"<model name='m'><static>1</static>{pose}" + (
        "<link name='l'><collision name='c'><geometry><box><size>1 1 1</size></box>"
        "</geometry></collision></link></model>"
    )
    w = load_world(str(write(tmp_path, body)), model_path=[])
    g = model(w, "m").links[0].collisions[0]
    assert g.pose.position == (0.0, 0.0, 0.0) and g.pose.quaternion == pytest.approx((0, 0, 0, 1))


def test_state_link_pose_is_world_pose_and_model_state_moves_other_links(tmp_path):
    """A link state pose is a world pose; links without state follow the model state pose."""
    body = (
        "<model name='m'><static>1</static><pose>0 0 0 0 0 0</pose>"
        "<link name='a'><pose>1 0 0 0 0 0</pose><collision name='c'><geometry><box>"
        "<size>1 1 1</size></box></geometry></collision></link>"
        "<link name='b'><pose>0 1 0 0 0 0</pose><collision name='c'><pose>0 0 0.5 0 0 0</pose>"
        "<geometry><box><size>1 1 1</size></box></geometry></collision></link></model>"
        "<state world_name='t'><model name='m'><pose frame=''>10 0 0 0 0 1.5707963267948966</pose>"
        "<link name='b'><pose frame=''>5 5 0 0 0 0</pose></link></model></state>"
    )
    w = load_world(str(write(tmp_path, body)), model_path=[])
    links = {lk.name: lk for lk in model(w, "m").links}
    assert links["a"].pose.position == pytest.approx((10.0, 1.0, 0.0))
    assert links["b"].pose.position == pytest.approx((5.0, 5.0, 0.0))
    assert links["b"].collisions[0].pose.position == pytest.approx((5.0, 5.0, 0.5))


def test_runaway_and_nonfinite_state_models_are_dropped(tmp_path, caplog):
    """Models whose saved state is far away or non-finite are dropped with an info log."""
    body = (
        box_model("near")
        + box_model("far")
        + box_model("nan")
        + "<state><model name='far'><pose>4e7 1e8 9e7 0 0 0</pose></model>"
        "<model name='nan'><pose>nan 0 0 0 0 0</pose></model></state>"
    )
    with caplog.at_level(logging.INFO, logger="tb_explore.world.sdf"):
        w = load_world(str(write(tmp_path, body)), model_path=[])
    assert [m.name for m in w.models] == ["near"]
    assert "flew away" in caplog.text
    assert w.warnings == ()


_WHEELS = (
    "<link name='wheel_left_link'/><joint name='wheel_left_joint' type='revolute'>"
    "<parent>base_link</parent><child>wheel_left_link</child></joint>"
)


@pytest.mark.parametrize(
    "robot",
    [
        f"<model name='bot'><pose>1 2 0 0 0 0.5</pose><link name='base_link'/>{_WHEELS}</model>",
        "<model name='bot'><pose>1 2 0 0 0 0.5</pose><link name='base_footprint'/>"
        "<link name='w'/><joint name='j' type='continuous'><parent>base_footprint</parent>"
        "<child>right_wheel</child></joint></model>",
        "<model name='MOBILE_BASE'><pose>1 2 0 0 0 0.5</pose>"
        "<plugin name='kobuki_controller' filename='libgazebo_ros_kobuki.so'/></model>",
        "<model name='x'><pose>1 2 0 0 0 0.5</pose>"
        "<plugin filename='gz-sim-diff-drive-system' name='gz::sim::systems::DiffDrive'/></model>",
        "<model name='mobile_base'><pose>1 2 0 0 0 0.5</pose><link name='base_footprint'/></model>",
        "<include><uri>model://turtlebot</uri><pose>1 2 0 0 0 0.5</pose></include>",
        "<include><uri>model://turtlebot3_burger</uri><pose>1 2 0 0 0 0.5</pose></include>",
    ],
)
def test_robot_models_are_removed_and_become_start(tmp_path, robot):
    """A model with a mobile base (wheel joints on base_link/base_footprint, a drive plugin),
    a geometry-free start marker with a base_footprint link, or an include of a robot model
    that is not on the path -> World.start and World.robot."""
    w = load_world(str(write(tmp_path, box_model() + robot)), model_path=[])
    assert [m.name for m in w.models] == ["b"]
    assert w.start is not None
    assert (w.start.x, w.start.y, w.start.theta) == pytest.approx((1.0, 2.0, 0.5))
    assert w.robot is not None
    assert w.warnings == ()


@pytest.mark.parametrize(
    "world_model",
    [
        # named like a robot, but no mobile base: it is world
        "<model name='turtlebot3_world'><static>1</static><link name='l'><collision name='c'>"
        "<geometry><box><size>1 1 1</size></box></geometry></collision></link></model>",
        "<model name='TurtleBot_2'><link name='base_link'><collision name='c'>"
        "<geometry><box><size>1 1 1</size></box></geometry></collision></link></model>",
        # a static model is never the robot, wheels or not
        f"<model name='bot'><static>1</static><link name='base_link'><collision name='c'>"
        f"<geometry><box><size>1 1 1</size></box></geometry></collision></link>{_WHEELS}</model>",
    ],
)
def test_models_named_like_robots_without_a_mobile_base_are_world(tmp_path, world_model):
    w = load_world(str(write(tmp_path, box_model() + world_model)), model_path=[])
    assert len(w.models) == 2
    assert w.robot is None and w.start is None


def test_an_included_world_named_after_the_robot_is_world(tmp_path):
    """The TurtleBot3 worlds' own model is named turtlebot3_world: it is loaded, not removed."""
    models = tmp_path / "models" / "turtlebot3_world"
    models.mkdir(parents=True)
    (models / "model.sdf").write_text(
        "<sdf version='1.4'><model name='turtlebot3_world'><static>1</static><link name='l'>"
        "<collision name='c'><geometry><box><size>1 1 1</size></box></geometry></collision>"
        "</link></model></sdf>"
    )
    body = "<include><uri>model://turtlebot3_world</uri></include>"
    w = load_world(str(write(tmp_path, body)), model_path=[str(tmp_path / "models")])
    assert [m.name for m in w.models] == ["turtlebot3_world"]
    assert w.robot is None
    missing = load_world(str(write(tmp_path, body)), model_path=[])
    assert missing.models == () and missing.robot is None
    assert any("turtlebot3_world" in line and "not found" in line for line in missing.warnings)


def test_material_link_mass_and_nested_models(tmp_path):
    """rgba from diffuse (alpha 1 if 3 numbers), mass from inertial, nested models flattened."""
    body = (
        "<model name='outer'><static>1</static><pose>1 0 0 0 0 0</pose>"
        "<link name='l'><inertial><mass>3.5</mass></inertial>"
        "<visual name='v'><geometry><sphere><radius>0.1</radius></sphere></geometry>"
        "<material><ambient>0.1 0.1 0.1 1</ambient><diffuse>0.2 0.4 0.6</diffuse></material>"
        "</visual><collision name='c'><geometry><sphere><radius>0.1</radius></sphere>"
        "</geometry></collision></link>"
        "<model name='inner'><pose>0 2 0 0 0 0</pose><link name='k'><collision name='c'>"
        "<geometry><cylinder><radius>0.1</radius><length>0.4</length></cylinder></geometry>"
        "</collision></link></model></model>"
    )
    w = load_world(str(write(tmp_path, body)), model_path=[])
    outer = model(w, "outer")
    links = {lk.name: lk for lk in outer.links}
    assert set(links) == {"l", "inner::k"}
    assert links["l"].mass == 3.5 and links["inner::k"].mass == 1.0
    assert links["l"].visuals[0].rgba == (0.2, 0.4, 0.6, 1.0)
    assert links["l"].collisions[0].rgba == (0.2, 0.4, 0.6, 1.0)
    assert links["inner::k"].collisions[0].pose.position == pytest.approx((1.0, 2.0, 0.0))


def test_standalone_model_file_is_a_world(tmp_path):
    """<sdf><model> loads as a world holding that one model."""
    path = write(tmp_path, f"<sdf version='1.6'>{box_model('solo')}</sdf>", wrap=False)
    w = load_world(str(path), model_path=[])
    assert [m.name for m in w.models] == ["solo"] and w.start is None


# --------------------------------------------------------------------------- meshes, includes


def test_missing_mesh_gives_one_warning_and_keeps_other_shapes(caplog):
    """An unresolvable mesh (used twice) -> exactly one warning naming it; the box stays."""
    with caplog.at_level(logging.WARNING, logger="tb_explore.world.sdf"):
        w = load_world(str(DATA / "missing_mesh.sdf"), model_path=[])
    assert len(w.warnings) == 1
    assert "no_such_model/meshes/statue.dae" in w.warnings[0]
    assert "missing_mesh.sdf" in w.warnings[0]
    records = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert len(records) == 1
    link = model(w, "statue").links[0]
    assert [g.kind for g in link.collisions] == ["box"]
    assert link.collisions[0].pose.position == pytest.approx((1.0, 2.0, 0.25))
    assert link.visuals == ()


def _make_model_dir(root: Path, name: str = "crate", sdf_name: str = "crate.sdf") -> Path:
    mdir = root / name
    (mdir / "meshes").mkdir(parents=True)
    (mdir / "meshes" / "shell.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    (mdir / "model.config").write_text(
        f"<?xml version='1.0'?><model><name>{name}</name>"
        f"<sdf version='1.5'>old.sdf</sdf><sdf version='1.6'>{sdf_name}</sdf></model>"
    )
    (mdir / sdf_name).write_text(
        "<sdf version='1.6'><model name='crate_def'><pose>9 9 9 0 0 0</pose><link name='l'>"
        "<collision name='c'><pose>0 0 0.25 0 0 0</pose><geometry><box><size>0.5 0.5 0.5</size>"
        "</box></geometry></collision><visual name='v'><geometry><mesh>"
        f"<uri>model://{name}/meshes/shell.obj</uri><scale>2 2 2</scale></mesh></geometry>"
        "</visual><visual name='v2'><geometry><mesh><uri>meshes/shell.obj</uri></mesh>"
        "</geometry></visual></link></model></sdf>"
    )
    return mdir


def test_include_from_model_path_at_include_pose(tmp_path):
    """<include> of a model on the model path: name, pose and static of the include win."""
    models = tmp_path / "models"
    mdir = _make_model_dir(models)
    body = (
        "<include><uri>model://crate</uri><name>crate_a</name>"
        f"<pose>1 2 0 0 0 {math.pi / 2}</pose><static>true</static></include>"
    )
    w = load_world(str(write(tmp_path, body)), model_path=[str(models)])
    assert w.warnings == ()
    crate = model(w, "crate_a")
    assert crate.static
    link = crate.links[0]
    assert link.collisions[0].pose.position == pytest.approx((1.0, 2.0, 0.25))
    paths = [Path(v.mesh_path) for v in link.visuals]
    assert paths == [mdir / "meshes" / "shell.obj"] * 2
    assert link.visuals[0].size == (2.0, 2.0, 2.0)


def test_include_uses_gazebo_model_path_env_and_missing_include_warns(tmp_path, monkeypatch):
    """The default model path is GAZEBO_MODEL_PATH; an include not found is one warning."""
    models = tmp_path / "models"
    _make_model_dir(models)
    monkeypatch.setenv("GAZEBO_MODEL_PATH", f"{tmp_path / 'nowhere'}:{models}")
    body = (
        "<include><uri>model://crate</uri></include>"
        "<include><uri>model://ghost</uri><name>g</name></include>"
    )
    w = load_world(str(write(tmp_path, body)))
    crate = model(w, "crate_def")
    assert crate.links[0].collisions[0].pose.position == pytest.approx((9.0, 9.0, 9.25))
    assert len(w.warnings) == 1 and "ghost" in w.warnings[0]


def test_include_cycle_is_an_error(tmp_path):
    """A model that includes itself is refused (no infinite recursion)."""
    mdir = tmp_path / "models" / "loop"
    mdir.mkdir(parents=True)
    (mdir / "model.sdf").write_text(
        "<sdf version='1.6'><model name='loop'><include><uri>model://loop</uri></include>"
        "</model></sdf>"
    )
    path = write(tmp_path, "<include><uri>model://loop</uri></include>")
    with pytest.raises(WorldError, match="cycle"):
        load_world(str(path), model_path=[str(tmp_path / "models")])


# --------------------------------------------------------------------------- bundled worlds


@pytest.mark.parametrize("name", ["maze", "maze.sdf", "practice", "practice.sdf"])
def test_bundled_names_resolve(name):
    """Bundled worlds load by name, with static primitive walls and a ground plane."""
    w = load_world(name)
    assert w.name == name.removesuffix(".sdf")
    assert any(m.is_ground for m in w.models)
    assert w.warnings == () and w.start is None
    for m in w.obstacles:
        assert m.static
        for lk in m.links:
            assert all(g.kind in ("box", "cylinder") for g in lk.collisions)


def test_bundled_practice_has_one_low_brick_wall():
    """practice.sdf: exactly one low obstacle, the 1.0 x 0.2 x 0.2 m brick wall."""
    w = load_world("practice")
    lows = []
    for m in w.obstacles:
        tops = [g.pose.position[2] + g.size[-1] / 2 for lk in m.links for g in lk.collisions]
        if max(tops) < 0.28:
            lows.append(m)
    assert [m.name for m in lows] == ["low_brick_wall"]
    g = lows[0].links[0].collisions[0]
    assert g.size == pytest.approx((1.0, 0.2, 0.2))


def test_unknown_world_name_lists_bundled():
    """An unknown name is a WorldError listing the bundled worlds."""
    with pytest.raises(WorldError, match="maze"):
        load_world("no_such_world_here")


# --------------------------------------------------------------------------- errors


ERROR_CASES = {
    "not_xml": ("<sdf><world name='x'><model", "not valid XML"),
    "root_not_sdf": ("<robot name='r'><link name='l'/></robot>", "not <sdf>"),
    "no_world_no_model": ("<sdf version='1.6'><light name='sun'/></sdf>", "no <world>"),
    "box_without_size": (box_model(size="").replace("<size></size>", ""), "size"),
    "cylinder_without_radius": (
        "<model name='m'><link name='l'><collision name='c'><geometry><cylinder>"
        "<length>1</length></cylinder></geometry></collision></link></model>",
        "radius",
    ),
    "sphere_without_radius": (
        "<model name='m'><link name='l'><visual name='v'><geometry><sphere/></geometry>"
        "</visual></link></model>",
        "radius",
    ),
    "mesh_without_uri": (
        "<model name='m'><link name='l'><visual name='v'><geometry><mesh><scale>1 1 1</scale>"
        "</mesh></geometry></visual></link></model>",
        "uri",
    ),
    "pose_wrong_count": (box_model(pose="1 2 3"), "pose"),
    "pose_not_numeric": (box_model(pose="1 2 x 0 0 0"), "pose"),
    "pose_nan": (box_model(pose="nan 0 0 0 0 0"), "pose"),
    "pose_inf": (box_model(pose="0 0 0 inf 0 0"), "pose"),
    "pose_overflow": (box_model(pose="1e999 0 0 0 0 0"), "pose"),
    "size_negative": (box_model(size="1 -1 1"), "size"),
    "size_zero": (box_model(size="1 0 1"), "size"),
    "size_wrong_count": (box_model(size="1 1"), "size"),
    "size_nan": (box_model(size="1 nan 1"), "size"),
    "radius_zero": (
        "<model name='m'><link name='l'><collision name='c'><geometry><cylinder><radius>0"
        "</radius><length>1</length></cylinder></geometry></collision></link></model>",
        "radius",
    ),
    "static_garbage": (
        box_model().replace("<static>1</static>", "<static>maybe</static>"),
        "static",
    ),
    "state_pose_garbage": (
        box_model() + "<state><model name='b'><pose>a b c d e f</pose></model></state>",
        "state",
    ),
    "mass_negative": (
        "<model name='m'><link name='l'><inertial><mass>-2</mass></inertial></link></model>",
        "mass",
    ),
}


@pytest.mark.parametrize("case", sorted(ERROR_CASES))
def test_bad_files_raise_one_line_world_error_naming_file(tmp_path, case):
    """Each malformed file -> WorldError, one line, naming the file and the element."""
    body, needle = ERROR_CASES[case]
    wrap = not body.startswith(("<sdf", "<robot"))
    path = write(tmp_path, body, name=f"{case}.sdf", wrap=wrap)
    with pytest.raises(WorldError) as info:
        load_world(str(path), model_path=[])
    msg = str(info.value)
    assert f"{case}.sdf" in msg
    assert "\n" not in msg
    assert needle in msg


@pytest.mark.parametrize(
    ("fixture", "needle"),
    [
        ("billion_laughs.sdf", "entity"),
        ("external_entity.sdf", "entity"),
        ("urdf_root.sdf", "not <sdf>"),
        ("box_without_size.sdf", "size"),
    ],
)
def test_hostile_fixtures_are_refused(fixture, needle):
    """Entity bombs and external entities are refused before expansion; wrong roots too."""
    with pytest.raises(WorldError) as info:
        load_world(str(DATA / fixture), model_path=[])
    assert fixture in str(info.value) and needle in str(info.value)
    assert "\n" not in str(info.value)


def test_missing_directory_empty_and_binary_files(tmp_path):
    """Missing file, a directory, an empty file and a binary file are WorldErrors."""
    with pytest.raises(WorldError, match="nope.sdf"):
        load_world(str(tmp_path / "nope.sdf"))
    with pytest.raises(WorldError, match="directory"):
        load_world(str(tmp_path))
    empty = tmp_path / "empty.sdf"
    empty.write_text("  \n")
    with pytest.raises(WorldError, match="empty.sdf"):
        load_world(str(empty))
    binary = tmp_path / "blob.world"
    binary.write_bytes(bytes(range(256)) * 8)
    with pytest.raises(WorldError, match="blob.world.*binary"):
        load_world(str(binary))
    latin = tmp_path / "latin.sdf"
    latin.write_bytes(b"\xff\xfe\xfa garbage \xc3(")
    with pytest.raises(WorldError, match="latin.sdf"):
        load_world(str(latin))


def test_absurd_inputs_are_refused(tmp_path):
    """A file over 50 MB and a world with more than 10000 shapes are refused."""
    huge = tmp_path / "huge.sdf"
    with huge.open("wb") as f:
        f.truncate(51 * 1024 * 1024)
    with pytest.raises(WorldError, match="huge.sdf.*MB"):
        load_world(str(huge))
    shape = (
        "<collision name='c'><geometry><sphere><radius>1</radius></sphere></geometry></collision>"
    )
    many = write(
        tmp_path, f"<model name='m'><link name='l'>{shape * 10001}</link></model>", name="many.sdf"
    )
    with pytest.raises(WorldError, match="many.sdf.*10000 shapes"):
        load_world(str(many), model_path=[])


def test_gz_sim_world_fuel_builtins_plugins_and_resource_path(tmp_path, monkeypatch):
    """An SDF 1.8 gz-sim world: the Fuel Ground Plane and Sun are built in, <plugin> and
    <physics> are ignored quietly, model:// resolves through GZ_SIM_RESOURCE_PATH."""
    models = tmp_path / "res"
    _make_model_dir(models)
    monkeypatch.delenv("GAZEBO_MODEL_PATH", raising=False)
    monkeypatch.delenv("IGN_GAZEBO_RESOURCE_PATH", raising=False)
    monkeypatch.setenv("GZ_SIM_RESOURCE_PATH", str(models))
    monkeypatch.setenv("HOME", str(tmp_path / "home"))  # no Fuel cache, no ~/.gazebo
    fuel = "https://fuel.gazebosim.org/1.0/OpenRobotics/models"
    body = (
        "<physics type='ode'><max_step_size>0.001</max_step_size></physics>"
        "<plugin filename='gz-sim-physics-system' name='gz::sim::systems::Physics'/>"
        f"<include><uri>{fuel}/Ground Plane</uri></include>"
        f"<include><uri>{fuel}/Sun</uri></include>"
        "<include><uri>model://crate</uri></include>"
    )
    text = f"<?xml version='1.0'?><sdf version='1.8'><world name='w'>{body}</world></sdf>"
    w = load_world(str(write(tmp_path, text, wrap=False)))
    assert w.warnings == ()
    assert {m.name for m in w.models} == {"ground_plane", "crate_def"}
    assert [m.name for m in w.obstacles] == ["crate_def"]


def test_fuel_models_come_from_the_local_cache_or_warn_once(tmp_path, monkeypatch):
    cache = tmp_path / "fuel"
    monkeypatch.setenv("GZ_FUEL_CACHE_PATH", str(cache))
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    for version in ("1", "3"):
        folder = cache / "fuel.gazebosim.org" / "openrobotics" / "models" / "crate"
        mdir = _make_model_dir(folder, name=version)
        sdf = (mdir / "crate.sdf").read_text().replace("crate_def", f"crate_v{version}")
        (mdir / "crate.sdf").write_text(sdf.replace("model://3/", "").replace("model://1/", ""))
    fuel = "https://fuel.gazebosim.org/1.0/OpenRobotics/models"
    newest = load_world(str(write(tmp_path, f"<include><uri>{fuel}/Crate</uri></include>")))
    assert [m.name for m in newest.obstacles] == ["crate_v3"]
    pinned = load_world(str(write(tmp_path, f"<include><uri>{fuel}/Crate/1</uri></include>")))
    assert [m.name for m in pinned.obstacles] == ["crate_v1"]
    body = f"<include><uri>{fuel}/Nothing</uri></include>" * 2
    missing = load_world(str(write(tmp_path, body)))
    assert len(missing.warnings) == 1 and "Fuel cache" in missing.warnings[0]


def test_search_path_puts_model_path_option_first(tmp_path, monkeypatch):
    from tb_explore.world._resolve import search_path

    monkeypatch.setenv("GAZEBO_MODEL_PATH", str(tmp_path / "a"))
    monkeypatch.setenv("GZ_SIM_RESOURCE_PATH", f"{tmp_path / 'b'}{os.pathsep}{tmp_path / 'a'}")
    monkeypatch.setenv("IGN_GAZEBO_RESOURCE_PATH", str(tmp_path / "c"))
    got = search_path([tmp_path / "opt"])
    assert got[:4] == (tmp_path / "opt", tmp_path / "a", tmp_path / "b", tmp_path / "c")
