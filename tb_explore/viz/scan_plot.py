"""A picture of one depth image and the laser scan made from it.

Left: the depth image with the scan rows marked. Right: the scan's beam endpoints in the
world plane over the ground-truth footprint of the obstacles, with the robot at its pose.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from tb_explore.msgs import DepthImage, LaserScan, Pose2D

if TYPE_CHECKING:
    from tb_explore.world.truth import GroundTruth


def camera_in_world(robot: Pose2D, camera: Pose2D) -> tuple[float, float, float]:
    """World (x, y [m], heading [rad]) of the camera of a robot at ``robot``."""
    c, s = math.cos(robot.theta), math.sin(robot.theta)
    return (
        robot.x + c * camera.x - s * camera.y,
        robot.y + s * camera.x + c * camera.y,
        robot.theta + camera.theta,
    )


def scan_points(scan: LaserScan, robot: Pose2D, camera: Pose2D) -> np.ndarray:
    """World (x, y) [m] of every finite beam endpoint, (N, 2)."""
    finite = np.isfinite(scan.ranges)
    r = scan.ranges[finite].astype(np.float64)
    a = scan.angles[finite]
    cx, cy, cth = camera_in_world(robot, camera)
    return np.column_stack((cx + r * np.cos(a + cth), cy + r * np.sin(a + cth)))


def scan_figure(
    depth: DepthImage,
    scan: LaserScan,
    robot: Pose2D,
    camera: Pose2D,
    first_row: int,
    last_row: int,
    truth: GroundTruth | None = None,
    robot_radius: float = 0.178,
    title: str = "",
) -> Figure:
    """Build the depth + scan figure (nothing is written)."""
    fig = Figure(figsize=(12, 5.2), layout="constrained")
    ax_d, ax_s = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.2, 1]})
    img = np.full((depth.info.height, depth.info.width), np.nan, dtype=np.float32)
    img[depth.row_offset : depth.row_offset + depth.data.shape[0]] = depth.data
    shown = ax_d.imshow(img, cmap="viridis", interpolation="nearest")
    fig.colorbar(shown, ax=ax_d, label="z-depth [m] (blank: NaN)", shrink=0.8)
    for row in (first_row, last_row):
        ax_d.axhline(row, color="red", lw=0.8)
    ax_d.set_title(f"depth image, scan rows {first_row}..{last_row} in red")
    ax_d.set_xlabel("column u [px]")
    ax_d.set_ylabel("row v [px]")

    if truth is not None:
        for mask, cmap in ((truth.occupied, "Greys"), (truth.low_mask, "Oranges")):
            ax_s.imshow(
                np.where(mask, 1.0, np.nan),
                origin="lower",
                extent=truth.extent,
                cmap=cmap,
                vmin=0.0,
                vmax=1.5,
                interpolation="nearest",
            )
    pts = scan_points(scan, robot, camera)
    ax_s.plot(pts[:, 0], pts[:, 1], ".", ms=2.5, color="tab:red", label="scan endpoints")
    ax_s.add_patch(Circle((robot.x, robot.y), robot_radius, fill=False, color="tab:blue"))
    c, s = math.cos(robot.theta), math.sin(robot.theta)
    ax_s.plot([robot.x, robot.x + robot_radius * c], [robot.y, robot.y + robot_radius * s], "b-")
    # the field of view edges, 1 m long
    ox, oy, oth = camera_in_world(robot, camera)
    for a in (scan.angle_min, scan.angle_max):
        ax_s.plot([ox, ox + math.cos(oth + a)], [oy, oy + math.sin(oth + a)], ":", color="tab:blue")
    finite = int(np.isfinite(scan.ranges).sum())
    ax_s.set_title(f"scan in the world: {finite}/{len(scan.ranges)} finite beams")
    ax_s.set_aspect("equal")
    ax_s.set_xlabel("x [m]")
    ax_s.set_ylabel("y [m]")
    ax_s.legend(loc="upper right", fontsize=8)
    if title:
        fig.suptitle(title)
    return fig


def save_scan_figure(fig: Figure, path: str | Path) -> Path:
    """Write a figure to ``path`` (PNG by suffix); return the path."""
    out = Path(path)
    fig.savefig(out, dpi=110)
    return out
