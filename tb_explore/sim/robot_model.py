"""The robot's geometry, read from the URDF (the one place its numbers live).

Everything the simulator and the sensors need (wheel radius and separation, the camera's
mounting, the base cylinder the bumpers sit on) comes out of ``urdf/turtlebot2.urdf`` via
yourdfpy, so editing the URDF changes the simulation consistently.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from tb_explore.errors import TbExploreError

log = logging.getLogger(__name__)

ROOT_LINK = "base_footprint"
BASE_LINK = "base_link"
CAMERA_FRAME = "camera_depth_frame"
WHEEL_JOINTS = ("wheel_left_joint", "wheel_right_joint")


@dataclass(frozen=True)
class RobotGeometry:
    """Robot figures in the ``base_footprint`` frame (x forward, y left, z up) [m, rad]."""

    urdf_path: str
    root_link: str  # base_footprint, on the floor under the wheel axle centre
    base_link: str  # the Kobuki body link the bumpers belong to
    camera_frame: str  # the depth camera's optical centre, x along the view
    wheel_left_joint: str
    wheel_right_joint: str
    wheel_radius: float  # [m]
    wheel_separation: float  # [m] between the wheel centres
    wheel_axle_height: float  # [m] above the floor
    camera_x: float  # [m]
    camera_y: float  # [m]
    camera_z: float  # [m] above the floor
    camera_yaw: float  # [rad] CCW from the robot's heading
    camera_pitch: float  # [rad] positive looks down
    base_radius: float  # [m] of the base collision cylinder
    base_link_height: float  # [m] of base_link above the floor
    base_z_min: float  # [m] bottom of the base cylinder above the floor
    base_z_max: float  # [m] top of the base cylinder above the floor
    total_mass: float  # [kg]

    @property
    def wheel_joints(self) -> tuple[str, str]:
        """(left, right) wheel joint names."""
        return (self.wheel_left_joint, self.wheel_right_joint)


def _yaw_pitch(rot: np.ndarray) -> tuple[float, float]:
    """Yaw and pitch (positive down) of a frame's x axis."""
    x_axis = rot[:, 0]
    yaw = math.atan2(float(x_axis[1]), float(x_axis[0]))
    pitch = 0.0 - math.atan2(float(x_axis[2]), math.hypot(float(x_axis[0]), float(x_axis[1])))
    return yaw, pitch


def _only_shape(urdf, link_name: str, attr: str):
    link = urdf.link_map.get(link_name)
    if link is None:
        raise TbExploreError(f"URDF has no link '{link_name}'")
    for col in link.collisions:
        geom = getattr(col.geometry, attr)
        if geom is not None:
            origin = col.origin if col.origin is not None else np.eye(4)
            return geom, origin
    raise TbExploreError(f"URDF link '{link_name}' has no {attr} collision shape")


@lru_cache(maxsize=4)
def _read(path: str) -> RobotGeometry:
    import yourdfpy  # local: only needed here, slowish to import

    try:
        urdf = yourdfpy.URDF.load(
            path,
            load_meshes=False,
            build_scene_graph=True,
            build_collision_scene_graph=False,
            load_collision_meshes=False,
        )
    except Exception as exc:  # yourdfpy raises many kinds
        raise TbExploreError(f"cannot read URDF '{path}': {exc}") from None
    if urdf.base_link != ROOT_LINK:
        raise TbExploreError(f"URDF root link is '{urdf.base_link}', expected '{ROOT_LINK}'")

    def tf(frame: str) -> np.ndarray:
        return np.asarray(urdf.get_transform(frame, ROOT_LINK), dtype=float)

    wheel_links = []
    for joint_name in WHEEL_JOINTS:
        joint = urdf.joint_map.get(joint_name)
        if joint is None or joint.type != "continuous":
            raise TbExploreError(f"URDF needs a continuous joint '{joint_name}'")
        wheel_links.append(joint.child)
    left = tf(wheel_links[0])[:3, 3]
    right = tf(wheel_links[1])[:3, 3]
    sphere, _ = _only_shape(urdf, wheel_links[0], "sphere")
    cyl, cyl_origin = _only_shape(urdf, BASE_LINK, "cylinder")
    base_tf = tf(BASE_LINK)
    cyl_centre_z = float((base_tf @ cyl_origin)[2, 3])
    cam = tf(CAMERA_FRAME)
    yaw, pitch = _yaw_pitch(cam[:3, :3])
    mass = sum(link.inertial.mass for link in urdf.robot.links if link.inertial is not None)
    return RobotGeometry(
        urdf_path=path,
        root_link=ROOT_LINK,
        base_link=BASE_LINK,
        camera_frame=CAMERA_FRAME,
        wheel_left_joint=WHEEL_JOINTS[0],
        wheel_right_joint=WHEEL_JOINTS[1],
        wheel_radius=float(sphere.radius),
        wheel_separation=float(np.linalg.norm(left - right)),
        wheel_axle_height=float((left[2] + right[2]) / 2),
        camera_x=float(cam[0, 3]),
        camera_y=float(cam[1, 3]),
        camera_z=float(cam[2, 3]),
        camera_yaw=yaw,
        camera_pitch=pitch,
        base_radius=float(cyl.radius),
        base_link_height=float(base_tf[2, 3]),
        base_z_min=cyl_centre_z - float(cyl.length) / 2,
        base_z_max=cyl_centre_z + float(cyl.length) / 2,
        total_mass=float(mass),
    )


def read_robot_geometry(urdf_path: str | Path | None = None) -> RobotGeometry:
    """Read the robot's figures from a URDF (the bundled TurtleBot 2 when ``None``)."""
    if urdf_path is None:
        from tb_explore.paths import default_urdf

        urdf_path = default_urdf()
    path = Path(urdf_path)
    if not path.is_file():
        raise TbExploreError(f"URDF file '{path}' not found")
    return _read(str(path.resolve()))
