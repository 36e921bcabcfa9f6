"""The bundled TurtleBot 2 URDF carries the Kobuki/TurtleBot figures, read back by
tb_explore.sim.urdf_tree (its axes, visuals and inertias straight from the XML)."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from tb_explore.paths import default_urdf
from tb_explore.sim.robot_model import read_robot_geometry
from tb_explore.sim.urdf_tree import UrdfTree


@pytest.fixture(scope="module")
def urdf() -> UrdfTree:
    return UrdfTree.load(str(default_urdf()))


@pytest.fixture(scope="module")
def xml_links() -> dict[str, ET.Element]:
    root = ET.parse(default_urdf()).getroot()
    return {link.get("name"): link for link in root.findall("link")}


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


def test_structure(urdf: UrdfTree, xml_links: dict[str, ET.Element]) -> None:
    """Root base_footprint; continuous wheels spinning about +y; sphere wheel collisions."""
    assert urdf.root == "base_footprint"
    for name, y in (("wheel_left_joint", 0.115), ("wheel_right_joint", -0.115)):
        joint = urdf.joints[name]
        assert joint.type == "continuous"
        tf = urdf.transform(joint.child)
        assert tf[1, 3] == pytest.approx(y)
        axis = tf[:3, :3] @ np.array(joint.axis)
        assert axis == pytest.approx([0.0, 1.0, 0.0], abs=1e-9)  # positive spin drives forward
        assert urdf.links[joint.child].collisions[0].kind == "sphere"
        assert xml_links[joint.child].find("visual/geometry/cylinder") is not None


def test_casters_raised_and_plates(urdf: UrdfTree) -> None:
    """Casters sit 2-3 mm above the floor; plates of radius 0.17 at 0.14, 0.20, 0.41 m."""
    for name, x in (("caster_front_link", 0.115), ("caster_back_link", -0.135)):
        tf = urdf.transform(name)
        sphere = urdf.links[name].collisions[0]
        assert sphere.kind == "sphere" and sphere.radius == pytest.approx(0.017)
        assert tf[0, 3] == pytest.approx(x)
        assert 0.002 <= tf[2, 3] - sphere.radius <= 0.003
    for name, z in (
        ("plate_bottom_link", 0.14),
        ("plate_middle_link", 0.20),
        ("plate_top_link", 0.41),
    ):
        tf = urdf.transform(name)
        assert tf[2, 3] == pytest.approx(z, abs=1e-6)
        plate = urdf.links[name].collisions[0]
        assert plate.kind == "cylinder" and plate.radius == pytest.approx(0.17)


def test_inertias_are_physical(xml_links: dict[str, ET.Element]) -> None:
    """Every link has a positive mass and an inertia satisfying the triangle inequality."""
    for name, link in xml_links.items():
        inertial = link.find("inertial")
        assert inertial is not None, name
        assert float(inertial.find("mass").get("value")) > 0
        inertia = inertial.find("inertia")
        ixx, iyy, izz = (float(inertia.get(k)) for k in ("ixx", "iyy", "izz"))
        assert min(ixx, iyy, izz) > 0
        assert ixx + iyy >= izz * (1 - 1e-9) and iyy + izz >= ixx * (1 - 1e-9)
        assert math.isfinite(ixx + iyy + izz)
