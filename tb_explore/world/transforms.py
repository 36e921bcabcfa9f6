"""Rigid-transform helpers for SDF poses: RPY <-> matrix <-> quaternion (numpy only).

SDF poses are ``x y z roll pitch yaw`` with fixed-axis RPY, i.e. R = Rz(yaw) Ry(pitch) Rx(roll).
All matrices here are 4x4 homogeneous transforms; angles are [rad], positions [m].
"""

from __future__ import annotations

import math

import numpy as np

from tb_explore.world.model import Transform


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """3x3 rotation R = Rz(yaw) @ Ry(pitch) @ Rx(roll) (fixed-axis roll, pitch, yaw [rad])."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def quat_matrix(qx: float, qy: float, qz: float, qw: float) -> np.ndarray:
    """3x3 rotation of a quaternion (x, y, z, w); normalised first (must be non-zero)."""
    q = np.array([qx, qy, qz, qw], dtype=float)
    n = float(np.linalg.norm(q))
    if not n > 0.0 or not math.isfinite(n):
        raise ValueError("zero or non-finite quaternion")
    return Transform((0.0, 0.0, 0.0), tuple(q / n)).matrix()[:3, :3]  # type: ignore[arg-type]


def pose_matrix(x: float, y: float, z: float, roll: float, pitch: float, yaw: float) -> np.ndarray:
    """4x4 homogeneous transform of an SDF pose (position [m], fixed-axis RPY [rad])."""
    out = np.eye(4)
    out[:3, :3] = rpy_matrix(roll, pitch, yaw)
    out[:3, 3] = (x, y, z)
    return out


def matrix_quaternion(rot: np.ndarray) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w), w >= 0, of a 3x3 rotation matrix (Shepperd's method)."""
    m = np.asarray(rot, dtype=float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        q = (
            (m[2, 1] - m[1, 2]) / s,
            (m[0, 2] - m[2, 0]) / s,
            (m[1, 0] - m[0, 1]) / s,
            0.25 * s,
        )
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = math.sqrt(max(1.0 + m[0, 0] - m[1, 1] - m[2, 2], 1e-300)) * 2.0
        q = (0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s)
    elif m[1, 1] > m[2, 2]:
        s = math.sqrt(max(1.0 + m[1, 1] - m[0, 0] - m[2, 2], 1e-300)) * 2.0
        q = ((m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s)
    else:
        s = math.sqrt(max(1.0 + m[2, 2] - m[0, 0] - m[1, 1], 1e-300)) * 2.0
        q = ((m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s)
    arr = np.array(q)
    arr /= np.linalg.norm(arr)
    if arr[3] < 0.0:
        arr = -arr
    return (float(arr[0]), float(arr[1]), float(arr[2]), float(arr[3]))


def to_transform(mat: np.ndarray) -> Transform:
    """The model's :class:`Transform` (position [m] + unit quaternion) of a 4x4 matrix."""
    pos = mat[:3, 3]
    return Transform((float(pos[0]), float(pos[1]), float(pos[2])), matrix_quaternion(mat[:3, :3]))


def yaw_of(mat: np.ndarray) -> float:
    """Heading [rad] (CCW from +x) of a 4x4 transform's x axis projected on the floor."""
    return math.atan2(float(mat[1, 0]), float(mat[0, 0]))


def invert(mat: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4x4 transform."""
    out = np.eye(4)
    rot_t = mat[:3, :3].T
    out[:3, :3] = rot_t
    out[:3, 3] = -rot_t @ mat[:3, 3]
    return out
