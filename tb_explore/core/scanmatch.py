"""Translation-only scan matching: keeps the map -> odom offset that undoes odometry drift.

The gyro gives the yaw exactly, but every bump and back-off slips the wheels and moves the
odometry's position by millimetres; over a run it drifts by 1-2 cm, and faces drawn after a
drift land a cell off. The matcher keeps, per grid cell, the mean of the raw (unpushed) scan
returns that fell in it and the mean of their surface normals. Each new scan is projected
from the corrected pose; every return on a smooth surface whose cell is well established
gives a point-to-plane residual ``n . (p - m)``. The 2 x 2 least-squares step is taken only
along directions the scan constrains well (a corridor pins one axis, not both) and with a
gain, so a single scan never jerks the pose. Then the scan's returns are added to the
reference from the corrected pose, into cells not yet full (``max_count``): the reference
is what the robot saw first, before most bumps, and later drift cannot creep into it.

Frames: ``map pose = odom pose + offset`` (a pure translation: the map -> odom transform of
REP-105 with zero rotation). All lengths in metres.
"""

from __future__ import annotations

import math

import numpy as np

from tb_explore.config import ScanMatchConfig
from tb_explore.msgs import LaserScan, Pose2D

_FLAT_TOLERANCE = 0.002  # [m] two range differences this close count as one surface


def signed_range_slope(ranges: np.ndarray, span: int) -> tuple[np.ndarray, np.ndarray]:
    """(slope, smooth): dr per beam from the central difference over ``span`` beams each side,
    and whether both sides lie on one smooth surface: their differences agree within half
    the larger one plus 2 mm (a range step, an edge, breaks that; head-on, both are ~0)."""
    r = np.asarray(ranges, dtype=np.float64)
    k = int(span)
    slope = np.zeros(r.shape)
    smooth = np.zeros(r.shape, dtype=bool)
    if k < 1 or r.size <= 2 * k:
        return slope, smooth
    with np.errstate(invalid="ignore"):
        back = r[k:-k] - r[: -2 * k]  # [m] r[i] - r[i-k]
        ahead = r[2 * k :] - r[k:-k]  # [m] r[i+k] - r[i]
        bend = np.abs(ahead - back)
        ok = (
            np.isfinite(back)
            & np.isfinite(ahead)
            & (bend <= 0.5 * np.maximum(np.abs(back), np.abs(ahead)) + _FLAT_TOLERANCE)
        )
        slope[k:-k] = np.where(ok, (back + ahead) / (2.0 * k), 0.0)
    smooth[k:-k] = ok
    return slope, smooth


