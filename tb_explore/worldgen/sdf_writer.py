"""Writing SDF 1.6 worlds made of static primitives (what the generator and tests need)."""

from __future__ import annotations

from dataclasses import dataclass
from xml.sax.saxutils import quoteattr

from tb_explore.msgs import Pose2D


@dataclass(frozen=True)
class BoxSpec:
    """An upright static box: centre (x, y) [m], yaw [rad], size (sx, sy, sz) [m]."""

    name: str
    x: float
    y: float
    yaw: float
    sx: float
    sy: float
    sz: float
    rgba: tuple[float, float, float, float] = (0.6, 0.6, 0.6, 1.0)


@dataclass(frozen=True)
class CylinderSpec:
    """An upright static cylinder: centre (x, y) [m], radius and height [m]."""

    name: str
    x: float
    y: float
    radius: float
    height: float
    rgba: tuple[float, float, float, float] = (0.3, 0.5, 0.8, 1.0)


Shape = BoxSpec | CylinderSpec


def _material(rgba: tuple[float, float, float, float]) -> str:
    c = " ".join(f"{v:g}" for v in rgba)
    return f"<material><ambient>{c}</ambient><diffuse>{c}</diffuse></material>"


def _geometry(shape: Shape) -> str:
    if isinstance(shape, BoxSpec):
        return f"<box><size>{shape.sx:.4f} {shape.sy:.4f} {shape.sz:.4f}</size></box>"
    return (
        f"<cylinder><radius>{shape.radius:.4f}</radius>"
        f"<length>{shape.height:.4f}</length></cylinder>"
    )


def model_xml(shape: Shape) -> str:
    """One static model with matching collision and visual."""
    if isinstance(shape, BoxSpec):
        pose = f"{shape.x:.4f} {shape.y:.4f} {shape.sz / 2:.4f} 0 0 {shape.yaw:.5f}"
    else:
        pose = f"{shape.x:.4f} {shape.y:.4f} {shape.height / 2:.4f} 0 0 0"
    geom = _geometry(shape)
    visual = f"<visual name='visual'><geometry>{geom}</geometry>{_material(shape.rgba)}</visual>"
    return (
        f"    <model name={quoteattr(shape.name)}>\n"
        f"      <static>1</static>\n"
        f"      <pose>{pose}</pose>\n"
        f"      <link name='link'>\n"
        f"        <collision name='collision'><geometry>{geom}</geometry></collision>\n"
        f"        {visual}\n"
        f"      </link>\n"
        f"    </model>\n"
    )


GROUND = (
    "    <model name='ground_plane'>\n"
    "      <static>1</static>\n"
    "      <link name='link'>\n"
    "        <collision name='collision'><geometry><plane><normal>0 0 1</normal>"
    "<size>100 100</size></plane></geometry></collision>\n"
    "      </link>\n"
    "    </model>\n"
)


def start_xml(start: Pose2D) -> str:
    """A geometry-free ``mobile_base`` model: the loader takes its pose as the start pose."""
    return (
        "    <model name='mobile_base'>\n"
        f"      <pose>{start.x:.4f} {start.y:.4f} 0 0 0 {start.theta:.5f}</pose>\n"
        "      <link name='base_footprint'/>\n"
        "    </model>\n"
    )


def world_xml(name: str, shapes: list[Shape], start: Pose2D | None, comment: str = "") -> str:
    """A whole SDF world file."""
    body = "".join(model_xml(s) for s in shapes)
    head = f"<!-- {comment} -->\n" if comment else ""
    robot = start_xml(start) if start is not None else ""
    return (
        "<?xml version='1.0'?>\n"
        f"{head}"
        "<sdf version='1.6'>\n"
        f"  <world name={quoteattr(name)}>\n"
        f"{GROUND}{body}{robot}"
        "  </world>\n"
        "</sdf>\n"
    )
