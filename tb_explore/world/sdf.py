"""Load Gazebo SDF worlds (``.sdf`` / ``.world``) into the plain-data :class:`World`.

The world is built the way Gazebo shows it: the ``<state>`` block's model and link *world*
poses (and model scales) are applied over the ``<model>`` definitions; where a link has no
state its world pose is model pose * link pose; collision/visual poses are relative to
their link. The robot model (a model with a mobile base, recognised by ``world._robot``; the
course worlds embed the TurtleBot as ``mobile_base``) is removed, its pose becomes
``World.start`` and its name ``World.robot``; models that flew away (|coord| > 1 km or
non-finite) are dropped.

Problems that can be skipped (a mesh or an included model that cannot be found, an
unsupported geometry) are logged as warnings and listed in ``World.warnings``; everything
else raises a one-line :class:`~tb_explore.errors.WorldError` naming the file and element.
"""

from __future__ import annotations

import logging
import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tb_explore.errors import WorldError
from tb_explore.msgs import Pose2D
from tb_explore.paths import bundled_worlds, worlds_dir
from tb_explore.world._resolve import normalise_model_path, search_path
from tb_explore.world._sdf_parse import RawGeom, RawLink, RawModel, parse_include, parse_model
from tb_explore.world._sdf_text import (
    MAX_NESTING,
    FileCtx,
    Session,
    one_line,
    parse_numbers,
    parse_pose,
    quote,
    read_xml,
    text_of,
)
from tb_explore.world.model import Geometry, Link, Model, World
from tb_explore.world.transforms import to_transform, yaw_of

logger = logging.getLogger(__name__)

RUNAWAY_DISTANCE = 1.0e3  # [m] a model or link whose world |x|, |y| or |z| exceeds this flew away
DEFAULT_RGBA = (0.7, 0.7, 0.7, 1.0)

# read_xml: the hardened XML reader (size limit, no entities), also for COLLADA mesh files
__all__ = ["RUNAWAY_DISTANCE", "load_world", "locate_world", "read_xml", "search_path"]


@dataclass
class _ModelState:
    """Saved state of one model: world poses of the model and its links, its scale."""

    pose: np.ndarray | None = None
    scale: tuple[float, float, float] | None = None
    links: dict[str, np.ndarray] = field(default_factory=dict)
    children: dict[str, _ModelState] = field(default_factory=dict)

    def merge(self, other: _ModelState) -> None:
        """Apply a later state over this one."""
        if other.pose is not None:
            self.pose = other.pose
        if other.scale is not None:
            self.scale = other.scale
        self.links.update(other.links)
        for name, child in other.children.items():
            self.children.setdefault(name, _ModelState()).merge(child)


def locate_world(name_or_path: str | os.PathLike[str]) -> Path:
    """The SDF file of a path, or of a bundled world name ('maze' or 'maze.sdf')."""
    raw = str(name_or_path).strip() if name_or_path is not None else ""
    if not raw:
        raise WorldError("no world given (expected an SDF file or a bundled world name)")
    path = Path(raw).expanduser()
    if path.exists():
        return path
    if os.sep not in raw and "/" not in raw:
        stem = raw[:-4] if raw.lower().endswith(".sdf") else raw
        cand = worlds_dir() / f"{stem}.sdf"
        if cand.is_file():
            return cand
    names = ", ".join(bundled_worlds()) or "none"
    raise WorldError(one_line(f"world file not found: {raw} (bundled worlds: {names})"))


def _state_scale(ctx: FileCtx, elem: ET.Element | None, where: str) -> tuple[float, ...] | None:
    if elem is None or not text_of(elem):
        return None
    vals = parse_numbers(ctx, elem, where, (3,), allow_nonfinite=True)
    if not all(math.isfinite(v) and v > 0.0 for v in vals):
        ctx.session.warn(f"{ctx.label}: {where}: scale must be positive, ignored")
        return None
    return tuple(vals)


def _parse_model_state(ctx: FileCtx, elem: ET.Element, where: str, depth: int) -> _ModelState:
    if depth > MAX_NESTING:
        raise ctx.error(where, f"model states nested deeper than {MAX_NESTING} levels")
    out = _ModelState()
    pose_elem = elem.find("pose")
    if pose_elem is not None and text_of(pose_elem):
        out.pose = parse_pose(ctx, pose_elem, f"{where}/pose", allow_nonfinite=True)
    out.scale = _state_scale(ctx, elem.find("scale"), f"{where}/scale")  # type: ignore[assignment]
    for link in elem.findall("link"):
        name = (link.get("name") or "").strip()
        lpose = link.find("pose")
        if name and lpose is not None and text_of(lpose):
            at = f"{where}/link {quote(name)}/pose"
            out.links[name] = parse_pose(ctx, lpose, at, allow_nonfinite=True)
    for child in elem.findall("model"):
        name = (child.get("name") or "").strip()
        if name:
            sub = _parse_model_state(ctx, child, f"{where}/model {quote(name)}", depth + 1)
            out.children.setdefault(name, _ModelState()).merge(sub)
    return out


