"""SDF elements -> raw model trees (poses still relative to their parents).

``<model>`` / ``<link>`` / ``<collision>`` / ``<visual>`` / ``<geometry>`` / ``<material>`` and
``<include>`` are read here; ``world.sdf`` then applies the ``<state>`` block and places
everything in the world frame. Lights, physics, plugins, sensors, joints ... are ignored.
"""

from __future__ import annotations

import logging
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import numpy as np

from tb_explore.errors import WorldError
from tb_explore.world._resolve import (
    fuel_builtin,
    model_name_of_uri,
    resolve_file,
    resolve_model,
    split_uri,
)
from tb_explore.world._robot import is_robot_model, names_a_robot
from tb_explore.world._sdf_text import (
    MAX_NESTING,
    FileCtx,
    parse_bool,
    parse_numbers,
    parse_pose,
    parse_positive,
    quote,
    read_xml,
    text_of,
)
from tb_explore.world.transforms import invert, pose_matrix

logger = logging.getLogger("tb_explore.world.sdf")

RGBA = tuple[float, float, float, float]

# Approximate colours of the stock Gazebo material scripts (gazebo.material diffuse values).
_SCRIPT_RGBA: dict[str, RGBA] = {
    "gazebo/grey": (0.7, 0.7, 0.7, 1.0),
    "gazebo/gray": (0.7, 0.7, 0.7, 1.0),
    "gazebo/darkgrey": (0.35, 0.35, 0.35, 1.0),
    "gazebo/lightgrey": (0.85, 0.85, 0.85, 1.0),
    "gazebo/white": (1.0, 1.0, 1.0, 1.0),
    "gazebo/flatblack": (0.1, 0.1, 0.1, 1.0),
    "gazebo/black": (0.05, 0.05, 0.05, 1.0),
    "gazebo/red": (0.9, 0.1, 0.1, 1.0),
    "gazebo/redbright": (1.0, 0.2, 0.2, 1.0),
    "gazebo/green": (0.1, 0.8, 0.1, 1.0),
    "gazebo/blue": (0.1, 0.1, 0.9, 1.0),
    "gazebo/skyblue": (0.5, 0.7, 0.95, 1.0),
    "gazebo/yellow": (0.95, 0.9, 0.1, 1.0),
    "gazebo/orange": (1.0, 0.51, 0.05, 1.0),
    "gazebo/purple": (0.6, 0.1, 0.7, 1.0),
    "gazebo/turquoise": (0.1, 0.8, 0.8, 1.0),
    "gazebo/gold": (0.8, 0.65, 0.2, 1.0),
    "gazebo/wood": (0.6, 0.45, 0.28, 1.0),
    "gazebo/woodfloor": (0.55, 0.4, 0.25, 1.0),
    "gazebo/woodpallet": (0.65, 0.5, 0.3, 1.0),
    "gazebo/bricks": (0.6, 0.28, 0.22, 1.0),
    "gazebo/ceiling": (0.9, 0.9, 0.9, 1.0),
    "gazebo/carpetfloor": (0.4, 0.35, 0.3, 1.0),
}


@dataclass
class RawGeom:
    """One shape, its pose relative to its link (resolved after the whole model is read)."""

    name: str
    kind: str
    size: tuple[float, ...]
    pose: np.ndarray  # 4x4, relative to ``relative_to`` ('' = the link)
    relative_to: str = ""
    mesh_path: str | None = None
    rgba: RGBA | None = None  # None: not given in the file


@dataclass
class RawLink:
    """A link, its pose relative to the model frame."""

    name: str
    pose: np.ndarray  # 4x4 in the model frame
    collisions: list[RawGeom] = field(default_factory=list)
    visuals: list[RawGeom] = field(default_factory=list)
    mass: float = 1.0  # [kg]


@dataclass
class RawModel:
    """A model as written: pose relative to its parent (the world for top-level models)."""

    name: str
    static: bool
    pose: np.ndarray  # 4x4
    links: list[RawLink] = field(default_factory=list)
    children: list[RawModel] = field(default_factory=list)
    is_robot: bool = False
    source: str = ""


def _name(elem: ET.Element, fallback: str) -> str:
    name = (elem.get("name") or "").strip()
    return name if name else fallback


def _rgba(ctx: FileCtx, elem: ET.Element, where: str) -> RGBA | None:
    """3 or 4 numbers in [0, 1] (alpha 1 when 3); a bad colour is a warning, not an error."""
    if not text_of(elem):
        return None
    try:
        vals = parse_numbers(ctx, elem, where, (3, 4))
    except WorldError as exc:  # a bad colour never stops a load
        ctx.session.warn(f"{exc}; colour ignored")
        return None
    vals = [min(1.0, max(0.0, v)) for v in vals]
    if len(vals) == 3:
        vals.append(1.0)
    return (vals[0], vals[1], vals[2], vals[3])


