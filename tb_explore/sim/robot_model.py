"""The robot's geometry, read from the URDF (the one place its numbers live).

Everything the simulator and the sensors need (wheel radius and separation, the camera's
mounting, the base cylinder the bumpers sit on) comes out of ``urdf/turtlebot2.urdf`` (read by
:mod:`tb_explore.sim.urdf_tree`), so editing the URDF changes the simulation consistently.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from tb_explore.errors import TbExploreError
from tb_explore.sim.urdf_tree import Collision, UrdfError, UrdfTree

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


def _only_shape(urdf: UrdfTree, link_name: str, kind: str) -> Collision:
    link = urdf.links.get(link_name)
    if link is None:
        raise TbExploreError(f"URDF has no link '{link_name}'")
    for col in link.collisions:
        if col.kind == kind:
            return col
    raise TbExploreError(f"URDF link '{link_name}' has no {kind} collision shape")


@lru_cache(maxsize=4)
def _load(path: str) -> UrdfTree:
    try:
        return UrdfTree.load(path)
    except (UrdfError, OSError) as exc:
        raise TbExploreError(f"cannot read URDF '{path}': {exc}") from None


@lru_cache(maxsize=4)
def _read(path: str) -> RobotGeometry:
    urdf = _load(path)
    if urdf.root != ROOT_LINK:
        raise TbExploreError(f"URDF root link is '{urdf.root}', expected '{ROOT_LINK}'")

    def tf(frame: str) -> np.ndarray:
        if frame not in urdf.links:
            raise TbExploreError(f"URDF has no link '{frame}'")
        return urdf.transform(frame)

    wheel_links = []
    for joint_name in WHEEL_JOINTS:
        joint = urdf.joints.get(joint_name)
        if joint is None or joint.type != "continuous":
            raise TbExploreError(f"URDF needs a continuous joint '{joint_name}'")
        wheel_links.append(joint.child)
    left = tf(wheel_links[0])[:3, 3]
    right = tf(wheel_links[1])[:3, 3]
    sphere = _only_shape(urdf, wheel_links[0], "sphere")
    cyl = _only_shape(urdf, BASE_LINK, "cylinder")
    base_tf = tf(BASE_LINK)
    cyl_center_z = float((base_tf @ cyl.origin)[2, 3])
    cam = tf(CAMERA_FRAME)
    yaw, pitch = _yaw_pitch(cam[:3, :3])
    mass = sum(link.mass for link in urdf.links.values() if link.mass is not None)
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
        base_z_min=cyl_center_z - float(cyl.length) / 2,
        base_z_max=cyl_center_z + float(cyl.length) / 2,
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


LEAN_MARGIN = 0.005  # [m] a shape must stay this far inside the base cylinder's radius


@dataclass(frozen=True)
class LeanRobot:
    """A copy of the robot's URDF without the collision shapes the base always shields."""

    urdf_text: str  # the lean URDF (same visuals and inertia; mesh paths made absolute)
    links: tuple[str, ...]  # links whose collision shapes were dropped
    z_min: float  # [m] lowest point of the dropped shapes above the floor
    z_max: float  # [m] highest point


def _shape_extent(col: Collision, tf: np.ndarray) -> tuple[float, float, float] | None:
    """(largest horizontal distance from the base axis, lowest z, highest z) [m] of a
    collision shape placed by ``tf`` in base_footprint; None for shapes not handled."""
    axis = tf[:3, 2]
    center = tf[:3, 3]
    if col.kind == "cylinder" and abs(float(axis[2])) > 1.0 - 1e-9:  # upright cylinder
        r, half = float(col.radius), float(col.length) / 2.0
        return float(np.hypot(center[0], center[1])) + r, center[2] - half, center[2] + half
    if col.kind == "box":
        half = np.asarray(col.size, dtype=float) / 2.0
    elif col.kind == "cylinder":
        r = float(col.radius)
        half = np.array([r, r, float(col.length) / 2.0])
    elif col.kind == "sphere":
        half = np.full(3, float(col.radius))
    else:
        return None
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
    pts = (signs * half) @ tf[:3, :3].T + center
    return float(np.hypot(pts[:, 0], pts[:, 1]).max()), pts[:, 2].min(), pts[:, 2].max()