class ScanMatcher:
    """Keeps ``offset`` (map minus odom position) from scans matched to their own history.

    ``origin``, ``resolution`` and ``shape`` are the occupancy grid's (the reference cells
    are the grid's cells).
    """

    def __init__(
        self,
        cfg: ScanMatchConfig,
        origin: tuple[float, float],
        resolution: float,
        shape: tuple[int, int],
    ) -> None:
        self.cfg = cfg
        self.origin = (float(origin[0]), float(origin[1]))
        self.resolution = float(resolution)
        self.shape = (int(shape[0]), int(shape[1]))
        n = self.shape[0] * self.shape[1]
        # Per cell: sums of the returns' x, y [m], of their unit normals, and their count.
        self._sum = np.zeros((4, n))
        self._count = np.zeros(n)
        self.offset = np.zeros(2)  # [m] map position minus odometry position
        self.matched_scans = 0  # scans that moved the offset

    def correct(self, odom_pose: Pose2D) -> Pose2D:
        """The odometry pose moved into the map frame."""
        return Pose2D(
            odom_pose.x + float(self.offset[0]),
            odom_pose.y + float(self.offset[1]),
            odom_pose.theta,
        )

    def update(self, scan: LaserScan, odom_camera: Pose2D) -> None:
        """Match one scan taken from ``odom_camera`` (the camera's pose by odometry, in the
        world frame), move the offset, then add the scan to the reference."""
        if not self.cfg.enabled:
            return
        points, normals, flat = self._returns(scan, odom_camera)
        if flat.size == 0:
            return
        step, settled = self._step(points, normals, flat)
        if step is not None:
            self.offset += step
            self.matched_scans += 1
            points = points + step
        if not settled:  # still catching up with a drift: keep these returns out
            return
        flat = self._cells(points)
        # a cell's reference is frozen once full: later drift cannot creep into it
        keep = (flat >= 0) & (self._count[np.maximum(flat, 0)] < self.cfg.max_count)
        flat, points, normals = flat[keep], points[keep], normals[keep]
        np.add.at(self._sum[0], flat, points[:, 0])
        np.add.at(self._sum[1], flat, points[:, 1])
        np.add.at(self._sum[2], flat, normals[:, 0])
        np.add.at(self._sum[3], flat, normals[:, 1])
        np.add.at(self._count, flat, 1.0)

    # ------------------------------------------------------------------ parts
    def _returns(
        self, scan: LaserScan, odom_camera: Pose2D
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Map-frame points (N, 2), unit normals towards the sensor (N, 2) and flat cells
        (N,) of the returns usable for matching: on a smooth surface, within range, met at
        no more than ``max_incidence_deg``."""
        cfg = self.cfg
        r = np.asarray(scan.ranges, dtype=np.float64)
        slope_beam, smooth = signed_range_slope(r, cfg.slope_span)
        inc = float(scan.angle_increment)
        with np.errstate(invalid="ignore"):
            use = smooth & (r >= scan.range_min) & (r <= cfg.max_range)
        idx = np.flatnonzero(use)
        empty = np.zeros((0, 2))
        if idx.size == 0 or inc == 0.0:
            return empty, empty, np.zeros(0, np.intp)
        r = r[idx]
        dr = slope_beam[idx] / inc  # [m/rad] dr/dalpha
        keep = np.abs(dr) <= r * math.tan(math.radians(cfg.max_incidence_deg))
        idx, r, dr = idx[keep], r[keep], dr[keep]
        a = odom_camera.theta + float(scan.angle_min) + inc * idx
        u = np.stack([np.cos(a), np.sin(a)], axis=1)
        u_perp = np.stack([-u[:, 1], u[:, 0]], axis=1)
        sensor = np.array([odom_camera.x, odom_camera.y]) + self.offset
        points = sensor + r[:, None] * u
        # The tangent is dr u + r u_perp; the normal towards the sensor is -r u + dr u_perp.
        normals = -r[:, None] * u + dr[:, None] * u_perp
        normals /= np.hypot(normals[:, 0], normals[:, 1])[:, None]
        flat = self._cells(points)
        ok = flat >= 0
        return points[ok], normals[ok], flat[ok]

    def _cells(self, points: np.ndarray) -> np.ndarray:
        """Flat grid cell of each point (-1 outside the grid)."""
        h, w = self.shape
        col = np.floor((points[:, 0] - self.origin[0]) / self.resolution).astype(np.intp)
        row = np.floor((points[:, 1] - self.origin[1]) / self.resolution).astype(np.intp)
        inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
        return np.where(inside, row * w + col, -1)

    def _step(
        self, points: np.ndarray, normals: np.ndarray, flat: np.ndarray
    ) -> tuple[np.ndarray | None, bool]:
        """(step, settled): [m] the offset change this scan asks for (None: too few or too
        weak constraints) and whether its returns may join the reference (nothing to match
        against, or they fit it within ``settle_residual`` RMS after the step)."""
        cfg = self.cfg
        count = self._count[flat]
        est = count >= cfg.min_count
        if not est.any():
            return None, True
        flat, points, normals, count = flat[est], points[est], normals[est], count[est]
        mean = np.stack([self._sum[0, flat], self._sum[1, flat]], axis=1) / count[:, None]
        ref_n = np.stack([self._sum[2, flat], self._sum[3, flat]], axis=1) / count[:, None]
        length = np.hypot(ref_n[:, 0], ref_n[:, 1])
        # one face per cell: the cell's normals agree, and with this return's
        agree = (length >= cfg.min_normal_agreement) & (
            np.einsum("ij,ij->i", ref_n, normals) >= cfg.min_normal_agreement * length
        )
        ref_n = ref_n[agree] / length[agree, None]
        residual = np.einsum("ij,ij->i", ref_n, points[agree] - mean[agree])  # [m]
        fit = np.abs(residual) <= cfg.max_residual
        n, e = ref_n[fit], residual[fit]
        if e.size < cfg.min_returns:
            return None, True
        a = n.T @ n  # sum of n n^T
        b = -(n.T @ e)
        evals, evecs = np.linalg.eigh(a)
        step = np.zeros(2)
        for k in range(2):
            if evals[k] >= cfg.min_returns:
                v = evecs[:, k]
                step += (v @ b) / evals[k] * v
        if not step.any():
            return None, True
        step *= cfg.gain
        size = float(np.hypot(step[0], step[1]))
        if size > cfg.max_step:
            step *= cfg.max_step / size
        after = e + n @ step  # [m] residuals once the step is taken
        settled = float(np.sqrt(np.mean(after * after))) <= cfg.settle_residual
        return step, settled
