"""PyBullet bodies from a loaded World (never ``loadSDF``; see REFERENCE.md).

One body per link: a compound of its collision shapes and a compound of its visual shapes,
placed at the link's world pose. Static models get mass 0. Planes become ``GEOM_PLANE``
bodies (TinyRenderer draws their collision shape; PyBullet has no plane visual). A shape
PyBullet rejects is skipped with a warning; building never raises for one bad shape.

Meshes are read by ``world.meshes.load_mesh`` and handed to PyBullet as vertex and index
arrays, never as files (PyBullet's own readers abort the process on some files): a static
collision mesh is a concave triangle mesh, a dynamic one the convex hull of its vertices, and
a visual is drawn in the SDF's colour or, when the SDF gives none, in the file's material
colours (one visual shape per colour). A mesh over PyBullet's per-shape limits is split into
several shapes. A mesh file that cannot be read is one warning. A world without an upward
ground plane gets one at z = 0, with a warning, so the robot does not fall.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tb_explore.sim.pybullet_gateway import pybullet
from tb_explore.world.meshes import MeshData, MeshError, load_mesh
from tb_explore.world.model import Geometry, Link, Model, Transform, World
from tb_explore.world.sdf import DEFAULT_RGBA

log = logging.getLogger(__name__)

FAR_AWAY = 1.0e4  # [m] links farther than this from the origin are skipped (flown away)
ADDED_GROUND = "ground_plane (added)"  # the name of the floor added to a world without one
NO_GROUND_WARNING = "the world has no ground plane: one was added at z = 0"
# PyBullet's limits for one shape given as arrays (SharedMemoryPublic.h); larger meshes are
# split into several shapes
MAX_SHAPE_VERTICES = 131072
MAX_SHAPE_INDICES = 524288
HULL_DIRECTIONS = 1024  # a dynamic mesh's hull over the vertex limit keeps the extremes along these

Rgba = tuple[float, float, float, float]


@dataclass(frozen=True)
class RenderPart:
    """One visual shape of the world as the renderer sees it: what the culler may hide."""

    body: int
    link: int  # -1 for the base
    rgba: tuple[float, float, float, float]  # the colour it was created with
    corners: np.ndarray | None  # (8, 3) [m] world box around it; None: cannot be bounded
    exact: bool = True  # the corners fix the drawn shape (a box); False for a mesh's box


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


def box_corners(points: np.ndarray) -> np.ndarray:
    """The 8 corners of the axis-aligned box around ``points`` (n, 3) [m]."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    return np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )


