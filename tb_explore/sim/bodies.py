"""PyBullet bodies from a loaded World (never ``loadSDF``; see REFERENCE.md).

One body per link: a compound of its collision shapes and a compound of its visual shapes,
placed at the link's world pose. Static models get mass 0. Planes become ``GEOM_PLANE``
bodies (TinyRenderer draws their collision shape; PyBullet has no plane visual). A shape
PyBullet rejects is skipped with a warning; building never raises for one bad shape.

Mesh files are checked before PyBullet sees them: it crashes the process on some broken
files (an ASCII or truncated STL as a convex shape, a COLLADA file without its schema) and
silently makes an empty shape of others (an OBJ without faces). A world without an upward
ground plane gets one at z = 0, with a warning, so the robot does not fall.
"""

from __future__ import annotations

import functools
import logging
import math
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tb_explore.errors import WorldError
from tb_explore.sim.pybullet_gateway import pybullet
from tb_explore.world.model import Geometry, Link, Model, Transform, World
from tb_explore.world.sdf import read_xml

log = logging.getLogger(__name__)

FAR_AWAY = 1.0e4  # [m] links farther than this from the origin are skipped (flown away)
ADDED_GROUND = "ground_plane (added)"  # the name of the floor added to a world without one
NO_GROUND_WARNING = "the world has no ground plane: one was added at z = 0"
_COLLADA = "{http://www.collada.org/2005/11/COLLADASchema}"


@dataclass(frozen=True)
class RenderPart:
    """One visual shape of the world as the renderer sees it: what the culler may hide."""

    body: int
    link: int  # -1 for the base
    rgba: tuple[float, float, float, float]  # the colour it was created with
    corners: np.ndarray | None  # (8, 3) [m] world box around it; None: cannot be bounded


@dataclass(frozen=True)
class BuiltWorld:
    """The bodies made for a world."""

    bodies: tuple[int, ...]  # every body id created
    floor: frozenset[int]  # bodies of the ground (planes): bumpers ignore them
    names: dict[int, str]  # body id -> "model/link"
    warnings: tuple[str, ...]  # shapes that were skipped, one line each
    parts: tuple[RenderPart, ...] = ()  # visual shapes; static primitives have corners
    planes: tuple[tuple[int, np.ndarray, np.ndarray], ...] = ()  # (body, point, unit normal)


def bounding_corners(g: Geometry) -> np.ndarray | None:
    """The 8 world corners [m] of a box around a primitive's shape (None for meshes, planes).

    Tessellated cylinders and spheres have their vertices on the true surface, so the box
    around the true shape also bounds what the renderer draws.
    """
    if g.kind == "box":
        half = np.array(g.size[:3], dtype=float) / 2.0
    elif g.kind == "cylinder":
        half = np.array([g.size[0], g.size[0], g.size[1] / 2.0])
    elif g.kind == "sphere":
        half = np.full(3, float(g.size[0]))
    else:
        return None
    q = np.asarray(g.pose.quaternion, dtype=float)
    q = q / np.linalg.norm(q)
    x, y, z, w = q
    rot = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    return (signs * half) @ rot.T + np.asarray(g.pose.position, dtype=float)


def _relative(parent: Transform, child: Transform) -> tuple[list[float], list[float]]:
    """``child`` in ``parent``'s frame (position, quaternion)."""
    inv_p, inv_q = pybullet.invertTransform(parent.position, parent.quaternion)
    pos, quat = pybullet.multiplyTransforms(inv_p, inv_q, child.position, child.quaternion)
    return list(pos), list(quat)


def _check(g: Geometry) -> str | None:
    """Why a geometry cannot be built, or None."""
    if not all(math.isfinite(v) for v in (*g.pose.position, *g.pose.quaternion, *g.size)):
        return "non-finite pose or size"
    if g.kind == "mesh":
        if not g.mesh_path or not Path(g.mesh_path).is_file():
            return f"mesh file '{g.mesh_path}' not found"
        if len(g.size) != 3:
            return "mesh scale needs 3 numbers"
        return None
    need = {"box": 3, "cylinder": 2, "sphere": 1, "plane": 3}.get(g.kind)
    if need is None:
        return f"unknown geometry kind '{g.kind}'"
    if len(g.size) < need:
        return f"{g.kind} needs {need} size numbers"
    if g.kind != "plane" and min(g.size[:need]) <= 0:
        return f"{g.kind} size must be positive"
    return None


def _obj_problem(path: Path) -> str | None:
    vertices = faces = 0
    with open(path, "rb") as fh:
        for line in fh:
            if line.startswith(b"v "):
                vertices += 1
            elif line.startswith(b"f "):
                faces += 1
            if vertices >= 3 and faces >= 1:
                return None
    return f"OBJ file '{path}' has no faces ({vertices} vertices, {faces} faces)"


def _stl_problem(path: Path) -> str | None:
    size = path.stat().st_size
    with open(path, "rb") as fh:
        head = fh.read(84)
    if len(head) == 84:
        (count,) = struct.unpack("<I", head[80:84])
        if count > 0 and size == 84 + 50 * count:
            return None
    if head.lstrip().lower().startswith(b"solid"):
        return f"STL file '{path}' is ASCII; PyBullet reads binary STL only"
    return f"STL file '{path}' is not a valid binary STL ({size} bytes)"


