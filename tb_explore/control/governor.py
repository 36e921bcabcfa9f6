"""The contest's speed zones and one velocity smoother, applied to every command.

The run loop hands every strategy's command to :meth:`SpeedGovernor.limit`, which does two
things, in this order:

1. **Speed zones** (the contest's rules) set the largest speed allowed on each axis this
   tick: ``max_linear`` (0.25 m/s) and ``max_angular`` (pi/6 rad/s) in free space;
   ``slow_linear`` (0.1 m/s) *near* an obstacle; ``contact_linear`` and ``contact_angular``
   while a bumper is pressed or was moments ago (the run loop decides, over
   ``contact_hold``): the obstacle's push then adds to the commanded motion. *Near* means
   that the nearest finite scan return (moved from the camera to the robot centre through
   the static camera offset), or the nearest occupied or unknown cell of the robot's own
   map, is within ``slow_down_distance`` of the robot's edge. The map covers the camera's
   dead zone (nothing closer than 0.45 m to the camera returns a range) and the sides outside
   its 60 deg view; an obstacle never seen there can only lie in unknown cells. A zone's caps
   are hard: entering a slower zone slows the command at once. Behind the base, where it has
   no bumper, a reversal may not close on an occupied cell of the map faster than the gap
   allows in one period (:meth:`SpeedGovernor.reverse_speed`); the turn is kept.
2. **A velocity smoother** (:class:`VelocitySmoother`, per axis as nav2_velocity_smoother):
   per control period each axis may speed up by at most its acceleration limit times the
   period and slow down by at most its deceleration limit, a commanded stop included (a
   stop while turning at the cap would otherwise jerk the base); only a slower zone's cap
   brakes faster. A reversal brakes in the old direction, then starts from rest; outputs
   inside the deadband are sent as zero.

The caps are aimed at ``margin`` (0.99) of each zone's speed so the true base speed stays
inside them despite tracking errors. Both axes are scaled by one factor whenever the
limits allow it, so a command keeps its signs and its curvature (w / v); an output is
faster than the command only while an axis brakes at its deceleration limit, and never
above the zone's caps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tb_explore.config import LimitsConfig, MapperConfig
from tb_explore.core.grid import map_value
from tb_explore.msgs import LaserScan, OccupancyGrid, Pose2D, Twist


@dataclass(frozen=True)
class AxisLimits:
    """Rate limits of one velocity axis (linear [m/s] or angular [rad/s])."""

    accel: float  # [unit/s^2] largest rise of |velocity| per second (inf: none)
    decel: float  # [unit/s^2] largest fall of |velocity| per second the smoother imposes
    deadband: float = 0.0  # [unit/s] outputs with |velocity| below this are sent as zero


class VelocitySmoother:
    """Per-axis velocity, acceleration and deceleration limits on (v, w) commands.

    ``period`` [s] is the time between two :meth:`apply` calls; ``None`` turns the rate
    limits off (velocity caps and deadband only). The smoother remembers the last output
    (open loop, as nav2_velocity_smoother's OPEN_LOOP feedback): the rate limits apply to
    the change from it.
    """

    def __init__(self, linear: AxisLimits, angular: AxisLimits, period: float | None) -> None:
        self.linear = linear
        self.angular = angular
        self.period = period if period is not None and period > 0.0 else None
        self._last = (0.0, 0.0)  # [m/s], [rad/s] last output before the deadband

    @classmethod
    def from_limits(cls, limits: LimitsConfig, period: float | None) -> VelocitySmoother:
        """The smoother configured by ``limits`` (``linear_*`` and ``angular_*`` keys)."""
        return cls(
            AxisLimits(limits.linear_accel, limits.linear_decel, limits.linear_deadband),
            AxisLimits(limits.angular_accel, limits.angular_decel, limits.angular_deadband),
            period,
        )

    @property
    def last(self) -> tuple[float, float]:
        """The last output (v [m/s], w [rad/s]) before the deadband."""
        return self._last

    def reset(self, v: float = 0.0, w: float = 0.0) -> None:
        """Forget the past: the next command is limited from (v, w) (default: rest)."""
        self._last = (float(v), float(w))

    def apply(self, v: float, w: float, max_v: float, max_w: float) -> tuple[float, float]:
        """The command (v [m/s], w [rad/s]) limited to |v| <= max_v, |w| <= max_w and to the
        rate limits from the last output (an axis braking for a slow-down, stop or reversal
        falls by at most its deceleration limit per period, down to the caps).

        A non-finite command is a stop.
        """
        if not (math.isfinite(v) and math.isfinite(w)):
            v, w = 0.0, 0.0
        # velocity caps: one factor on both axes keeps the curvature
        scale = 1.0
        if abs(v) > max_v:
            scale = max_v / abs(v)
        if abs(w) > max_w:
            scale = min(scale, max_w / abs(w))
        target = (v * scale, w * scale)
        out = self._rate_limit(target, (max_v, max_w)) if self.period is not None else target
        self._last = out
        return (
            0.0 if abs(out[0]) < self.linear.deadband else out[0],
            0.0 if abs(out[1]) < self.angular.deadband else out[1],
        )

    def _rate_limit(
        self, target: tuple[float, float], caps: tuple[float, float]
    ) -> tuple[float, float]:
        """``target`` moved towards from the last output within the rate limits.

        Per axis, ``hi`` is the largest magnitude the acceleration limit allows and ``lo`` the
        smallest the deceleration limit allows, never above the axis' cap (a slower zone
        brakes at once). The largest common factor k <= 1 with k |target| <= hi on every
        axis keeps the curvature; an axis that k (or the command) would slow below its
        ``lo`` keeps ``lo`` instead. An axis asked to stop or reverse first slows down in
        its old direction; once at rest it starts the new one from zero.
        """
        dt = self.period
        assert dt is not None
        k = 1.0
        signs: list[float] = []
        floors: list[float] = []
        axes = (self.linear, self.angular)
        for c, u, cap, lim in zip(target, self._last, caps, axes, strict=True):
            mag = abs(c)
            lo = min(max(abs(u) - lim.decel * dt, 0.0), cap)
            if c * u > 0.0:  # same direction: speeding up or slowing down from |u|
                hi = abs(u) + lim.accel * dt
                signs.append(math.copysign(1.0, c))
            elif lo > 0.0:  # a stop or reversal still braking in the old direction
                signs.append(math.copysign(1.0, u))
                floors.append(lo)
                continue
            else:  # from rest, or at rest after braking
                hi, lo = lim.accel * dt, 0.0
                signs.append(math.copysign(1.0, c) if c != 0.0 else 0.0)
            floors.append(lo)
            if mag > hi:
                k = min(k, hi / mag)
        return tuple(  # type: ignore[return-value]
            sign * max(k * abs(c) if c * sign > 0.0 else 0.0, floor)
            for c, sign, floor in zip(target, signs, floors, strict=True)
        )


class SpeedGovernor:
    """Caps velocity commands to the contest's speed zones through one velocity smoother;
    remembers the zone and the clearance of the last call for logging."""

    def __init__(
        self,
        limits: LimitsConfig,
        margin: float = 0.99,
        control_period: float | None = None,
        occupied_threshold: float = MapperConfig.occupied_threshold,
    ) -> None:
        self.limits = limits
        # map cells at or above this value are obstacles (the mapper's own threshold, 0..1)
        self.occupied_value = map_value(occupied_threshold)
        self.margin = float(margin)  # share of each zone's speed actually commanded
        self.control_period = control_period  # [s] between two limit() calls (None: unknown)
        self.smoother = VelocitySmoother.from_limits(limits, control_period)
        self.zone = "free"  # last call: "free", "near" or "contact"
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
        or unknown cell.

        Only a window of cells around the robot, of half-size robot_radius +
        slow_down_distance, is inspected; inf if no such cell is in it.
        """
        reach = self.limits.robot_radius + self.limits.slow_down_distance  # [m]
        cells = _cells_around(grid, pose, reach, self.occupied_value, unknown_blocks=True)
        if cells is None:
            return math.inf
        _, _, near = cells
        return float(near.min()) - self.limits.robot_radius

    def reverse_speed(self, grid: OccupancyGrid | None, pose: Pose2D) -> float:
        """The fastest reversing speed [m/s] (>= 0; inf when nothing limits it) that keeps
        the robot's edge, over one control period, from reaching an obstacle its map shows
        behind it.

        The base has no bumper behind: a reversal into an obstacle there is never felt,
        and the wheels would push the base along it. An occupied cell's centre lies inside
        the obstacle, so the obstacle's face lies at most half a cell inside the cell's
        square; the gap to the face is taken as the edge's distance to the square plus
        half a cell. Reversing at speed s closes on a cell whose centre lies behind the
        robot (bearing beyond +/-90 deg) at s x cos(angle between the cell and straight
        back), so that rate times the period must stay within the gap; an edge past it
        allows no reversal towards the cell. Cells beside the base are not closed on, and
        turning never moves a round base towards anything.
        """
        if self.control_period is None:
            return math.inf
        lim = self.limits
        # [m] cells farther from the centre than this limit nothing
        reach = lim.robot_radius + lim.max_linear * self.control_period
        cells = _cells_around(grid, pose, reach, self.occupied_value, unknown_blocks=False)
        if grid is None or cells is None:
            return math.inf
        dx, dy, near = cells
        half_cell = 0.5 * grid.info.resolution  # [m]
        heading = pose.theta - grid.info.origin.theta
        dist = np.maximum(np.hypot(dx, dy), 1e-9)
        closing = -(dx * math.cos(heading) + dy * math.sin(heading)) / dist  # cos to straight back
        behind = closing > 0.0
        if not behind.any():
            return math.inf
        gap = np.maximum(near[behind] - lim.robot_radius + half_cell, 0.0)  # [m] to the face
        return float((gap / (closing[behind] * self.control_period)).min())

    # ------------------------------------------------------------------ zones
    def zone_caps(self, zone: str) -> tuple[float, float]:
        """The speeds (v [m/s], w [rad/s]) commanded at most in ``zone`` (margin included)."""
        lim = self.limits
        v, w = lim.max_linear, lim.max_angular
        if zone in ("near", "contact"):
            v = lim.slow_linear
        if zone == "contact":
            v, w = min(v, lim.contact_linear), min(w, lim.contact_angular)
        elif zone not in ("free", "near"):
            raise ValueError(f"unknown speed zone '{zone}'")
        return self.margin * v, self.margin * w

    def limit(
        self,
        cmd: Twist,
        scan: LaserScan | None,
        grid: OccupancyGrid | None,
        pose: Pose2D,
        camera_offset: Pose2D,
        in_contact: bool = False,
    ) -> Twist:
        """The command capped to this tick's speed zone and smoothed (never above the
        zone's caps; faster than ``cmd`` only while braking at the deceleration limits).

        ``pose`` is the robot pose in the grid's frame (odometry); ``camera_offset`` the
        static base -> camera transform; ``in_contact``: a bumper is pressed or was moments
        ago.
        """
        self.clearance = min(
            self.scan_clearance(scan, camera_offset), self.grid_clearance(grid, pose)
        )
        self.near_obstacle = self.clearance <= self.limits.slow_down_distance
        self.zone = "contact" if in_contact else "near" if self.near_obstacle else "free"
        max_v, max_w = self.zone_caps(self.zone)
        v_cmd = float(cmd.v)
        if v_cmd < 0.0:  # a reversal held back by the map keeps its turn
            v_cmd = max(v_cmd, -self.reverse_speed(grid, pose))
        v, w = self.smoother.apply(v_cmd, float(cmd.w), max_v, max_w)
        return Twist.from_vw(v, w)