def _submesh(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The vertices ``faces`` use, and ``faces`` renumbered into them."""
    used, inverse = np.unique(faces.ravel(), return_inverse=True)
    return vertices[used], inverse.reshape(-1, 3)


def mesh_pieces(vertices: np.ndarray, faces: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """``(vertices, faces)`` split into pieces within PyBullet's per-shape limits."""
    out = []
    todo = [faces]
    while todo:
        f = todo.pop()
        v, g = _submesh(vertices, f)
        if (len(v) <= MAX_SHAPE_VERTICES and 3 * len(g) <= MAX_SHAPE_INDICES) or len(f) == 1:
            out.append((v, g))
        else:
            half = len(f) // 2
            todo += [f[half:], f[:half]]
    return out


def hull_points(vertices: np.ndarray) -> np.ndarray:
    """Points whose convex hull PyBullet builds for a dynamic mesh: all vertices, or, over
    its limit, the extreme vertices along ``HULL_DIRECTIONS`` spread directions."""
    v = np.unique(vertices, axis=0)
    if len(v) <= MAX_SHAPE_VERTICES:
        return v
    i = np.arange(HULL_DIRECTIONS) + 0.5
    polar = np.arccos(1.0 - 2.0 * i / HULL_DIRECTIONS)
    azimuth = math.pi * (1.0 + 5.0**0.5) * i
    dirs = np.stack(
        [np.sin(polar) * np.cos(azimuth), np.sin(polar) * np.sin(azimuth), np.cos(polar)], axis=1
    )
    columns = np.ascontiguousarray((v - v.mean(axis=0)).T)  # (3, n)
    extremes = [np.argmax(d @ columns, axis=1) for d in np.array_split(dirs, 16)]
    return v[np.unique(np.concatenate(extremes))]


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
    raise ValueError(f"no primitive shape for kind '{g.kind}'")


def _mesh_kwargs(
    mesh: MeshData, g: Geometry, visual: bool, static: bool
) -> list[tuple[dict, Rgba, np.ndarray]]:
    """(keyword arguments, colour, vertices) of the PyBullet shapes of one mesh geometry."""
    sdf_rgba = (float(g.rgba[0]), float(g.rgba[1]), float(g.rgba[2]), 1.0)
    if not visual and not static:
        points = hull_points(mesh.vertices)
        return [({"shapeType": pybullet.GEOM_MESH, "vertices": points.tolist()}, sdf_rgba, points)]
    if visual and mesh.colors and tuple(g.rgba) == DEFAULT_RGBA:
        groups = [((c[0], c[1], c[2], 1.0), mesh.faces[idx]) for c, idx in mesh.colors]
    else:
        groups = [(sdf_rgba, mesh.faces)]
    out = []
    for rgba, faces in groups:
        for v, f in mesh_pieces(mesh.vertices, faces):
            kwargs = {
                "shapeType": pybullet.GEOM_MESH,
                "vertices": v.tolist(),
                "indices": f.ravel().tolist(),
            }
            if not visual:
                kwargs["flags"] = pybullet.GEOM_FORCE_CONCAVE_TRIMESH
            out.append((kwargs, rgba, v))
    return out


class _Builder:
    def __init__(self, client: int) -> None:
        self.client = client
        self.bodies: list[int] = []
        self.floor: set[int] = set()
        self.names: dict[int, str] = {}
        self.warnings: list[str] = []
        self.parts: list[RenderPart] = []
        self.planes: list[tuple[int, np.ndarray, np.ndarray]] = []
        self.meshes: dict[tuple[str, tuple[float, ...]], MeshData | None] = {}
        self.bad_files: set[str] = set()  # mesh files already warned about

    def warn(self, msg: str) -> None:
        self.warnings.append(msg)
        log.warning("%s", msg)

    def mesh(self, g: Geometry, where: str) -> MeshData | None:
        """The triangles of a mesh geometry, each file and scale read once per build; None
        when the file cannot be read (one warning per file, at its first use)."""
        key = (str(g.mesh_path), tuple(g.size))
        if key not in self.meshes:
            try:
                self.meshes[key] = load_mesh(str(g.mesh_path), (g.size[0], g.size[1], g.size[2]))
            except MeshError as exc:
                self.meshes[key] = None
                if str(g.mesh_path) not in self.bad_files:
                    self.bad_files.add(str(g.mesh_path))
                    self.warn(f"{where}: skipped mesh ({exc})")
        return self.meshes[key]

    def shapes(
        self, g: Geometry, link: Link, visual: bool, static: bool, where: str
    ) -> list[tuple[int, Rgba, np.ndarray | None, bool]]:
        """Create a geometry's shapes in the link's frame: (shape id, colour, world corners of
        a static visual or None, corners exact). [] (with a warning) when it fails."""
        why = _check(g)
        pieces: list[tuple[dict, Rgba, np.ndarray | None]] = []
        if why is None and g.kind == "mesh":
            mesh = self.mesh(g, where)
            if mesh is None:
                return []
            pieces = list(_mesh_kwargs(mesh, g, visual, static))
        elif why is None:
            rgba = (float(g.rgba[0]), float(g.rgba[1]), float(g.rgba[2]), 1.0)
            pieces = [(_shape_kwargs(g, visual, static), rgba, None)]
        if why is not None:
            self.warn(f"{where}: skipped {g.kind} ({why})")
            return []
        pos, quat = _relative(link.pose, g.pose)
        out = []
        for kwargs, rgba, local in pieces:
            sid = self._create(kwargs, visual, rgba, pos, quat, g.kind, where)
            if sid < 0:
                return []
            corners, exact = None, True
            if visual and static:
                if local is None:
                    corners = bounding_corners(g)
                else:
                    pose = g.pose.matrix()
                    world = local @ pose[:3, :3].T + pose[:3, 3]
                    corners, exact = box_corners(world), False
            out.append((sid, rgba, corners, exact))
        return out

    def _create(
        self,
        kwargs: dict,
        visual: bool,
        rgba: Rgba,
        pos: list[float],
        quat: list[float],
        kind: str,
        where: str,
    ) -> int:
        """One PyBullet shape; -1 (with a warning) when PyBullet refuses it."""
        try:
            if visual:
                sid = pybullet.createVisualShape(
                    rgbaColor=list(rgba),  # alpha is 1: TinyRenderer hides alpha 0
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
            self.warn(f"{where}: skipped {kind} (pybullet: {exc})")
            return -1
        if sid < 0:
            self.warn(f"{where}: skipped {kind} (pybullet refused it)")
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
            for sid, *_ in self.shapes(g, link, visual=False, static=True, where=name):
                bid = self.body(0.0, sid, -1, link, name)
                if bid >= 0:
                    self.floor.add(bid)
                    self._plane(bid, g)
        cols = [s[0] for g in solids for s in self.shapes(g, link, False, static, name)]
        vis_info = [
            s
            for g in link.visuals
            if g.kind != "plane"
            for s in self.shapes(g, link, True, static, name)
        ]
        viss = [s[0] for s in vis_info]
        if not cols and not viss:
            return
        if len(cols) <= 1 and len(viss) <= 1:
            bid = self.body(mass, cols[0] if cols else -1, viss[0] if viss else -1, link, name)
            if bid >= 0:
                self._parts(bid, vis_info)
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
        self._parts(bid, vis_info)

    def _parts(self, bid: int, visuals: list[tuple[int, Rgba, np.ndarray | None, bool]]) -> None:
        """Record the visual shapes of a new body: the base carries the first, link i the rest."""
        for i, (_, rgba, corners, exact) in enumerate(visuals):
            self.parts.append(RenderPart(bid, i - 1, rgba, corners, exact))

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