def _read_states(
    ctx: FileCtx, world: ET.Element
) -> tuple[dict[str, _ModelState], list[ET.Element], set[str]]:
    """Merged model states, inserted model elements and deleted names of every <state>."""
    states: dict[str, _ModelState] = {}
    inserted: list[ET.Element] = []
    deleted: set[str] = set()
    for state in world.findall("state"):
        for elem in state.findall("model"):
            name = (elem.get("name") or "").strip()
            if not name:
                continue
            where = f"state/model {quote(name)}"
            states.setdefault(name, _ModelState()).merge(_parse_model_state(ctx, elem, where, 0))
        for ins in state.findall("insertions"):
            inserted.extend(ins.findall("model"))
        for dels in state.findall("deletions"):
            deleted.update(text_of(n) for n in dels.findall("name"))
    return states, inserted, deleted


def _far(mat: np.ndarray) -> bool:
    """True when a pose is non-finite or its position is beyond RUNAWAY_DISTANCE."""
    if not np.all(np.isfinite(mat)):
        return True
    return bool(np.any(np.abs(mat[:3, 3]) > RUNAWAY_DISTANCE))


def _scaled(geom: RawGeom, scale: tuple[float, ...]) -> tuple[float, ...]:
    """Geometry size after a model scale, the way Gazebo's shapes apply it."""
    kx, ky, kz = scale
    if (kx, ky, kz) == (1.0, 1.0, 1.0):
        return geom.size
    s = geom.size
    if geom.kind == "box":
        return (s[0] * kx, s[1] * ky, s[2] * kz)
    if geom.kind == "cylinder":
        return (s[0] * max(kx, ky), s[1] * kz)
    if geom.kind == "sphere":
        return (s[0] * max(kx, ky, kz),)
    if geom.kind == "plane":
        return (s[0], s[1], s[2], s[3] * kx, s[4] * ky)
    if geom.kind == "mesh":
        return (s[0] * kx, s[1] * ky, s[2] * kz)
    return s


def _place_link(raw: RawLink, world: np.ndarray, scale: tuple[float, ...], prefix: str) -> Link:
    default_rgba = next((g.rgba for g in raw.visuals if g.rgba is not None), None)

    def place(geom: RawGeom, fallback: tuple[float, float, float, float] | None) -> Geometry:
        rgba = geom.rgba or fallback or DEFAULT_RGBA
        return Geometry(
            kind=geom.kind,  # type: ignore[arg-type]
            pose=to_transform(world @ geom.pose),
            size=tuple(float(v) for v in _scaled(geom, scale)),
            mesh_path=geom.mesh_path,
            rgba=rgba,
        )

    return Link(
        name=prefix + raw.name,
        pose=to_transform(world),
        collisions=tuple(place(g, default_rgba) for g in raw.collisions),
        visuals=tuple(place(g, None) for g in raw.visuals),
        mass=float(raw.mass),
    )


def _place_model(
    raw: RawModel,
    parent: np.ndarray,
    state: _ModelState | None,
    scale: tuple[float, ...],
    prefix: str,
    label: str,
) -> tuple[list[Link], list[Model]]:
    """World-placed links of ``raw`` (nested models with the same static flag merged in,
    names scoped ``child::link``) and separate models for nested models that differ."""
    full = prefix + raw.name
    world = state.pose if state is not None and state.pose is not None else parent @ raw.pose
    if _far(world):
        logger.info("%s: model %r flew away (pose %s): dropped", label, full, world[:3, 3])
        return [], []
    if state is not None and state.scale is not None:
        scale = tuple(a * b for a, b in zip(scale, state.scale, strict=True))
    links: list[Link] = []
    extra: list[Model] = []
    link_prefix = _scope(full)
    for link in raw.links:
        saved = state.links.get(link.name) if state is not None else None
        lw = saved if saved is not None else world @ link.pose
        if _far(lw):
            logger.info("%s: link %r of %r flew away: dropped", label, link.name, full)
            continue
        links.append(_place_link(link, lw, scale, link_prefix))
    for child in raw.children:
        cstate = state.children.get(child.name) if state is not None else None
        clinks, cextra = _place_model(child, world, cstate, scale, full + "::", label)
        extra.extend(cextra)
        if child.static == raw.static or raw.static:
            links.extend(clinks)
        elif clinks:
            child_full = f"{full}::{child.name}"
            renamed = _rename(clinks, _scope(child_full))
            extra.append(Model(name=child_full, static=child.static, links=tuple(renamed)))
    return links, extra


