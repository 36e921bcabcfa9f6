"""Which model of a world is the robot: recognised by what it is, not by its name.

A world saved by Gazebo with the TurtleBot in it (the course's worlds embed ``mobile_base``)
holds the robot as a model; tb_explore removes it and starts its own robot at its pose. The
robot is a model with a mobile base:

- a drive plugin (differential, skid-steer, planar-move, Kobuki, TurtleBot3 ... controllers), or
- a ``base_footprint`` or ``base_link`` link together with a revolute or continuous joint
  that drives a wheel (the joint's name or its child link's name says "wheel"), or
- a ``base_footprint`` or ``base_link`` link and no geometry at all: a marker of where the
  robot starts (``worlds generate`` writes one), which holds nothing of the world.

A static model is never the robot (a static model named ``turtlebot3_world`` is a world).
An ``<include>`` whose model file cannot be found is taken for the robot only when its name
names a robot model (``turtlebot3_burger``, ``kobuki``, ``mobile_base`` ...) and not a world
(``turtlebot3_world``, ``turtlebot3_house``, ``..._stage_1``): nothing else about it is known.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET

from tb_explore.world._sdf_text import text_of

# Plugins that drive a mobile base (Gazebo classic .so names and gz-sim system names).
_DRIVE_PLUGIN = re.compile(
    r"diff[_-]?drive|differential|skid[_-]?steer|planar[_-]?move|tricycle|ackermann|mecanum"
    r"|kobuki|turtlebot3[_-]?(diff|drive)|tracked[_-]?vehicle",
    re.IGNORECASE,
)
_BASE_LINKS = frozenset({"base_footprint", "base_link"})
_WHEEL = re.compile(r"wheel", re.IGNORECASE)
_DRIVEN_JOINTS = frozenset({"revolute", "continuous"})
# Names of robot models, for includes that cannot be opened; world-like names are excluded.
_ROBOT_NAME = re.compile(r"turtlebot|kobuki|mobile_base", re.IGNORECASE)
_WORLD_WORDS = re.compile(
    r"world|house|stage|arena|maze|map|room|building|office|autorace|track|city|warehouse",
    re.IGNORECASE,
)


def has_drive_plugin(model: ET.Element) -> bool:
    """True when a ``<plugin>`` directly in ``model`` drives a mobile base."""
    for plugin in model.findall("plugin"):
        label = f"{plugin.get('filename') or ''} {plugin.get('name') or ''}"
        if _DRIVE_PLUGIN.search(label):
            return True
    return False


def _has_base_link(model: ET.Element) -> bool:
    """True when ``model`` has a link named base_footprint or base_link."""
    return any((lk.get("name") or "").strip() in _BASE_LINKS for lk in model.findall("link"))


def has_wheeled_base(model: ET.Element) -> bool:
    """True when ``model`` has a base_footprint/base_link link and a joint turning a wheel."""
    if not _has_base_link(model):
        return False
    for joint in model.findall("joint"):
        if (joint.get("type") or "").strip().lower() not in _DRIVEN_JOINTS:
            continue
        child = joint.find("child")
        child_name = text_of(child) if child is not None else ""
        if _WHEEL.search(joint.get("name") or "") or _WHEEL.search(child_name):
            return True
    return False


def is_start_marker(model: ET.Element) -> bool:
    """True when ``model`` has a base_footprint/base_link link and no shape anywhere."""
    if not _has_base_link(model):
        return False
    return not any(True for tag in ("collision", "visual") for _ in model.iter(tag))


def is_robot_model(model: ET.Element, static: bool) -> bool:
    """True when the ``<model>`` element is a mobile robot (see the module docstring)."""
    if static:
        return False
    return has_drive_plugin(model) or has_wheeled_base(model) or is_start_marker(model)


def names_a_robot(name: str) -> bool:
    """True when a model name (of an include that cannot be opened) names a robot model."""
    return bool(_ROBOT_NAME.search(name or "")) and not _WORLD_WORDS.search(name or "")
