"""Turns in place the navigator offers as tasks: a spin by an angle, facing a point, and
reaching a heading. Each gives this tick's yaw rate [rad/s], or None once done.

Angles are in the map frame (REP-103): yaw [rad] counter-clockwise from +x.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from tb_explore.control.nav.follower import turn_rate
from tb_explore.core.geometry import angle_diff
from tb_explore.msgs import Pose2D


@dataclass
class Spin:
    """Turn at ``rate`` [rad/s] until ``angle`` [rad] (>= 0) has been turned; None: endless."""

    angle: float | None
    rate: float  # [rad/s] signed: counter-clockwise when positive
    last_yaw: float | None = None  # [rad] the heading the count goes on from
    spun: float = 0.0  # [rad] turned so far (always >= 0)

    def rate_at(self, yaw: float) -> float | None:
        """The yaw rate [rad/s] at heading ``yaw`` [rad], or None once the angle is turned."""
        last = yaw if self.last_yaw is None else self.last_yaw
        self.spun += abs(angle_diff(yaw, last))
        self.last_yaw = yaw
        if self.angle is not None and self.spun >= self.angle:
            return None
        return self.rate


@dataclass(frozen=True)
class Face:
    """Turn towards world point ``point`` [m] until within ``tolerance`` [rad] of it or
    ``timeout`` [s] after ``since`` [s]."""

    point: tuple[float, float]  # [m]
    tolerance: float  # [rad]
    timeout: float  # [s]
    since: float  # [s] simulated stamp the turn began

    def rate_at(self, pose: Pose2D, now: float, max_rate: float) -> float | None:
        """The yaw rate [rad/s] at ``pose`` and stamp ``now`` [s], or None once done."""
        fx, fy = self.point
        err = angle_diff(math.atan2(fy - pose.y, fx - pose.x), pose.theta)
        if abs(err) <= self.tolerance or now - self.since > self.timeout:
            return None
        return turn_rate(err, max_rate)


def heading_rate(yaw: float, pose: Pose2D, tolerance: float, max_rate: float) -> float | None:
    """The yaw rate [rad/s] turning ``pose`` to heading ``yaw`` [rad]; None once within
    ``tolerance`` [rad]."""
    err = angle_diff(yaw, pose.theta)
    if abs(err) <= tolerance:
        return None
    return turn_rate(err, max_rate)