def _material(ctx: FileCtx, visual: ET.Element, where: str) -> RGBA | None:
    mat = visual.find("material")
    if mat is None:
        return None
    for tag in ("diffuse", "ambient"):
        elem = mat.find(tag)
        if elem is not None:
            rgba = _rgba(ctx, elem, f"{where}/material/{tag}")
            if rgba is not None:
                return rgba
    script = mat.find("script")
    if script is not None:
        name_elem = script.find("name")
        if name_elem is not None:
            return _SCRIPT_RGBA.get(text_of(name_elem).lower())
    return None


def _geometry(
    ctx: FileCtx, owner: ET.Element, where: str, name: str
) -> list[tuple[str, tuple[float, ...], str | None, np.ndarray]]:
    """(kind, size, mesh_path, offset) shapes of ``owner``'s <geometry>; [] when skipped."""
    geom = owner.find("geometry")
    if geom is None:
        ctx.session.warn(f"{ctx.label}: {where}: no <geometry>, shape skipped")
        return []
    shapes = [c for c in geom if isinstance(c.tag, str)]
    if not shapes:
        ctx.session.warn(f"{ctx.label}: {where}/geometry: empty <geometry>, shape skipped")
        return []
    shape = shapes[0]
    kind = shape.tag
    at = f"{where}/geometry/{kind}"
    eye = np.eye(4)
    if kind == "box":
        size = parse_positive(ctx, shape.find("size"), f"{at}/size", 3)
        return [("box", tuple(size), None, eye)]
    if kind == "cylinder":
        (radius,) = parse_positive(ctx, shape.find("radius"), f"{at}/radius", 1)
        (length,) = parse_positive(ctx, shape.find("length"), f"{at}/length", 1)
        return [("cylinder", (radius, length), None, eye)]
    if kind == "sphere":
        (radius,) = parse_positive(ctx, shape.find("radius"), f"{at}/radius", 1)
        return [("sphere", (radius,), None, eye)]
    if kind == "capsule":  # SDF 1.8: a cylinder with two hemispherical caps
        (radius,) = parse_positive(ctx, shape.find("radius"), f"{at}/radius", 1)
        (length,) = parse_positive(ctx, shape.find("length"), f"{at}/length", 1)
        top = pose_matrix(0, 0, length / 2, 0, 0, 0)
        bottom = pose_matrix(0, 0, -length / 2, 0, 0, 0)
        return [
            ("cylinder", (radius, length), None, eye),
            ("sphere", (radius,), None, top),
            ("sphere", (radius,), None, bottom),
        ]
    if kind == "plane":
        normal_elem = shape.find("normal")
        normal = [0.0, 0.0, 1.0]
        if normal_elem is not None and text_of(normal_elem):
            normal = parse_numbers(ctx, normal_elem, f"{at}/normal", (3,))
            norm = float(np.linalg.norm(normal))
            if norm <= 0.0:
                raise ctx.error(f"{at}/normal", "normal must not be zero")
            normal = [v / norm for v in normal]
        size_elem = shape.find("size")
        size = [1.0, 1.0]  # SDF default
        if size_elem is not None and text_of(size_elem):
            size = parse_positive(ctx, size_elem, f"{at}/size", 2)
        return [("plane", (*normal, *size), None, eye)]
    if kind == "mesh":
        uri_elem = shape.find("uri")
        uri = text_of(uri_elem) if uri_elem is not None else ""
        if not uri:
            raise ctx.error(f"{at}/uri", "missing (required)")
        scale = [1.0, 1.0, 1.0]
        scale_elem = shape.find("scale")
        if scale_elem is not None and text_of(scale_elem):
            scale = parse_positive(ctx, scale_elem, f"{at}/scale", 3)
        found = resolve_file(uri, (ctx.directory,), ctx.session.model_path)
        if found is None:
            ctx.session.warn(
                f"{ctx.label}: {where}: mesh {quote(uri, 160)} not found "
                "(model path, file:// or relative to the file); shape skipped",
                key=f"mesh:{uri}",
            )
            return []
        return [("mesh", tuple(scale), str(found), eye)]
    if kind == "empty":
        return []
    ctx.session.warn(
        f"{ctx.label}: {at}: unsupported geometry <{kind}>, shape skipped", key=f"geom:{kind}"
    )
    return []


def _relative_to(pose_elem: ET.Element | None) -> str:
    """The frame a ``<pose>`` is expressed in (its ``relative_to``), '' for the default."""
    return (pose_elem.get("relative_to") or "").strip() if pose_elem is not None else ""