def _cells_around(
    grid: OccupancyGrid | None,
    pose: Pose2D,
    reach: float,
    occupied_value: int,
    unknown_blocks: bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The occupied (value >= ``occupied_value``; and, with ``unknown_blocks``, unknown)
    cells of ``grid`` within a window of half-size ``reach`` [m] around ``pose`` (in the
    grid's frame): their centres' offsets (dx, dy) [m] from the robot along the grid's axes
    and the distance [m] from the robot centre to the nearest point of each cell's square;
    None when there is none."""
    if grid is None:
        return None
    info = grid.info
    res = info.resolution
    # Robot position in the grid frame (the origin may be rotated).
    c, s = math.cos(info.origin.theta), math.sin(info.origin.theta)
    dx, dy = pose.x - info.origin.x, pose.y - info.origin.y
    gx, gy = c * dx + s * dy, -s * dx + c * dy  # [m] from cell (0, 0)'s corner
    c0 = max(0, int(math.floor((gx - reach) / res)))
    c1 = min(info.width, int(math.floor((gx + reach) / res)) + 1)
    r0 = max(0, int(math.floor((gy - reach) / res)))
    r1 = min(info.height, int(math.floor((gy + reach) / res)) + 1)
    if c0 >= c1 or r0 >= r1:
        return None
    window = np.asarray(grid.data[r0:r1, c0:c1])
    blocked = window >= occupied_value
    if unknown_blocks:
        blocked |= window < 0
    rows, cols = np.nonzero(blocked)
    if len(rows) == 0:
        return None
    cx = (c0 + cols + 0.5) * res - gx
    cy = (r0 + rows + 0.5) * res - gy
    # Nearest point of each cell square to the robot centre.
    ex = np.maximum(np.abs(cx) - 0.5 * res, 0.0)
    ey = np.maximum(np.abs(cy) - 0.5 * res, 0.0)
    return cx, cy, np.sqrt(ex * ex + ey * ey)
