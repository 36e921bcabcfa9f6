"""Recovery behaviours: back off (then turn), stuck detection and the watchdog.

- A bumper hit backs the robot off ``backoff_distance`` (as far as the costmap leaves room
  behind: the bumpers cannot feel there); with no room it turns away from the hit instead.
- A recovery (stuck, watchdog, or asked for) backs off a little farther, then turns
  ``recovery_turn`` to a random side.
- The progress meter tells when a goal stopped being approached.
- The stuck detector fires when the robot was commanded to move but neither moved nor
  turned for ``stuck_timeout``; the watchdog when neither the pose nor the map changed for
  ``watchdog_timeout``, whatever the robot was doing.

Poses are in the map frame (x, y [m], yaw [rad], REP-103); times are simulated [s].
"""

from __future__ import annotations

import math

import numpy as np

from tb_explore.config import GoalConfig, LimitsConfig, RecoveryConfig
from tb_explore.control.nav.costmap import Costmap
from tb_explore.control.nav.follower import turn_rate
from tb_explore.core.geometry import angle_diff, wrap_angle
from tb_explore.msgs import Pose2D


def free_behind(costmap: Costmap, pose: Pose2D, distance: float, robot_radius: float) -> float:
    """How far [m] (up to ``distance``) the robot can reverse along its heading without its
    footprint meeting an obstacle cell of the costmap. Cells under the base now are ignored
    (a map error: odometry drift, an over-wide mark, not an obstacle)."""
    if not costmap.ready:
        return distance
    res = costmap.resolution
    rad = robot_radius + 0.5 * res + 0.01  # [m] to cell centres: half a cell and 1 cm
    cx, cy = costmap.obstacle_centers(pose, int(math.ceil((rad + distance) / res)) + 1)
    if cx.size == 0:
        return distance
    ox, oy = cx - pose.x, cy - pose.y
    ct, st = math.cos(pose.theta), math.sin(pose.theta)
    fx, ly = ox * ct + oy * st, -ox * st + oy * ct  # base frame
    # only cells behind come closer when reversing
    behind = (fx < -0.02) & (np.hypot(fx, ly) >= robot_radius)
    fx, ly = fx[behind], ly[behind]
    step = 0.5 * res
    s = 0.0
    while s < distance:
        nxt = min(s + step, distance)
        if (np.hypot(fx + nxt, ly) < rad).any():
            return s
        s = nxt
    return distance


class BackOff:
    """A back-off, then an optional turn in place: the recovery manoeuvre.

    ``phase`` is ``""`` (inactive), ``"backoff"`` (after a bump), ``"recover"`` (after
    stuck / watchdog / a request) or ``"turn"`` (the turn after either).
    """

    def __init__(self, params: RecoveryConfig, limits: LimitsConfig) -> None:
        self.params = params  # nav.recovery
        self.limits = limits  # the robot's radius, the yaw-rate cap
        self.phase = ""
        self._start: tuple[float, float, float] = (0.0, 0.0, 0.0)  # stamp [s], x, y [m]
        self._distance = 0.0  # [m] to reverse
        self._turn = 0.0  # [rad] signed turn after the back-off
        self._target = 0.0  # [rad] absolute heading of the turn

    @property
    def active(self) -> bool:
        """True while a back-off or its turn is under way."""
        return self.phase != ""

    def after_bump(
        self, costmap: Costmap, stamp: float, pose: Pose2D, bumper: int, rng: np.random.Generator
    ) -> None:
        """Back off after a bumper hit; with no room behind (less than half the distance),
        turn ``bump_turn`` away from the hit instead (a random side for the centre one)."""
        p, lim = self.params, self.limits
        self.phase = "backoff"
        self._start = (stamp, pose.x, pose.y)
        self._distance = free_behind(costmap, pose, p.backoff_distance, lim.robot_radius)
        self._turn = 0.0
        if self._distance < 0.5 * p.backoff_distance:
            side = {0: -1.0, 2: 1.0}.get(int(bumper), 0.0)
            if side == 0.0:
                side = 1.0 if rng.random() < 0.5 else -1.0
            self._turn = side * p.bump_turn

    def recover(
        self, costmap: Costmap, stamp: float, pose: Pose2D, rng: np.random.Generator
    ) -> None:
        """Back off (``backoff_distance`` + 5 cm, as room allows), then turn
        ``recovery_turn`` to a random side."""
        p, lim = self.params, self.limits
        self.phase = "recover"
        self._start = (stamp, pose.x, pose.y)
        self._distance = free_behind(
            costmap, pose, p.backoff_distance + p.recovery_extra, lim.robot_radius
        )
        sign = 1.0 if rng.random() < 0.5 else -1.0
        self._turn = sign * p.recovery_turn

    def cancel(self) -> None:
        """Stop the manoeuvre."""
        self.phase = ""

    def command(self, stamp: float, pose: Pose2D) -> tuple[float, float] | None:
        """This tick's (v [m/s], w [rad/s]), or None once the manoeuvre is complete (the
        back-off covered its distance or timed out, and the turn reached its heading)."""
        p, lim = self.params, self.limits
        if self.phase in ("backoff", "recover"):
            t0, x0, y0 = self._start
            moved = math.hypot(pose.x - x0, pose.y - y0)
            if moved < self._distance - 1e-3 and stamp - t0 < p.backoff_timeout:
                return -p.backoff_speed, 0.0
            if self._turn == 0.0:
                self.phase = ""
                return None
            self._target = wrap_angle(pose.theta + self._turn)
            self.phase = "turn"
        if self.phase == "turn":
            err = angle_diff(self._target, pose.theta)
            if abs(err) < self.params.turn_tolerance:
                self.phase = ""
                return None
            return 0.0, turn_rate(err, lim.max_angular)
        return None