def _shapes(ctx: FileCtx, link: ET.Element, tag: str, where: str) -> list[RawGeom]:
    out: list[RawGeom] = []
    for i, elem in enumerate(link.findall(tag)):
        name = _name(elem, f"{tag}_{i}")
        at = f"{where}/{tag} {quote(name)}"
        ctx.count_shape(at)
        pose_elem = elem.find("pose")
        pose = parse_pose(ctx, pose_elem, f"{at}/pose")
        rel = _relative_to(pose_elem)
        rgba = _material(ctx, elem, at) if tag == "visual" else None
        for kind, size, mesh, offset in _geometry(ctx, elem, at, name):
            out.append(RawGeom(name, kind, size, pose @ offset, rel, mesh, rgba))
    return out


def _mass(ctx: FileCtx, link: ET.Element, where: str) -> float:
    inertial = link.find("inertial")
    elem = inertial.find("mass") if inertial is not None else None
    if elem is None or not text_of(elem):
        return 1.0
    (mass,) = parse_numbers(ctx, elem, f"{where}/inertial/mass", (1,))
    if mass < 0.0:
        raise ctx.error(f"{where}/inertial/mass", f"must not be negative, got {mass:g}")
    return mass


def _link(ctx: FileCtx, elem: ET.Element, where: str, index: int) -> tuple[RawLink, str]:
    name = _name(elem, f"link_{index}")
    at = f"{where}/link {quote(name)}"
    ctx.count_entity(at)
    pose_elem = elem.find("pose")
    pose = parse_pose(ctx, pose_elem, f"{at}/pose")
    rel = _relative_to(pose_elem)
    link = RawLink(
        name=name,
        pose=pose,
        collisions=_shapes(ctx, elem, "collision", at),
        visuals=_shapes(ctx, elem, "visual", at),
        mass=_mass(ctx, elem, at),
    )
    return link, rel


class _Frames:
    """Resolves SDF 1.7 ``relative_to`` names inside one model to model-frame transforms."""

    def __init__(self, ctx: FileCtx, where: str, model_name: str) -> None:
        self.ctx = ctx
        self.where = where
        self.model_name = model_name
        self.entries: dict[str, tuple[str, np.ndarray]] = {}
        self.done: dict[str, np.ndarray] = {}

    def add(self, name: str, relative_to: str, pose: np.ndarray) -> None:
        self.entries.setdefault(name, (relative_to, pose))

    def resolve(self, name: str, stack: tuple[str, ...] = ()) -> np.ndarray:
        if name in ("", "__model__", self.model_name):
            return np.eye(4)
        if name in self.done:
            return self.done[name]
        if name not in self.entries:
            raise self.ctx.error(self.where, f"pose relative_to unknown frame {quote(name)}")
        if name in stack or len(stack) > 64:
            raise self.ctx.error(self.where, f"cycle of relative_to frames at {quote(name)}")
        rel, pose = self.entries[name]
        out = self.resolve(rel, (*stack, name)) @ pose
        self.done[name] = out
        return out


def parse_model(ctx: FileCtx, elem: ET.Element, where: str, depth: int, index: int = 0) -> RawModel:
    """Read a ``<model>`` element (links, nested models, nested includes)."""
    name = _name(elem, f"model_{index}")
    at = f"{where}model {quote(name)}" if not where else f"{where}/model {quote(name)}"
    if depth > MAX_NESTING:
        raise ctx.error(at, f"models nested deeper than {MAX_NESTING} levels")
    ctx.count_entity(at)
    pose_elem = elem.find("pose")
    pose = parse_pose(ctx, pose_elem, f"{at}/pose")
    static = parse_bool(ctx, elem.find("static"), f"{at}/static", False)
    if is_robot_model(elem, static):
        return RawModel(name, static, pose, is_robot=True, source=ctx.label)
    model = RawModel(name, static, pose, source=ctx.label)
    frames = _Frames(ctx, at, name)
    link_rel: list[str] = []
    for i, link_elem in enumerate(elem.findall("link")):
        link, rel = _link(ctx, link_elem, at, i)
        model.links.append(link)
        link_rel.append(rel)
        frames.add(link.name, rel, link.pose)
    child_rel: list[str] = []
    for i, child in enumerate(c for c in elem if c.tag in ("model", "include")):
        if child.tag == "model":
            sub = parse_model(ctx, child, at, depth + 1, i)
        else:
            sub = parse_include(ctx, child, at, depth + 1)
        if sub is None:
            continue
        if sub.is_robot:
            logger.info("%s: %s: robot model %r inside a model ignored", ctx.label, at, sub.name)
            continue
        rel_elem = child.find("pose")
        rel = _relative_to(rel_elem)
        model.children.append(sub)
        child_rel.append(rel)
        frames.add(sub.name, rel, sub.pose)
    for i, frame in enumerate(elem.findall("frame")):
        fpose_elem = frame.find("pose")
        fname = _name(frame, f"frame_{i}")
        fpose = parse_pose(ctx, fpose_elem, f"{at}/frame {quote(fname)}/pose")
        frel = _relative_to(fpose_elem)
        frames.add(fname, frel or (frame.get("attached_to") or "").strip(), fpose)
    # Resolve relative_to: links and nested models into the model frame, shapes into links.
    for link, rel in zip(model.links, link_rel, strict=True):
        if rel:
            link.pose = frames.resolve(link.name)
    for sub, rel in zip(model.children, child_rel, strict=True):
        if rel:
            sub.pose = frames.resolve(sub.name)
    for link in model.links:
        for geom in (*link.collisions, *link.visuals):
            if geom.relative_to and geom.relative_to != link.name:
                frame = frames.resolve(geom.relative_to)
                geom.pose = invert(link.pose) @ frame @ geom.pose
            geom.relative_to = ""
    return model


