"""Depth image pixels -> 3-D points in the world frame, sorted into floor and obstacle.

A ``DepthImage`` holds z-depth along the optical axis. Its pixel ``(u, v)`` (``v`` counted
in the whole image, ``row_offset`` included) looks along the camera-frame direction
``(1, -(u - cx)/fx, -(v - cy)/fy)`` (forward, left, up), so the point it saw is ``z`` times
that direction. The camera's world pose (position, rotation with the camera's forward,
left and up axes as columns) carries the points to the world frame; it must be the pose
the image was rendered from, the base's lean or pitch included, or the floor far ahead
lands above or below zero (1 deg of pitch is 3.5 cm at 2 m).

Points at or below ``floor_margin`` are floor, points above it up to ``max_height`` (the
robot's height) are obstacles; points farther than ``max_range`` from the camera along the
floor, and higher ones, are neither. ``seen_through`` is the clearing test: whether the ray
of the pixel a world point falls in passed that point and ended beyond it. ``scan_explains``
tells the points the scan also sees (a wall's face below the scan plane) from the ones it
passes over (a low obstacle).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from tb_explore.msgs import CameraInfo, DepthImage, LaserScan, Pose2D


@dataclass(frozen=True, eq=False)
class DepthPoints:
    """The points of one depth image in the world frame."""

    origin: np.ndarray  # [m] (3,) the camera's world position: every ray starts here
    points: np.ndarray  # [m] (N, 3) world points of the pixels with a finite depth
    obstacle: np.ndarray  # (N,) bool: above the floor margin, up to max_height, in range
    floor: np.ndarray  # (N,) bool: at or below the floor margin, in range

    def rays(self, which: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(start (3,), ends (M, 3)) [m] of the rays to the points ``which`` selects."""
        return self.origin, self.points[which]


