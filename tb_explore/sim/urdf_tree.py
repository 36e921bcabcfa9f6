"""A small URDF reader: the link tree, joint origins, collision shapes and masses.

Only what :mod:`tb_explore.sim.robot_model` needs, read with the standard library's XML
parser behind defusedxml, so a run does not pay for importing a mesh library (about 1 s).
Frames follow URDF: a joint's ``origin`` places its child link in its parent's frame
(``xyz`` [m], then ``rpy`` [rad] as fixed-axis roll, pitch, yaw, the same convention as an
SDF pose: :func:`tb_explore.world.transforms.pose_matrix`); transforms are taken
with every joint at position 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import reduce

import defusedxml.ElementTree as SafeET
import numpy as np

from tb_explore.world.transforms import pose_matrix

SHAPES = ("box", "cylinder", "sphere", "mesh")  # a collision without one of these: "none"


class UrdfError(ValueError):
    """The file is not a URDF this reader understands (the message says why)."""


@dataclass(frozen=True)
class Collision:
    """One collision shape of a link, placed by ``origin`` (4 x 4) in the link's frame."""

    kind: str  # "box", "cylinder", "sphere", "mesh" or "none"
    origin: np.ndarray
    size: tuple[float, ...] = ()  # [m] box: (x, y, z) edge lengths
    radius: float = 0.0  # [m] cylinder, sphere
    length: float = 0.0  # [m] cylinder, along its z axis


@dataclass(frozen=True)
class Link:
    """A link: its collision shapes (in file order) and its mass (None: no inertial)."""

    name: str
    collisions: tuple[Collision, ...]
    mass: float | None


@dataclass(frozen=True)
class Joint:
    """A joint: ``origin`` (4 x 4) places ``child`` in ``parent``'s frame."""

    name: str
    type: str
    parent: str
    child: str
    origin: np.ndarray
    axis: tuple[float, float, float] = (1.0, 0.0, 0.0)  # in the child's frame (URDF default)


def _floats(text: str | None, n: int, default: str, where: str) -> tuple[float, ...]:
    parts = (text if text is not None else default).split()
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        raise UrdfError(f"{where}: '{text}' is not {n} numbers") from None
    if len(values) != n or not all(math.isfinite(v) for v in values):
        raise UrdfError(f"{where}: '{text}' is not {n} finite numbers")
    return values


def _origin(elem, where: str) -> np.ndarray:
    if elem is None:
        return np.eye(4)
    xyz = _floats(elem.get("xyz"), 3, "0 0 0", f"{where} origin xyz")
    rpy = _floats(elem.get("rpy"), 3, "0 0 0", f"{where} origin rpy")
    return pose_matrix(*xyz, *rpy)


def _axis(elem, where: str) -> tuple[float, float, float]:
    if elem is None:
        return (1.0, 0.0, 0.0)
    return _floats(elem.get("xyz"), 3, "1 0 0", f"{where} axis")  # type: ignore[return-value]


def _collision(elem, where: str) -> Collision:
    geometry = elem.find("geometry")
    shape = None if geometry is None else next((g for g in geometry if g.tag in SHAPES), None)
    origin = _origin(elem.find("origin"), where)
    if shape is None:
        return Collision("none", origin)
    if shape.tag == "box":
        return Collision("box", origin, size=_floats(shape.get("size"), 3, "", f"{where} box"))
    if shape.tag == "mesh":
        return Collision("mesh", origin)
    (radius,) = _floats(shape.get("radius"), 1, "", f"{where} {shape.tag} radius")
    length = 0.0
    if shape.tag == "cylinder":
        (length,) = _floats(shape.get("length"), 1, "", f"{where} cylinder length")
    return Collision(shape.tag, origin, radius=radius, length=length)


@dataclass(frozen=True)
class UrdfTree:
    """A URDF's links and joints, and the transforms between its frames."""

    links: dict[str, Link]  # in file order
    joints: dict[str, Joint]  # in file order
    root: str  # the one link that is no joint's child
    _parent_joint: dict[str, Joint] = field(repr=False)

    @classmethod
    def load(cls, path: str) -> UrdfTree:
        """Read ``path``; :class:`UrdfError` (or OSError) when it cannot be read."""
        try:
            robot = SafeET.parse(path).getroot()
        except SafeET.ParseError as exc:
            raise UrdfError(f"not well-formed XML ({exc})") from None
        except SafeET.DefusedXmlException as exc:
            raise UrdfError(f"refused XML ({type(exc).__name__})") from None
        if robot.tag != "robot":
            raise UrdfError(f"the root element is <{robot.tag}>, not <robot>")
        links: dict[str, Link] = {}
        for elem in robot.findall("link"):
            name = elem.get("name") or ""
            where = f"link '{name}'"
            shapes = [_collision(c, where) for c in elem.findall("collision")]
            mass_elem = elem.find("inertial/mass")
            mass = None
            if elem.find("inertial") is not None:
                mass = 0.0
                if mass_elem is not None:
                    (mass,) = _floats(mass_elem.get("value"), 1, "0", f"{where} mass")
            links[name] = Link(name, tuple(shapes), mass)
        joints: dict[str, Joint] = {}
        for elem in robot.findall("joint"):
            name = elem.get("name") or ""
            parent, child = elem.find("parent"), elem.find("child")
            if parent is None or child is None:
                raise UrdfError(f"joint '{name}' needs a parent and a child link")
            joint = Joint(
                name,
                elem.get("type") or "",
                parent.get("link") or "",
                child.get("link") or "",
                _origin(elem.find("origin"), f"joint '{name}'"),
                _axis(elem.find("axis"), f"joint '{name}'"),
            )
            for end in (joint.parent, joint.child):
                if end not in links:
                    raise UrdfError(f"joint '{name}' names a link '{end}' the file lacks")
            joints[name] = joint
        parent_joint = {j.child: j for j in joints.values()}
        roots = [n for n in links if n not in parent_joint]
        if len(roots) != 1:
            raise UrdfError(f"the links form no single tree (roots: {', '.join(roots) or 'none'})")
        tree = cls(links, joints, roots[0], parent_joint)
        for name in links:
            tree._chain(name)  # every link reaches the root: no cycles
        return tree

    def _chain(self, frame: str) -> list[Joint]:
        """The joints from the root down to ``frame``."""
        chain: list[Joint] = []
        while frame != self.root:
            joint = self._parent_joint.get(frame)
            if joint is None or len(chain) > len(self.joints):
                raise UrdfError(f"link '{frame}' is not connected to the root")
            chain.append(joint)
            frame = joint.parent
        return chain[::-1]

    def transform(self, frame: str) -> np.ndarray:
        """The 4 x 4 pose of link ``frame`` in the root link's frame (joints at 0)."""
        if frame not in self.links:
            raise UrdfError(f"no link '{frame}'")
        return reduce(np.matmul, (j.origin for j in self._chain(frame)), np.eye(4))

    def parent_joint(self, link: str) -> Joint | None:
        """The joint whose child is ``link`` (None for the root)."""
        return self._parent_joint.get(link)