@lru_cache(maxsize=4)
def lean_robot(urdf_path: str | None = None) -> LeanRobot | None:
    """The URDF without collision shapes lying inside the base cylinder's radius and wholly
    above it (plates, poles, the Kinect box): anything upright that reaches them from the
    side meets the wider base first. None when no shape qualifies.

    Those shapes only add contact work to every physics step; the inertia, the visuals and
    every other collision stay as they are.
    """
    import xml.etree.ElementTree as ET

    import defusedxml.ElementTree as SafeET

    geo = read_robot_geometry(urdf_path)
    urdf = _load(geo.urdf_path)
    drop: list[str] = []
    z_lo, z_hi = math.inf, -math.inf
    for link in urdf.links.values():
        if not link.collisions or link.name in (BASE_LINK, ROOT_LINK):
            continue
        joint = urdf.parent_joint(link.name)
        if joint is None or joint.type != "fixed":
            continue  # wheels and anything that moves keep their shapes
        tf = urdf.transform(link.name)
        extents = []
        for col in link.collisions:
            ext = _shape_extent(col, tf @ col.origin)
            if ext is None:
                break
            extents.append(ext)
        else:
            radius = max(e[0] for e in extents)
            lo, hi = min(e[1] for e in extents), max(e[2] for e in extents)
            if radius <= geo.base_radius - LEAN_MARGIN and lo >= geo.base_z_max:
                drop.append(link.name)
                z_lo, z_hi = min(z_lo, float(lo)), max(z_hi, float(hi))
    if not drop:
        return None
    tree = SafeET.parse(geo.urdf_path)
    for link in tree.getroot().iter("link"):
        if link.get("name") in drop:
            for col in link.findall("collision"):
                link.remove(col)
    home = Path(geo.urdf_path).resolve().parent
    for mesh in tree.getroot().iter("mesh"):  # the copy is loaded from another folder
        name = mesh.get("filename", "")
        if name and "://" not in name and not Path(name).is_absolute():
            mesh.set("filename", str(home / name))
    text = ET.tostring(tree.getroot(), encoding="unicode")
    log.debug("lean robot: dropped collisions of %s", ", ".join(drop))
    return LeanRobot(text, tuple(drop), z_lo, z_hi)


def load_lean_robot(lean: LeanRobot, flags: int, client: int) -> int:
    """Load ``lean`` into PyBullet ``client`` (``flags`` as for ``loadURDF``) and return its
    body id. The URDF text goes through a temporary folder that is removed at once."""
    import tempfile

    from tb_explore.sim.pybullet_gateway import pybullet

    with tempfile.TemporaryDirectory(prefix="tb_explore_urdf_") as folder:
        path = Path(folder) / "turtlebot2_lean.urdf"
        path.write_text(lean.urdf_text, encoding="utf-8")
        return pybullet.loadURDF(str(path), [0.0, 0.0, 0.0], flags=flags, physicsClientId=client)


def lean_is_safe(world, lean: LeanRobot, geo: RobotGeometry) -> bool:
    """True when no obstacle of ``world`` can touch the lean robot's dropped shapes first.

    Holds when every collision shape that reaches up to the dropped shapes' heights is a
    static upright box or cylinder (a vertical prism) that also reaches down into the base
    cylinder's height band (1 cm at least): whatever meets the dropped shapes from the side
    then meets the wider base first. Floors (planes) are ignored.
    """
    band_top = geo.base_z_max - 0.01  # [m] a prism must reach below this
    for model in world.models:
        for link in model.links:
            for g in link.collisions:
                if g.kind == "plane":
                    continue
                if g.kind not in ("box", "cylinder") or len(g.size) < 2:
                    return False
                q = np.asarray(g.pose.quaternion, dtype=float)
                q = q / np.linalg.norm(q)
                x, y = q[0], q[1]
                axis_z = 1.0 - 2.0 * (x * x + y * y)  # z component of the shape's z axis
                height = g.size[2] if g.kind == "box" else g.size[1]
                z0 = g.pose.position[2] - height / 2.0
                z1 = g.pose.position[2] + height / 2.0
                if abs(axis_z) < 1.0 - 1e-9:  # tilted: bound by its bounding sphere
                    reach = float(np.linalg.norm(g.size[:3] if g.kind == "box" else g.size[:2]))
                    z0, z1 = g.pose.position[2] - reach, g.pose.position[2] + reach
                    if z1 >= lean.z_min:
                        return False
                    continue
                if z1 < lean.z_min:
                    continue  # too low to reach the dropped shapes
                if not model.static or z0 > band_top:
                    return False  # may tip over, or overhangs the base
    return True
