"""Planar geometry helpers: angle wrapping and 2D rigid transforms.

Conventions (REP-103): x forward, y left, angles [rad] counter-clockwise positive.
A ``Pose2D`` (x, y, theta) maps points from its own frame into the parent frame:
``p_parent = R(theta) @ p_local + (x, y)``.
"""

from __future__ import annotations

import math

import numpy as np

from tb_explore.msgs import Pose2D

TWO_PI = 2.0 * math.pi


def wrap_angle(a: float) -> float:
    """Wrap an angle [rad] into (-pi, pi]."""
    w = math.fmod(a + math.pi, TWO_PI)
    if w <= 0.0:
        w += TWO_PI
    # w in (0, 2pi]; map back so that -pi becomes +pi
    return w - math.pi


def wrap_angle_lower(a: float) -> float:
    """Wrap an angle [rad] into [-pi, pi): like :func:`wrap_angle`, but +pi becomes -pi."""
    return (a + math.pi) % TWO_PI - math.pi


def wrap_angles(a: np.ndarray) -> np.ndarray:
    """Vectorised :func:`wrap_angle`: angles [rad] into (-pi, pi]."""
    arr = np.asarray(a, dtype=float)
    w = np.mod(arr + math.pi, TWO_PI)
    w = np.where(w <= 0.0, w + TWO_PI, w)
    return w - math.pi


def angle_diff(a: float, b: float) -> float:
    """The signed smallest rotation [rad] from b to a, i.e. wrap(a - b) in (-pi, pi]."""
    return wrap_angle(a - b)


def pose2d_compose(a: Pose2D, b: Pose2D) -> Pose2D:
    """The pose ``a * b``: b expressed in a's frame, returned in a's parent frame."""
    c, s = math.cos(a.theta), math.sin(a.theta)
    return Pose2D(
        a.x + c * b.x - s * b.y,
        a.y + s * b.x + c * b.y,
        wrap_angle(a.theta + b.theta),
    )


def pose2d_inverse(p: Pose2D) -> Pose2D:
    """The inverse transform: ``pose2d_compose(p, pose2d_inverse(p))`` is the identity."""
    c, s = math.cos(p.theta), math.sin(p.theta)
    return Pose2D(-c * p.x - s * p.y, s * p.x - c * p.y, wrap_angle(-p.theta))


def pose2d_between(a: Pose2D, b: Pose2D) -> Pose2D:
    """The pose of b in a's frame (``a^-1 * b``)."""
    return pose2d_compose(pose2d_inverse(a), b)


def to_world(pose: Pose2D, x: float, y: float) -> tuple[float, float]:
    """A point (x, y) [m] in ``pose``'s frame expressed in the parent (world) frame."""
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    return pose.x + c * x - s * y, pose.y + s * x + c * y


def to_local(pose: Pose2D, x: float, y: float) -> tuple[float, float]:
    """A world point (x, y) [m] expressed in ``pose``'s frame."""
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    dx, dy = x - pose.x, y - pose.y
    return c * dx + s * dy, -s * dx + c * dy


def to_world_array(pose: Pose2D, xy: np.ndarray) -> np.ndarray:
    """Vectorised :func:`to_world` for points ``xy`` of shape (N, 2) [m]."""
    pts = np.asarray(xy, dtype=float).reshape(-1, 2)
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    out = np.empty_like(pts)
    out[:, 0] = pose.x + c * pts[:, 0] - s * pts[:, 1]
    out[:, 1] = pose.y + s * pts[:, 0] + c * pts[:, 1]
    return out


def distance(ax: float, ay: float, bx: float, by: float) -> float:
    """Euclidean distance [m] between two points."""
    return math.hypot(bx - ax, by - ay)
