"""Closed-loop displacements on odometry: the seed's ``travel`` / ``setHeading``.

Call once per control tick with the latest odometry; each call returns the command for
this tick and whether the motion is complete. As in the seed, a new motion starts when the
arguments differ from the previous call's (or after :meth:`Motion.reset`); repeating the
same arguments keeps monitoring the current motion.

Improvements over the seed (movement.cpp):

- progress is *signed*: only motion in the commanded direction counts (the seed counted
  any displacement, e.g. being pushed backwards, as progress);
- the last tick of each axis is slowed to ``remaining / dt`` so an axis is not overshot
  by up to one tick at full speed (``exact_stop``); speeds never exceed the request;
- an axis with a zero amount or zero speed is stopped at once (the seed's rotation with
  ``rot_speed == 0`` never finished), and a null motion is done immediately.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

from tb_explore.core.geometry import wrap_angle
from tb_explore.msgs import STOP, Odometry, Twist

log = logging.getLogger(__name__)


@dataclass
class _Axis:
    """One axis of a motion: remaining amount (magnitude) and signed speed."""

    remaining: float  # [m] or [rad], magnitude still to go
    speed: float  # [m/s] or [rad/s], signed; 0 once the axis stopped

    @property
    def active(self) -> bool:
        return self.speed != 0.0


class Motion:
    """The seed's motion library as an object (one motion in progress at a time).

    ``dt`` [s] is the control period (the time a command is applied for); ``tolerance``
    holds the distance [m] and rotation [rad] below which an axis counts as reached.
    """

    def __init__(
        self,
        dt: float = 0.1,
        exact_stop: bool = True,
        dist_tolerance: float = 1e-3,
        rot_tolerance: float = 2e-3,
    ) -> None:
        self.dt = float(dt)  # [s]
        self.exact_stop = exact_stop
        self.dist_tolerance = float(dist_tolerance)  # [m]
        self.rot_tolerance = float(rot_tolerance)  # [rad]
        self._key: tuple | None = None
        self._lin = _Axis(0.0, 0.0)
        self._rot = _Axis(0.0, 0.0)
        self._prev: tuple[float, float, float] | None = None  # x [m], y [m], yaw [rad]
        self._heading_key: tuple[float, float] | None = None

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget the current motion: the next call starts a new one, even with equal args."""
        self._key = None
        self._heading_key = None
        self._lin = _Axis(0.0, 0.0)
        self._rot = _Axis(0.0, 0.0)
        self._prev = None

    @property
    def remaining_distance(self) -> float:
        """Distance [m] still to travel in the current motion (0 once reached)."""
        return self._lin.remaining if self._lin.active else 0.0

    @property
    def remaining_rotation(self) -> float:
        """Rotation [rad] still to turn in the current motion (0 once reached)."""
        return self._rot.remaining if self._rot.active else 0.0

    @property
    def done(self) -> bool:
        """True when no axis of the current motion is still moving."""
        return not (self._lin.active or self._rot.active)

    # --------------------------------------------------------------- commands
    def travel(
        self, dist: float, lin_speed: float, rot: float, rot_speed: float, odom: Odometry
    ) -> tuple[Twist, bool]:
        """Move ``|dist|`` [m] at ``lin_speed`` [m/s] (sign = direction) and/or rotate
        ``|rot|`` [rad] at ``rot_speed`` [rad/s] (sign = direction, CCW positive).

        Returns this tick's command and True once both axes have reached their amounts.
        """
        key = ("travel", float(dist), float(lin_speed), float(rot), float(rot_speed))
        if key != self._key:
            self._heading_key = None
            self._start(key, dist, lin_speed, rot, rot_speed, odom)
        return self._monitor(odom)

    def set_heading(self, heading: float, speed: float, odom: Odometry) -> tuple[Twist, bool]:
        """Turn the shortest way to the absolute heading [rad] at ``|speed|`` [rad/s].

        The turn is planned when the arguments change (or after ``reset``) and then
        monitored like any ``travel`` rotation.
        """
        hkey = (float(heading), float(speed))
        if hkey != self._heading_key or self._key is None or self._key[0] != "heading":
            yaw = odom.pose2d.theta
            change = wrap_angle(heading - yaw)  # (-pi, pi], shortest way
            rot_speed = math.copysign(abs(speed), change)
            log.debug(
                "aligning to heading %.1f deg from %.1f deg: turn %.1f deg",
                math.degrees(heading),
                math.degrees(yaw),
                math.degrees(change),
            )
            self._start(("heading", *hkey), 0.0, 0.0, abs(change), rot_speed, odom)
            self._heading_key = hkey
        return self._monitor(odom)

    # --------------------------------------------------------------- internals
    def _start(
        self,
        key: tuple,
        dist: float,
        lin_speed: float,
        rot: float,
        rot_speed: float,
        odom: Odometry,
    ) -> None:
        self._key = key
        d, r = abs(float(dist)), abs(float(rot))
        self._lin = _Axis(d, float(lin_speed) if d > self.dist_tolerance else 0.0)
        self._rot = _Axis(r, float(rot_speed) if r > self.rot_tolerance else 0.0)
        p = odom.pose2d
        self._prev = (p.x, p.y, p.theta)
        log.debug(
            "new motion: %.3f m at %.3f m/s, %.1f deg at %.1f deg/s",
            d,
            lin_speed,
            math.degrees(r),
            math.degrees(rot_speed),
        )

    def _monitor(self, odom: Odometry) -> tuple[Twist, bool]:
        p = odom.pose2d
        assert self._prev is not None
        px, py, pyaw = self._prev
        self._prev = (p.x, p.y, p.theta)
        lin, rot = self._lin, self._rot
        if lin.active:
            # Signed progress: displacement projected on the mean heading of the tick.
            mid = pyaw + 0.5 * wrap_angle(p.theta - pyaw)
            along = (p.x - px) * math.cos(mid) + (p.y - py) * math.sin(mid)
            lin.remaining -= along if lin.speed > 0 else -along
            if lin.remaining <= self.dist_tolerance:
                lin.speed = 0.0
        if rot.active:
            turned = wrap_angle(p.theta - pyaw)
            rot.remaining -= turned if rot.speed > 0 else -turned
            if rot.remaining <= self.rot_tolerance:
                rot.speed = 0.0
        if self.done:
            return STOP, True
        return Twist.from_vw(self._cmd(lin), self._cmd(rot)), False

    def _cmd(self, axis: _Axis) -> float:
        """The axis speed for this tick, slowed so the remainder is covered, not overshot."""
        if not axis.active:
            return 0.0
        mag = abs(axis.speed)
        if self.exact_stop and self.dt > 0:
            mag = min(mag, axis.remaining / self.dt)
        return math.copysign(mag, axis.speed)
