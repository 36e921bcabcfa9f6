"""The bundled TurtleBot 2 URDF carries the Kobuki/TurtleBot figures, read back via yourdfpy."""

from __future__ import annotations

import math

import pytest
import yourdfpy

from tb_explore.paths import default_urdf
from tb_explore.sim.robot_model import read_robot_geometry


@pytest.fixture(scope="module")
def urdf() -> yourdfpy.URDF:
    return yourdfpy.URDF.load(str(default_urdf()), load_meshes=False, build_scene_graph=True)


def test_geometry_values_come_from_the_urdf() -> None:
    """RobotGeometry holds the REFERENCE figures (wheels, base, camera mount)."""
    g = read_robot_geometry()
    assert g.wheel_radius == pytest.approx(0.035)
    assert g.wheel_separation == pytest.approx(0.230)
    assert g.wheel_axle_height == pytest.approx(0.0352)
    assert (g.camera_x, g.camera_y, g.camera_z) == pytest.approx((-0.118, 0.0, 0.2812))
    assert g.camera_yaw == pytest.approx(0.0) and g.camera_pitch == pytest.approx(0.0)
    assert g.base_radius == pytest.approx(0.178)
    assert g.base_link_height == pytest.approx(0.0102)
    assert g.base_z_min == pytest.approx(0.015, abs=1e-4)
    assert g.base_z_max == pytest.approx(0.1244, abs=1e-4)
    assert g.total_mass == pytest.approx(4.9, abs=0.1)
    assert g.wheel_joints == ("wheel_left_joint", "wheel_right_joint")
    assert (g.root_link, g.base_link, g.camera_frame) == (
        "base_footprint",
        "base_link",
        "camera_depth_frame",
    )


def test_structure(urdf: yourdfpy.URDF) -> None:
    """Root base_footprint; continuous wheels spinning about +y; sphere wheel collisions."""
    assert urdf.base_link == "base_footprint"
    for name, y in (("wheel_left_joint", 0.115), ("wheel_right_joint", -0.115)):
        joint = urdf.joint_map[name]
        assert joint.type == "continuous"
        tf = urdf.get_transform(joint.child, "base_footprint")
        assert tf[1, 3] == pytest.approx(y)
        axis = tf[:3, :3] @ joint.axis
        assert axis == pytest.approx([0.0, 1.0, 0.0], abs=1e-9)  # positive spin drives forward
        link = urdf.link_map[joint.child]
        assert link.collisions[0].geometry.sphere is not None
        assert link.visuals[0].geometry.cylinder is not None


def test_casters_raised_and_plates(urdf: yourdfpy.URDF) -> None:
    """Casters sit 2-3 mm above the floor; plates of radius 0.17 at 0.14, 0.20, 0.41 m."""
    for name, x in (("caster_front_link", 0.115), ("caster_back_link", -0.135)):
        tf = urdf.get_transform(name, "base_footprint")
        r = urdf.link_map[name].collisions[0].geometry.sphere.radius
        assert r == pytest.approx(0.017)
        assert tf[0, 3] == pytest.approx(x)
        assert 0.002 <= tf[2, 3] - r <= 0.003
    for name, z in (
        ("plate_bottom_link", 0.14),
        ("plate_middle_link", 0.20),
        ("plate_top_link", 0.41),
    ):
        tf = urdf.get_transform(name, "base_footprint")
        assert tf[2, 3] == pytest.approx(z, abs=1e-6)
        assert urdf.link_map[name].collisions[0].geometry.cylinder.radius == pytest.approx(0.17)


def test_inertias_are_physical(urdf: yourdfpy.URDF) -> None:
    """Every link has a positive mass and an inertia satisfying the triangle inequality."""
    for link in urdf.robot.links:
        assert link.inertial is not None, link.name
        assert link.inertial.mass > 0
        ixx, iyy, izz = (link.inertial.inertia[i, i] for i in range(3))
        assert min(ixx, iyy, izz) > 0
        assert ixx + iyy >= izz * (1 - 1e-9) and iyy + izz >= ixx * (1 - 1e-9)
        assert math.isfinite(ixx + iyy + izz)