def camera_pose(camera: Pose2D, height: float, pitch: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """World position [m] and rotation (columns forward, left, up) of a camera whose planar
    pose is ``camera``, ``height`` [m] above the floor, pitched down by ``pitch`` [rad] (the
    mount's tilt plus any lean of the base)."""
    cy, sy = math.cos(camera.theta), math.sin(camera.theta)
    cp, sp = math.cos(pitch), math.sin(pitch)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    return np.array([camera.x, camera.y, float(height)]), rz @ ry


@functools.lru_cache(maxsize=8)
def pixel_directions(info: CameraInfo, row_offset: int, rows: int) -> np.ndarray:
    """Camera-frame directions (rows, width, 3) (forward 1, left, up) of the pixels of rows
    ``row_offset .. row_offset + rows - 1``: a pixel of z-depth ``z`` saw ``z`` times its
    direction. Cached per image geometry (read-only)."""
    u = np.arange(info.width, dtype=np.float64)
    v = np.arange(row_offset, row_offset + rows, dtype=np.float64)
    out = np.empty((rows, info.width, 3))
    out[..., 0] = 1.0
    out[..., 1] = -(u[None, :] - info.cx) / info.fx
    out[..., 2] = -(v[:, None] - info.cy) / info.fy
    out.setflags(write=False)
    return out


def project_depth(
    image: DepthImage,
    position: np.ndarray,
    rotation: np.ndarray,
    floor_margin: float,
    max_height: float,
    max_range: float,
) -> DepthPoints:
    """The world points of ``image`` seen from ``position``/``rotation``, sorted into floor
    (height <= ``floor_margin`` [m]) and obstacle (above it, up to ``max_height`` [m]),
    both within ``max_range`` [m] of the camera along the floor."""
    data = np.asarray(image.data, dtype=np.float64)
    rows = data.shape[0]
    dirs = pixel_directions(image.info, image.row_offset, rows)
    valid = np.isfinite(data)
    cam = dirs[valid] * data[valid][:, None]  # [m] camera-frame points
    origin = np.asarray(position, dtype=np.float64)
    pts = cam @ np.asarray(rotation, dtype=np.float64).T + origin
    reach = np.hypot(pts[:, 0] - origin[0], pts[:, 1] - origin[1])
    near = reach <= max_range
    z = pts[:, 2]
    floor = near & (z <= floor_margin)
    obstacle = near & (z > floor_margin) & (z <= max_height)
    return DepthPoints(origin, pts, obstacle, floor)


def seen_through(
    image: DepthImage,
    position: np.ndarray,
    rotation: np.ndarray,
    points: np.ndarray,
    tolerance: float = 0.02,
) -> tuple[np.ndarray, np.ndarray]:
    """(visible, through) per world point (N, 3) [m]: whether the point falls in a pixel
    of ``image`` with a finite depth, and whether that pixel's ray passed it and ended more
    than ``tolerance`` [m] (of z-depth) beyond it, so nothing was there."""
    info = image.info
    data = np.asarray(image.data)
    rows = data.shape[0]
    cam = (np.asarray(points, dtype=np.float64) - np.asarray(position, dtype=np.float64)) @ (
        np.asarray(rotation, dtype=np.float64)
    )
    f = cam[:, 0]
    ahead = f > 1e-6
    safe = np.where(ahead, f, 1.0)
    u = np.rint(info.cx - info.fx * cam[:, 1] / safe).astype(np.int64)
    v = np.rint(info.cy - info.fy * cam[:, 2] / safe).astype(np.int64) - image.row_offset
    inside = ahead & (u >= 0) & (u < info.width) & (v >= 0) & (v < rows)
    measured = np.full(f.shape, np.nan)
    measured[inside] = data[v[inside], u[inside]]
    visible = inside & np.isfinite(measured)
    through = visible & (np.where(visible, measured, 0.0) > f + tolerance)
    return visible, through


def scan_explains(
    points: np.ndarray,
    position: np.ndarray,
    yaw: float,
    scan: LaserScan,
    margin: float,
    spread: int = 2,
) -> np.ndarray:
    """Per world point (N, 2 or 3) [m], whether ``scan`` (taken from the camera at
    ``position``, heading ``yaw`` [rad]) has a return at most ``margin`` [m] beyond the
    point's distance on the floor plane, in one of the beams within ``spread`` of its
    bearing (:func:`scan_return`): something the scan sees stands there or in front (a
    wall whose foot the depth image sees)."""
    pts = np.asarray(points, dtype=np.float64)
    reach = np.hypot(pts[:, 0] - position[0], pts[:, 1] - position[1])
    return scan_return(pts, position, yaw, scan, spread) <= reach + margin


def scan_return(
    points: np.ndarray,
    position: np.ndarray,
    yaw: float,
    scan: LaserScan,
    spread: int = 2,
) -> np.ndarray:
    """Per world point (N, 2 or 3) [m], the nearest return [m] of ``scan`` (taken from the
    camera at ``position``, heading ``yaw`` [rad]) among the beams within ``spread`` of the
    point's bearing; inf where none (NaN and out-of-range beams return nothing)."""
    pts = np.asarray(points, dtype=np.float64)
    ranges = np.asarray(scan.ranges, dtype=np.float64)
    nb = ranges.size
    nearest = np.full(pts.shape[0], np.inf)
    if nb == 0 or pts.shape[0] == 0:
        return nearest
    bearing = np.arctan2(pts[:, 1] - position[1], pts[:, 0] - position[0]) - yaw
    bearing = (bearing + math.pi) % (2.0 * math.pi) - math.pi
    # the beam a pixel at this bearing feeds (depthimage_to_laserscan truncates)
    beam = np.floor((bearing - scan.angle_min) / scan.angle_increment).astype(np.int64)
    usable = (ranges >= scan.range_min) & (ranges <= scan.range_max)  # NaN: False
    ranged = np.where(usable, ranges, np.inf)
    for k in range(-spread, spread + 1):
        b = beam + k
        ok = (b >= 0) & (b < nb)
        np.minimum(nearest, np.where(ok, ranged[np.clip(b, 0, nb - 1)], np.inf), out=nearest)
    return nearest