def _dae_problem(path: Path, visual: bool) -> str | None:
    if not visual:
        return f"COLLADA file '{path}': PyBullet cannot use .dae meshes for collision"
    try:
        root = read_xml(path, "mesh file")
    except WorldError as exc:
        return str(exc)
    if root.tag != f"{_COLLADA}COLLADA":
        return f"COLLADA file '{path}' has no COLLADA 1.4 root element"
    for tag in ("triangles", "polylist", "polygons"):
        if root.find(f".//{_COLLADA}{tag}") is not None:
            return None
    return f"COLLADA file '{path}' has no triangles"


@functools.lru_cache(maxsize=256)
def _mesh_problem_cached(path: str, visual: bool, _stamp: tuple[int, int]) -> str | None:
    p = Path(path)
    ext = p.suffix.lower()
    try:
        if ext == ".obj":
            return _obj_problem(p)
        if ext == ".stl":
            return _stl_problem(p)
        if ext == ".dae":
            return _dae_problem(p, visual)
    except OSError as exc:
        return f"mesh file '{path}' cannot be read: {exc.strerror}"
    return f"mesh file '{path}': format '{ext}' is not supported (.obj, .stl, .dae)"


def mesh_problem(path: str, visual: bool) -> str | None:
    """Why PyBullet cannot use the mesh file ``path`` (as a visual or a collision shape),
    or None when it can: checked here because PyBullet crashes on some broken files."""
    try:
        st = Path(path).stat()
    except OSError as exc:
        return f"mesh file '{path}' cannot be read: {exc.strerror}"
    return _mesh_problem_cached(path, visual, (st.st_mtime_ns, st.st_size))


def _shape_kwargs(g: Geometry, visual: bool, static: bool) -> dict:
    """Keyword arguments of createCollisionShape / createVisualShape for one geometry."""
    if g.kind == "box":
        return {"shapeType": pybullet.GEOM_BOX, "halfExtents": [s / 2.0 for s in g.size[:3]]}
    if g.kind == "sphere":
        return {"shapeType": pybullet.GEOM_SPHERE, "radius": g.size[0]}
    if g.kind == "cylinder":
        key = "length" if visual else "height"  # PyBullet's own inconsistency
        return {"shapeType": pybullet.GEOM_CYLINDER, "radius": g.size[0], key: g.size[1]}
    if g.kind == "plane":
        return {"shapeType": pybullet.GEOM_PLANE, "planeNormal": list(g.size[:3])}
    kwargs = {"shapeType": pybullet.GEOM_MESH, "fileName": g.mesh_path, "meshScale": list(g.size)}
    if static and not visual:
        kwargs["flags"] = pybullet.GEOM_FORCE_CONCAVE_TRIMESH
    return kwargs


