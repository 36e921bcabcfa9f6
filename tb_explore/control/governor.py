"""The contest's speed caps, applied to every command after the strategy.

- ``|v| <= max_linear`` (0.25 m/s), ``|v| <= slow_linear`` (0.1 m/s) near an obstacle;
- ``|w| <= max_angular`` (pi/6 rad/s); ``near_arc_angular`` (0.42 rad/s) for arcs (moving
  while turning) near an obstacle, turns in place keep the full rate.

*Near* means either the nearest finite scan return, moved from the camera to the robot
centre through the static camera offset, is within ``robot_radius + slow_down_distance``
of the centre (i.e. within ``slow_down_distance`` of the robot's edge), or an occupied
cell of the robot's own map (value >= 65) is, or (``unknown_slows``) an unknown one. The
map covers the camera's dead zone (nothing closer than 0.45 m to the camera returns a
range) and the sides outside the 60 deg field of view; an obstacle never seen there can
only be in unknown cells (driving beside a box whose near face it never saw, the robot had
gone 0.19 m/s 0.24 m from it).

With a ``control_period``, speed-ups of the linear command are ramped at
``limits.linear_accel`` (a reversal first stops for one tick), as a velocity smoother would:
a sudden step makes the wheels slip and the odometry drift. Slowing down is immediate, but
a slow-down by more than ``limits.hard_brake`` keeps the yaw rate at the last command's for
that tick (a hard stop into a full-rate turn overshot the yaw cap).

The caps are aimed at ``margin * cap`` (0.99; ``limits.angular_margin``, 0.92, for the yaw
rate, which overshoots a sudden command change) so the true base speed stays inside the caps
despite tracking errors. A command is scaled down by one factor on both axes, so its
signs and its curvature (w / v) are kept and no speed is ever increased.
"""

from __future__ import annotations

import math

import numpy as np

from tb_explore.config import LimitsConfig
from tb_explore.msgs import LaserScan, OccupancyGrid, Pose2D, Twist

OCCUPIED = 65  # occupancy value at or above which a cell is an obstacle
ARC_SPEED = 0.01  # [m/s] a command moving faster than this while turning is an arc