def _scope(full: str) -> str:
    """Link-name prefix of a (nested) model inside its top-level model ('' at the top)."""
    return full.split("::", 1)[1] + "::" if "::" in full else ""


def _rename(links: list[Link], strip: str) -> list[Link]:
    """Links of a split-off nested model, without the nested model's own name prefix."""
    out = []
    for link in links:
        name = link.name[len(strip) :] if link.name.startswith(strip) else link.name
        out.append(Link(name, link.pose, link.collisions, link.visuals, link.mass))
    return out


def _top_level(ctx: FileCtx, container: ET.Element) -> list[RawModel]:
    raws: list[RawModel] = []
    for i, child in enumerate(container):
        if child.tag == "model":
            raws.append(parse_model(ctx, child, "", 0, i))
        elif child.tag == "include":
            sub = parse_include(ctx, child, "", 0)
            if sub is not None:
                raws.append(sub)
        elif child.tag in ("actor", "population"):
            ctx.session.warn(
                f"{ctx.label}: <{child.tag}> {quote(child.get('name') or '')} is not supported, "
                "skipped",
                key=f"tag:{child.tag}",
            )
    return raws


def _build(path: Path, model_path: Sequence[str] | None) -> World:
    session = Session(normalise_model_path(model_path))
    ctx = FileCtx(path, session, (path.resolve(),))
    root = read_xml(path)
    if root.tag != "sdf":
        raise ctx.error("", f"root element is <{quote(root.tag, 30)[1:-1]}>, not <sdf>")
    worlds = root.findall("world")
    states: dict[str, _ModelState] = {}
    if worlds:
        container = worlds[0]
        if len(worlds) > 1:
            session.warn(f"{ctx.label}: {len(worlds)} <world> elements, only the first is loaded")
        raws = _top_level(ctx, container)
        states, inserted, deleted = _read_states(ctx, container)
        for i, elem in enumerate(inserted):
            raws.append(parse_model(ctx, elem, "state/insertions/", 0, i))
        raws = [r for r in raws if r.name not in deleted]
    elif root.find("model") is not None or root.find("include") is not None:
        raws = _top_level(ctx, root)
    else:
        raise ctx.error("", "no <world> and no <model> element in <sdf>")

    start: Pose2D | None = None
    robot: str | None = None
    models: list[Model] = []
    for raw in raws:
        state = states.get(raw.name)
        if raw.is_robot:
            pose = state.pose if state is not None and state.pose is not None else raw.pose
            if robot is not None:
                session.warn(f"{ctx.label}: more than one robot model; {raw.name!r} ignored")
                continue
            robot = raw.name
            if _far(pose):
                session.warn(f"{ctx.label}: robot model {raw.name!r} flew away; start at origin")
            else:
                start = Pose2D(float(pose[0, 3]), float(pose[1, 3]), yaw_of(pose))
                logger.info("%s: robot model %r removed; start %s", ctx.label, raw.name, start)
            continue
        links, extra = _place_model(raw, np.eye(4), state, (1.0, 1.0, 1.0), "", ctx.label)
        if links:
            models.append(Model(name=raw.name, static=raw.static, links=tuple(links)))
        elif not extra and not _far(
            state.pose if state is not None and state.pose is not None else raw.pose
        ):
            logger.info("%s: model %r has no links: dropped", ctx.label, raw.name)
        models.extend(extra)
    return World(
        name=path.stem,
        source=str(path),
        models=tuple(models),
        start=start,
        robot=robot,
        warnings=tuple(session.warnings),
    )


def load_world(
    name_or_path: str | os.PathLike[str], model_path: Sequence[str] | None = None
) -> World:
    """Load an SDF world file (or standalone model file, or bundled world name) as a World.

    ``model_path``: folders searched for ``model://`` URIs; default GAZEBO_MODEL_PATH
    (os.pathsep-separated) followed by ~/.gazebo/models. Raises WorldError (one line,
    naming the file and the element) for anything that cannot be read.
    """
    path = locate_world(name_or_path)
    try:
        return _build(path, model_path)
    except WorldError:
        raise
    except (RecursionError, MemoryError) as exc:
        msg = f"{path}: world too deeply nested or too large ({type(exc).__name__})"
        raise WorldError(msg) from None
    except Exception as exc:  # a bug must still not print a traceback at the user
        logger.debug("unexpected error loading %s", path, exc_info=True)
        msg = one_line(f"{path}: cannot load world: {type(exc).__name__}: {exc}")
        raise WorldError(msg) from None