class _Builder:
    def __init__(self, client: int) -> None:
        self.client = client
        self.bodies: list[int] = []
        self.floor: set[int] = set()
        self.names: dict[int, str] = {}
        self.warnings: list[str] = []
        self.parts: list[RenderPart] = []
        self.planes: list[tuple[int, np.ndarray, np.ndarray]] = []

    def warn(self, msg: str) -> None:
        self.warnings.append(msg)
        log.warning("%s", msg)

    def shape(self, g: Geometry, link: Link, visual: bool, static: bool, where: str) -> int:
        """Create one shape in the link's frame; -1 (with a warning) when it fails."""
        why = _check(g)
        if why is None and g.kind == "mesh":
            why = mesh_problem(str(g.mesh_path), visual)
        if why is not None:
            self.warn(f"{where}: skipped {g.kind} ({why})")
            return -1
        pos, quat = _relative(link.pose, g.pose)
        kwargs = _shape_kwargs(g, visual, static)
        try:
            if visual:
                rgba = [*g.rgba[:3], 1.0]  # alpha forced to 1: TinyRenderer hides alpha 0
                sid = pybullet.createVisualShape(
                    rgbaColor=rgba,
                    visualFramePosition=pos,
                    visualFrameOrientation=quat,
                    physicsClientId=self.client,
                    **kwargs,
                )
            else:
                sid = pybullet.createCollisionShape(
                    collisionFramePosition=pos,
                    collisionFrameOrientation=quat,
                    physicsClientId=self.client,
                    **kwargs,
                )
        except pybullet.error as exc:
            self.warn(f"{where}: skipped {g.kind} (pybullet: {exc})")
            return -1
        if sid < 0:
            self.warn(f"{where}: skipped {g.kind} (pybullet refused it)")
        return sid

    def body(self, mass: float, col: int, vis: int, link: Link, name: str) -> int:
        try:
            bid = pybullet.createMultiBody(
                baseMass=mass,
                baseCollisionShapeIndex=col,
                baseVisualShapeIndex=vis,
                basePosition=list(link.pose.position),
                baseOrientation=list(link.pose.quaternion),
                physicsClientId=self.client,
            )
        except pybullet.error as exc:
            self.warn(f"{name}: body not created (pybullet: {exc})")
            return -1
        self.bodies.append(bid)
        self.names[bid] = name
        return bid

    def link(self, model: Model, link: Link) -> None:
        name = f"{model.name}/{link.name}"
        if not all(math.isfinite(v) for v in link.pose.position) or (
            float(np.linalg.norm(link.pose.position)) > FAR_AWAY
        ):
            self.warn(f"{name}: skipped (pose {link.pose.position} is out of the world)")
            return
        static = model.static
        mass = 0.0 if static else max(float(link.mass), 1e-3)
        planes = [g for g in link.collisions if g.kind == "plane"]
        solids = [g for g in link.collisions if g.kind != "plane"]
        for g in planes:
            sid = self.shape(g, link, visual=False, static=True, where=name)
            if sid >= 0:
                bid = self.body(0.0, sid, -1, link, name)
                if bid >= 0:
                    self.floor.add(bid)
                    self._plane(bid, g)
        cols = [s for g in solids if (s := self.shape(g, link, False, static, name)) >= 0]
        vis_pairs = [
            (s, g)
            for g in link.visuals
            if g.kind != "plane" and (s := self.shape(g, link, True, static, name)) >= 0
        ]
        viss = [s for s, _ in vis_pairs]
        if not cols and not viss:
            return
        if len(cols) <= 1 and len(viss) <= 1:
            bid = self.body(mass, cols[0] if cols else -1, viss[0] if viss else -1, link, name)
            if bid >= 0:
                self._parts(bid, [g for _, g in vis_pairs], static)
            return
        # Several shapes: base carries the first of each, fixed child links carry the rest
        # (a dynamic link's mass is shared out: zero-mass children upset the solver).
        n = max(len(cols), len(viss))
        share = mass / n
        cols += [-1] * (n - len(cols))
        viss += [-1] * (n - len(viss))
        try:
            bid = pybullet.createMultiBody(
                baseMass=share,
                baseCollisionShapeIndex=cols[0],
                baseVisualShapeIndex=viss[0],
                basePosition=list(link.pose.position),
                baseOrientation=list(link.pose.quaternion),
                linkMasses=[share] * (n - 1),
                linkCollisionShapeIndices=cols[1:],
                linkVisualShapeIndices=viss[1:],
                linkPositions=[[0.0, 0.0, 0.0]] * (n - 1),
                linkOrientations=[[0.0, 0.0, 0.0, 1.0]] * (n - 1),
                linkInertialFramePositions=[[0.0, 0.0, 0.0]] * (n - 1),
                linkInertialFrameOrientations=[[0.0, 0.0, 0.0, 1.0]] * (n - 1),
                linkParentIndices=[0] * (n - 1),
                linkJointTypes=[pybullet.JOINT_FIXED] * (n - 1),
                linkJointAxis=[[0.0, 0.0, 1.0]] * (n - 1),
                physicsClientId=self.client,
            )
        except pybullet.error as exc:
            self.warn(f"{name}: body not created (pybullet: {exc})")
            return
        self.bodies.append(bid)
        self.names[bid] = name
        self._parts(bid, [g for _, g in vis_pairs], static)

    def _parts(self, bid: int, visuals: list[Geometry], static: bool) -> None:
        """Record the visual shapes of a new body: the base carries the first, link i the rest."""
        for i, g in enumerate(visuals):
            corners = bounding_corners(g) if static else None
            rgba = (float(g.rgba[0]), float(g.rgba[1]), float(g.rgba[2]), 1.0)
            self.parts.append(RenderPart(bid, i - 1, rgba, corners))

    def _plane(self, bid: int, g: Geometry) -> None:
        """Record a ground plane's world point and unit normal (its shape frame's z-like axis)."""
        n = np.asarray(g.size[:3], dtype=float)
        norm = float(np.linalg.norm(n))
        if norm == 0.0 or not math.isfinite(norm):
            return
        rot = np.asarray(pybullet.getMatrixFromQuaternion(g.pose.quaternion)).reshape(3, 3)
        self.planes.append((bid, np.asarray(g.pose.position, dtype=float), rot @ (n / norm)))


def build_world(world: World, client: int) -> BuiltWorld:
    """Create the bodies of every model of ``world`` on ``client``."""
    b = _Builder(client)
    for model in world.models:
        for link in model.links:
            b.link(model, link)
        if model.is_ground:
            b.floor.update(bid for bid, n in b.names.items() if n.startswith(f"{model.name}/"))
    if not any(normal[2] > 0.7 for _, _, normal in b.planes):
        b.warn(NO_GROUND_WARNING)
        plane = Geometry("plane", Transform(), (0.0, 0.0, 1.0, 100.0, 100.0))
        ground = Link("link", Transform(), (plane,), ())
        b.link(Model(ADDED_GROUND, True, (ground,)), ground)
    return BuiltWorld(
        tuple(b.bodies),
        frozenset(b.floor),
        dict(b.names),
        tuple(b.warnings),
        tuple(b.parts),
        tuple(b.planes),
    )