class SpeedGovernor:
    """Caps velocity commands to the contest limits; remembers why for logging."""

    def __init__(
        self,
        limits: LimitsConfig,
        margin: float = 0.99,
        keep_curvature: bool = True,
        control_period: float | None = None,
    ) -> None:
        self.limits = limits
        self.margin = float(margin)  # share of each cap actually commanded
        self.keep_curvature = keep_curvature
        # [m/s] largest speed-up of the linear command per call (inf: no ramp)
        step = limits.linear_accel * control_period if control_period else 0.0
        self._max_speed_up = step if step > 0.0 else math.inf
        self._last_v = 0.0  # [m/s] linear speed of the last command handed out
        self._last_w = 0.0  # [rad/s] yaw rate of the last command handed out
        self.near_obstacle = False  # last call: an obstacle within slow_down_distance
        self.clearance = math.inf  # [m] last call: nearest obstacle to the robot's edge

    # ------------------------------------------------------------- obstacles
    def scan_clearance(self, scan: LaserScan | None, camera_offset: Pose2D) -> float:
        """Distance [m] from the robot's edge to the nearest finite scan return (inf if none)."""
        if scan is None or len(scan.ranges) == 0:
            return math.inf
        r = np.asarray(scan.ranges, dtype=np.float64)
        ok = np.isfinite(r)
        if not ok.any():
            return math.inf
        r = r[ok]
        a = scan.angles[ok] + camera_offset.theta
        # Camera frame -> base frame (x forward, y left).
        x = camera_offset.x + r * np.cos(a)
        y = camera_offset.y + r * np.sin(a)
        return float(np.sqrt(x * x + y * y).min()) - self.limits.robot_radius

    def grid_clearance(self, grid: OccupancyGrid | None, pose: Pose2D) -> float:
        """Distance [m] from the robot's edge to the nearest point of the nearest occupied
        (or, with ``unknown_slows``, unknown) cell.

        Only a window of cells around the robot, of half-size robot_radius +
        slow_down_distance, is inspected; inf if no such cell is in it.
        """
        if grid is None:
            return math.inf
        info = grid.info
        res = info.resolution
        reach = self.limits.robot_radius + self.limits.slow_down_distance  # [m]
        # Robot position in the grid frame (the origin may be rotated).
        c, s = math.cos(info.origin.theta), math.sin(info.origin.theta)
        dx, dy = pose.x - info.origin.x, pose.y - info.origin.y
        gx, gy = c * dx + s * dy, -s * dx + c * dy  # [m] from cell (0, 0)'s corner
        c0 = max(0, int(math.floor((gx - reach) / res)))
        c1 = min(info.width, int(math.floor((gx + reach) / res)) + 1)
        r0 = max(0, int(math.floor((gy - reach) / res)))
        r1 = min(info.height, int(math.floor((gy + reach) / res)) + 1)
        if c0 >= c1 or r0 >= r1:
            return math.inf
        window = np.asarray(grid.data[r0:r1, c0:c1])
        blocking = window >= OCCUPIED
        if self.limits.unknown_slows:
            blocking |= window < 0
        rows, cols = np.nonzero(blocking)
        if len(rows) == 0:
            return math.inf
        # Nearest point of each occupied cell square to the robot centre.
        ex = np.maximum(np.abs((c0 + cols + 0.5) * res - gx) - 0.5 * res, 0.0)
        ey = np.maximum(np.abs((r0 + rows + 0.5) * res - gy) - 0.5 * res, 0.0)
        return float(np.sqrt(ex * ex + ey * ey).min()) - self.limits.robot_radius

    # ------------------------------------------------------------------ caps
    def limit(
        self,
        cmd: Twist,
        scan: LaserScan | None,
        grid: OccupancyGrid | None,
        pose: Pose2D,
        camera_offset: Pose2D,
        in_contact: bool = False,
    ) -> Twist:
        """The command scaled into the caps (never faster than ``cmd`` on either axis).

        ``pose`` is the robot pose in the grid's frame (odometry); ``camera_offset`` the
        static base -> camera transform. ``in_contact`` (a bumper is pressed or was moments
        ago) caps the speeds at ``contact_linear`` and ``contact_angular``: backing or turning
        out of a contact, the obstacle's push adds to the commanded motion (measured: about
        +10% on a turn in place against a wall), and the robot is as near an obstacle as it
        gets.
        """
        lim = self.limits
        self.clearance = min(
            self.scan_clearance(scan, camera_offset), self.grid_clearance(grid, pose)
        )
        self.near_obstacle = self.clearance <= lim.slow_down_distance
        v_cap = self.margin * (lim.slow_linear if self.near_obstacle else lim.max_linear)
        w_cap = min(self.margin, lim.angular_margin) * lim.max_angular
        if in_contact:
            v_cap = min(v_cap, self.margin * lim.contact_linear)
            w_cap = min(w_cap, self.margin * lim.contact_angular)
        if self.near_obstacle and abs(float(cmd.v)) > ARC_SPEED:
            # an arc near an obstacle: a corner the sensors miss (low, or in the dead zone)
            # hit while turning at full rate kicks the base's yaw rate past the cap
            w_cap = min(w_cap, self.margin * lim.near_arc_angular)
        v, w = float(cmd.v), float(cmd.w)
        if not (math.isfinite(v) and math.isfinite(w)):
            return Twist.from_vw(0.0, 0.0)
        sv = v_cap / abs(v) if abs(v) > v_cap else 1.0
        if abs(self._last_v) - abs(v * sv) > lim.hard_brake:
            # braking hard: the turn waits a tick (the base pitches and the wheels slip)
            w_cap = min(w_cap, abs(self._last_w))
        sw = w_cap / abs(w) if abs(w) > w_cap else 1.0
        sr = self._ramp_share(v * sv)
        if self.keep_curvature:
            k = min(sv * sr, sw)
            out = Twist.from_vw(v * k, w * k)
        else:
            out = Twist.from_vw(v * sv * sr, w * sw)
        self._last_v = float(out.v)
        self._last_w = float(out.w)
        return out

    def _ramp_share(self, v: float) -> float:
        """Share [0..1] of the capped linear command ``v`` [m/s] allowed by the speed-up
        ramp from the last command: 1 when slowing down, 0 on a reversal (stop first)."""
        last = self._last_v
        if v == 0.0 or math.isinf(self._max_speed_up):
            return 1.0
        if v * last < 0.0:
            return 0.0
        allowed = abs(last) + self._max_speed_up
        return 1.0 if abs(v) <= allowed else allowed / abs(v)