class StuckDetector:
    """Fires when motion is commanded but the robot neither moves ``stuck_distance`` nor
    turns ``stuck_rotation`` for ``stuck_timeout``."""

    def __init__(self, params: RecoveryConfig) -> None:
        self.params = params  # nav.recovery
        self._anchor: tuple[float, float, float, float] | None = None  # stamp, x, y, yaw

    def reset(self) -> None:
        """Start measuring afresh at the next check."""
        self._anchor = None

    def check(
        self, stamp: float, pose: Pose2D, moving: bool, last_cmd: tuple[float, float]
    ) -> bool:
        """True if stuck. ``moving``: whether the robot is on a task that moves it (else the
        detector resets); ``last_cmd``: the previous tick's (v [m/s], w [rad/s])."""
        p = self.params
        if not moving:
            self._anchor = None
            return False
        a = self._anchor
        if a is None:
            self._anchor = (stamp, pose.x, pose.y, pose.theta)
            return False
        moved = math.hypot(pose.x - a[1], pose.y - a[2]) >= p.stuck_distance
        turned = abs(angle_diff(pose.theta, a[3])) >= p.stuck_rotation
        commanding = (
            abs(last_cmd[0]) > p.commanding_linear or abs(last_cmd[1]) > p.commanding_angular
        )
        if moved or turned or not commanding:
            self._anchor = (stamp, pose.x, pose.y, pose.theta)
            return False
        return stamp - a[0] >= p.stuck_timeout


class Watchdog:
    """Fires when the robot moved less than ``watchdog_distance`` and the map gained at most
    ``progress_cells`` (``nav.goal``: the map growth that counts as progress anywhere) known
    cells for ``watchdog_timeout``."""

    def __init__(self, params: RecoveryConfig, goal: GoalConfig) -> None:
        self.params = params  # nav.recovery
        self.new_cells = goal.progress_cells
        self._watch: tuple[float, float, float, int] | None = None  # stamp, x, y, known

    def reset(self, stamp: float | None = None, pose: Pose2D | None = None, known: int = 0) -> None:
        """Start measuring afresh: now (given a stamp and pose) or at the next check."""
        if stamp is None or pose is None:
            self._watch = None
        else:
            self._watch = (stamp, pose.x, pose.y, known)

    def check(self, stamp: float, pose: Pose2D, known: int) -> bool:
        """True if there was no progress for the timeout (the measure restarts then);
        ``known``: the map's known cells now."""
        p = self.params
        w = self._watch
        if (
            w is None
            or math.hypot(pose.x - w[1], pose.y - w[2]) >= p.watchdog_distance
            or known > w[3] + self.new_cells
        ):
            self._watch = (stamp, pose.x, pose.y, known)
            return False
        if stamp - w[0] >= p.watchdog_timeout:
            self._watch = (stamp, pose.x, pose.y, known)
            return True
        return False


class ProgressMeter:
    """Whether a goal is still being approached (``config.nav.goal``): progress is a plan
    ``progress_distance`` shorter than the plan at the last progress (``best_remaining``), or
    ``progress_cells`` newly known map cells; it stalls after ``no_progress_timeout`` [s]
    without any. The mark moves only when progress counts, so gains smaller than
    ``progress_distance`` between two replans add up (a robot held to 0.1 m/s near a wall
    gains about that much per 1 s replan)."""

    def __init__(self, goal: GoalConfig) -> None:
        self.timeout = float(goal.no_progress_timeout)  # [s]
        self.distance = goal.progress_distance  # [m]
        self.cells = goal.progress_cells
        self.since: float | None = None  # [s] when progress was last made (None: not started)
        self.best_remaining = math.inf  # [m] the plan's length at the last progress
        self.known = 0  # known map cells at the last progress

    def reset(self) -> None:
        """Forget everything: the next ``start`` begins a new measure."""
        self.since, self.best_remaining, self.known = None, math.inf, 0

    def start(self, stamp: float, known: int) -> None:
        """Begin measuring at ``stamp`` [s] (no-op once started)."""
        if self.since is None:
            self.since, self.known = stamp, known

    def update(self, stamp: float, remaining: float, known: int) -> None:
        """A new plan of ``remaining`` [m] at ``stamp`` [s], with ``known`` map cells."""
        if remaining < self.best_remaining - self.distance:
            self.since, self.known, self.best_remaining = stamp, known, remaining
        elif known > self.known + self.cells:
            self.since, self.known = stamp, known

    def stalled(self, stamp: float) -> bool:
        """True once ``timeout`` passed since the last progress."""
        return self.since is not None and stamp - self.since > self.timeout
