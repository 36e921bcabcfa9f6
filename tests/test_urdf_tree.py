"""The URDF reader: origins, transforms down a chain, and one-line errors for bad files."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tb_explore.errors import TbExploreError
from tb_explore.sim.robot_model import read_robot_geometry
from tb_explore.sim.urdf_tree import UrdfError, UrdfTree
from tb_explore.world.transforms import pose_matrix

ARM = """<robot name="arm">
  <link name="base"><inertial><mass value="2.0"/></inertial></link>
  <link name="upper">
    <inertial><mass value="0.5"/></inertial>
    <collision>
      <origin xyz="0 0 0.1"/><geometry><cylinder radius="0.02" length="0.2"/></geometry>
    </collision>
    <collision><geometry><mesh filename="upper.stl"/></geometry></collision>
  </link>
  <link name="tip"><collision><geometry><box size="0.1 0.2 0.3"/></geometry></collision></link>
  <joint name="shoulder" type="continuous">
    <parent link="base"/><child link="upper"/>
    <origin xyz="0 0 0.5" rpy="0 0 1.5707963267948966"/><axis xyz="0 1 0"/>
  </joint>
  <joint name="elbow" type="fixed">
    <parent link="upper"/><child link="tip"/><origin xyz="0.3 0 0" rpy="0 -1.5707963267948966 0"/>
  </joint>
</robot>
"""


def _write(tmp_path, text: str) -> str:
    path = tmp_path / "r.urdf"
    path.write_text(text)
    return str(path)


def test_urdf_origins_use_the_sdf_pose_convention() -> None:
    m = pose_matrix(1.0, 2.0, 3.0, 0.0, 0.0, math.pi / 2)  # yaw a quarter turn
    assert m[:3, :3] @ np.array([1.0, 0.0, 0.0]) == pytest.approx([0.0, 1.0, 0.0], abs=1e-12)
    assert m[:3, 3].tolist() == [1.0, 2.0, 3.0]
    pitch = pose_matrix(0.0, 0.0, 0.0, 0.0, math.pi / 2, 0.0)  # pitch: x -> -z
    assert pitch[:3, :3] @ np.array([1.0, 0.0, 0.0]) == pytest.approx([0, 0, -1], abs=1e-12)
    roll = pose_matrix(0.0, 0.0, 0.0, math.pi / 2, 0.0, 0.0)  # roll: y -> z
    assert roll[:3, :3] @ np.array([0.0, 1.0, 0.0]) == pytest.approx([0, 0, 1], abs=1e-12)


def test_transforms_compose_down_the_chain(tmp_path) -> None:
    tree = UrdfTree.load(_write(tmp_path, ARM))
    assert tree.root == "base"
    assert list(tree.links) == ["base", "upper", "tip"]
    np.testing.assert_array_equal(tree.transform("base"), np.eye(4))
    # the shoulder turns the upper arm a quarter turn: its x axis (the elbow's offset) is +y
    tip = tree.transform("tip")
    assert tip[:3, 3] == pytest.approx([0.0, 0.3, 0.5], abs=1e-12)
    assert tip[:3, :3] @ np.array([1.0, 0.0, 0.0]) == pytest.approx([0, 0, 1], abs=1e-12)
    assert tree.joints["shoulder"].axis == (0.0, 1.0, 0.0)
    assert tree.joints["elbow"].axis == (1.0, 0.0, 0.0)  # URDF's default
    assert tree.parent_joint("tip").name == "elbow" and tree.parent_joint("base") is None
    kinds = [c.kind for c in tree.links["upper"].collisions]
    assert kinds == ["cylinder", "mesh"]
    cyl = tree.links["upper"].collisions[0]
    assert (cyl.radius, cyl.length, cyl.origin[2, 3]) == (0.02, 0.2, 0.1)
    assert tree.links["tip"].collisions[0].size == (0.1, 0.2, 0.3)
    assert [tree.links[n].mass for n in ("base", "upper", "tip")] == [2.0, 0.5, None]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("<robot name='r'><link name='a'>", "not well-formed XML"),
        ("<world/>", "root element is <world>"),
        (ARM.replace('<child link="tip"/>', '<child link="hand"/>'), "link 'hand' the file lacks"),
        (ARM.replace("</robot>", '<link name="loose"/></robot>'), "no single tree"),
        (ARM.replace('xyz="0.3 0 0"', 'xyz="0.3 zero 0"'), "joint 'elbow' origin xyz"),
        (ARM.replace('length="0.2"', 'length="inf"'), "cylinder length"),
        (ARM.replace('<parent link="upper"/>', ""), "needs a parent and a child"),
    ],
)
def test_bad_files_give_one_line_errors(tmp_path, text: str, message: str) -> None:
    path = _write(tmp_path, text)
    with pytest.raises(UrdfError, match=message):
        UrdfTree.load(path)
    with pytest.raises(TbExploreError, match="cannot read URDF") as err:
        read_robot_geometry(path)
    assert "\n" not in str(err.value)


def test_a_cycle_is_not_a_tree(tmp_path) -> None:
    cyclic = ARM.replace(
        "</robot>",
        '<joint name="back" type="fixed"><parent link="tip"/><child link="base"/></joint></robot>',
    )
    with pytest.raises(UrdfError, match="no single tree"):
        UrdfTree.load(_write(tmp_path, cyclic))


def test_robot_geometry_names_what_the_urdf_lacks(tmp_path) -> None:
    with pytest.raises(TbExploreError, match="root link is 'base', expected 'base_footprint'"):
        read_robot_geometry(_write(tmp_path, ARM))