def builtin_model(name: str) -> RawModel | None:
    """Stand-ins for Gazebo's stock ``model://ground_plane`` (``model://sun`` is a light)."""
    if name != "ground_plane":
        return None
    plane = RawGeom("collision", "plane", (0.0, 0.0, 1.0, 100.0, 100.0), np.eye(4))
    vis = RawGeom("visual", "plane", (0.0, 0.0, 1.0, 100.0, 100.0), np.eye(4), rgba=None)
    link = RawLink("link", np.eye(4), [plane], [vis])
    return RawModel("ground_plane", True, np.eye(4), [link], source="builtin")


def parse_include(ctx: FileCtx, elem: ET.Element, where: str, depth: int) -> RawModel | None:
    """Read an ``<include>``: find the model on the model path and apply name/pose/static."""
    uri_elem = elem.find("uri")
    uri = text_of(uri_elem) if uri_elem is not None else ""
    name_elem = elem.find("name")
    name = text_of(name_elem) if name_elem is not None else ""
    at = f"{where}/include {quote(name or uri)}" if where else f"include {quote(name or uri)}"
    if not uri:
        ctx.session.warn(f"{ctx.label}: {at}: <include> without <uri>, skipped")
        return None
    pose_elem = elem.find("pose")
    pose = parse_pose(ctx, pose_elem, f"{at}/pose") if pose_elem is not None else None
    static_elem = elem.find("static")
    static = (
        parse_bool(ctx, static_elem, f"{at}/static", False) if static_elem is not None else None
    )
    target = model_name_of_uri(uri)
    if depth > MAX_NESTING:
        raise ctx.error(at, f"includes nested deeper than {MAX_NESTING} levels")
    path = resolve_model(uri, (ctx.directory,), ctx.session.model_path)
    model: RawModel | None = None
    if path is None:
        builtin = fuel_builtin(uri) or target
        model = builtin_model(builtin)
        if model is None:
            if builtin == "sun":
                logger.info("%s: %s: light model %r ignored", ctx.label, at, uri)
                return None
            if not static and (names_a_robot(name) or names_a_robot(target)):
                # The robot's own model need not be on the path: it is replaced anyway.
                return RawModel(
                    name or target,
                    False,
                    np.eye(4) if pose is None else pose,
                    is_robot=True,
                    source=ctx.label,
                )
            where_looked = (
                "in the local Fuel cache"
                if split_uri(uri)[0] in ("http", "https")
                else f"on the model path ({len(ctx.session.model_path)} folders searched)"
            )
            ctx.session.warn(
                f"{ctx.label}: {at}: included model {quote(uri, 160)} not found "
                f"{where_looked}; skipped",
                key=f"include:{uri}",
            )
            return None
    else:
        resolved = path.resolve()
        if resolved in ctx.include_stack:
            raise ctx.error(at, f"include cycle: {quote(uri, 160)} includes itself")
        root = read_xml(path, what="included model file")
        sub = FileCtx(path, ctx.session, (*ctx.include_stack, resolved))
        if root.tag != "sdf":
            raise sub.error("", f"root element is <{root.tag}>, not <sdf> (included from {at})")
        model_elem = root.find("model")
        if model_elem is None:
            if root.find("light") is not None:
                logger.info("%s: %s: light %r ignored", ctx.label, at, uri)
                return None
            raise sub.error("", f"no <model> in included file (included from {at})")
        model = parse_model(sub, model_elem, "", depth)
    if name:
        model.name = name
    if pose is not None:
        model.pose = pose
    if static is not None:
        model.static = static
    if model.is_robot:
        model.links.clear()
    return model
