"""Frontier exploration (explore_lite's idea, with the fixes its users ask for).

Sees only the observation: scan, bumper events, odometry pose (world = odom frame at
start) and the robot's own OccupancyGrid. Every ``replan_period`` of simulated time it

1. crops the grid to the known area, remembers obstacles (a cell once occupied stays an
   obstacle until its log-odds drops below ``-obstacle_memory``: the camera's dead zone
   hides what is close and low obstacles only exist as bumper marks);
2. builds a costmap: lethal closer than the robot radius to an obstacle, expensive in the
   ``inflation_margin`` beyond, a small penalty over ``wall_falloff``, unknown cells
   allowed at ``unknown_cost``;
3. finds the reachable frontiers (``core.frontier``) and scores each
   ``distance_weight * path [m] - gain_weight * min(size [m], max_gain)
   + turn_weight * |initial turn| [rad]``, plus ``interior_penalty`` for a frontier that
   only leads inside obstacles (unknown space hugging known obstacles, seen through a gap
   in an outline: nothing the camera can ever see), planning A* to the best few;
4. keeps the current goal unless a new one beats it clearly (below ``commit_ratio`` of
   its recomputed cost and by ``switch_margin``) or it vanished (no flip-flop);
5. blacklists goals that are unreachable, make no progress for ``no_progress_timeout``
   (progress = getting closer or seeing new cells), collect ``max_bumps_per_goal`` hits,
   or keep coming back after arrival; an entry is lifted when the map around it changes.

Between replans it follows the path with pure pursuit (turning in place when the heading
error exceeds ``turn_in_place_deg``), re-checks the next ``path_check_distance`` of path
against the latest map every tick, backs off ``backoff_distance`` after a bumper PRESSED
event (the run loop marks the hit in the map) and replans, never drives forward while a
bumper stays pressed (it turns away from the contact instead: pushing makes the wheels
slip and odometry drift), and recovers from being stuck
(back off, turn, blacklist). On arrival it turns to face the frontier, since the camera
sees only 60 deg, and spins a full turn at the start and wherever much is unknown around
it. It declares ``done`` only after a full confirmation spin without any reachable
frontier; frontiers that are all blacklisted are retried instead, so exploration never
ends while a reachable frontier remains (except ones A* found no path to: a search over the
whole grid failing is an answer, and they wait for the map to change). Deterministic given
the rng; all timers run on ``obs.stamp``.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np

from tb_explore.config import FrontierConfig, LimitsConfig
from tb_explore.control.base import Observation
from tb_explore.core.frontier import Frontier, frontier_search
from tb_explore.core.geometry import angle_diff, wrap_angle
from tb_explore.core.grid import bump_patch, bump_point
from tb_explore.core.planning import (
    AStarGrid,
    costmap,
    distance_transform,
    load_compiled_kernels,
    path_length,
    smooth_path,
)
from tb_explore.msgs import Bumper, BumperEvent, BumperState, OccupancyGrid, Pose2D, Twist

log = logging.getLogger(__name__)

OCCUPIED = 65  # grid value at or above which a cell is occupied (map_saver's rule)
FREE = 19.6  # grid value below which a known cell is free (free_thresh 0.196)
ESCAPE_COST = 40.0  # cost of lethal cells around the robot, so it can plan its way out
# Bumper sector centres [rad] from the heading, where a hit without a contact point lies.


@dataclass
class _Maps:
    """One replan's cropped view of the grid (local indices = full - (r0, c0))."""

    r0: int
    c0: int
    free: np.ndarray
    unknown: np.ndarray
    obstacles: np.ndarray
    cost: np.ndarray
    passable: np.ndarray
    robot: tuple[int, int]  # robot cell, local
    planner: AStarGrid | None = None  # the costmap prepared for A* (made when first needed)


@dataclass
class _Goal:
    """The committed goal."""

    target: tuple[float, float]  # [m] world point the robot drives to
    centroid: tuple[float, float]  # [m] frontier centroid (faced on arrival)
    cost: float  # last computed goal cost
    path: np.ndarray  # (N, 2) [m] world points, dense
    since: float  # [s] when progress was last made
    best_remaining: float  # [m] shortest remaining path length seen
    known_at_progress: int  # known cells when progress was last made
    bumps: int = 0
    index: int = 0  # progress along path


@dataclass
class _Blacklisted:
    x: float  # [m]
    y: float  # [m]
    stamp: float  # [s]
    signature: tuple[int, int, int] = field(default=(0, 0, 0))
    exhausted: bool = False  # reached and looked at repeatedly: only a map change revives it


@dataclass(eq=False)
class _Candidate:
    frontier: Frontier
    target: tuple[int, int]  # local cell
    cost: float
    path: list[tuple[int, int]] | None = None
    interior: bool = False  # leads only into obstacle-bounded space (see _interior)


def _grow4(m: np.ndarray) -> np.ndarray:
    """A bool mask grown by one cell in the 4 directions."""
    out = m.copy()
    out[1:] |= m[:-1]
    out[:-1] |= m[1:]
    out[:, 1:] |= m[:, :-1]
    out[:, :-1] |= m[:, 1:]
    return out


class FrontierExplorer:
    """Frontier exploration strategy (see the module docstring)."""

    name = "frontier"

    def __init__(self, cfg: FrontierConfig, limits: LimitsConfig, rng: np.random.Generator):
        self.cfg = cfg
        self.limits = limits
        self.rng = rng
        load_compiled_kernels()
        self._state = "start"
        self._confirm_seen: tuple[float, float] | None = None  # [m] frontier centroid
        self._done = False
        self.done_time: float | None = None
        self._goal: _Goal | None = None
        self._blacklist: list[_Blacklisted] = []
        self._arrivals: list[tuple[float, float]] = []  # [m] frontier centroids reached
        self._next_plan = -math.inf  # [s]
        self._memory: np.ndarray | None = None  # remembered obstacles (full grid)
        self._bump_marks: np.ndarray | None = None  # virtual obstacles where bumpers hit
        self._face_since = 0.0  # [s] when the current facing turn began
        self._watch: tuple[float, float, float, int] | None = None  # stamp, x, y, known cells
        self._grid: OccupancyGrid | None = None
        self._res = 0.05
        self._origin = (0.0, 0.0)
        # manoeuvres
        self._spin_kind = ""  # "initial", "confirm" or "look"
        self._spin_turned = 0.0  # [rad]
        self._spin_last_yaw = 0.0
        self._last_spin: tuple[float, float, float] | None = None  # stamp, x, y
        self._backoff_start: tuple[float, float, float] | None = None  # stamp, x, y
        self._backoff_dist = 0.0
        self._after_backoff_turn = 0.0  # [rad] turn after the back-off (recovery)
        self._turn_target: float | None = None  # [rad] absolute heading to reach
        self._face_point: tuple[float, float] | None = None
        # stuck detection
        self._anchor: tuple[float, float, float, float] | None = None  # stamp, x, y, yaw
        self._last_cmd = (0.0, 0.0)
        self._held: dict[int, float] = {}  # bumpers pressed now -> [s] when pressed
        self._now = 0.0  # [s] this tick's stamp
        self.last_frontiers: list[Frontier] = []  # for inspection / visualisation

    # ----------------------------------------------------------------- protocol
    @property
    def state(self) -> str:
        """What the strategy is doing: start, spin, navigate, face, backoff, recover, done."""
        return self._state

    @property
    def done(self) -> bool:
        """True once no reachable frontier is left (after a confirmation spin)."""
        return self._done

    def step(self, obs: Observation) -> Twist:
        """This tick's velocity command."""
        if self._done:
            return Twist()
        self._now = obs.stamp
        pose = obs.odom.pose2d
        if obs.grid is not None:
            self._set_grid(obs.grid)
        pressed = [e for e in obs.bumper_events if e.state == BumperState.PRESSED]
        for event in obs.bumper_events:
            if event.state == BumperState.PRESSED:
                self._held.setdefault(int(event.bumper), obs.stamp)
            else:
                self._held.pop(int(event.bumper), None)
        self._clear_marks_under(pose)
        for event in pressed:
            self._mark_bump(pose, event)
        if pressed and self._state not in ("backoff", "recover"):
            self._on_bump(obs.stamp, pose, pressed[-1])
        elif self._is_stuck(obs.stamp, pose):
            self._start_recovery(obs.stamp, pose, "stuck")
        elif self._no_progress_anywhere(obs.stamp, pose):
            self._start_recovery(obs.stamp, pose, "watchdog: no motion, no new map")
        v, w = self._dispatch(obs, pose)
        v = float(np.clip(v, -self.limits.max_linear, self.limits.max_linear))
        w = float(np.clip(w, -self.limits.max_angular, self.limits.max_angular))
        self._last_cmd = (v, w)
        return Twist.from_vw(v, w)

    # ----------------------------------------------------------------- state machine
    def _dispatch(self, obs: Observation, pose: Pose2D) -> tuple[float, float]:
        st = self._state
        if st == "start":
            self._start_spin("initial", pose)
            st = self._state
        if st == "spin":
            return self._do_spin(obs, pose)
        if st in ("backoff", "recover"):
            return self._do_backoff(obs, pose)
        if st == "turn":
            return self._do_turn(obs, pose)
        if st == "face":
            return self._do_face(obs, pose)
        if st == "navigate":
            return self._do_navigate(obs, pose)
        # "plan" (or anything else): choose a goal now
        return self._replan_and_go(obs, pose)

    def _replan_and_go(self, obs: Observation, pose: Pose2D) -> tuple[float, float]:
        return self._handle(self._replan(obs, pose, force=True), obs, pose)
        self._confirm_seen = None

    def _handle(self, status: str, obs: Observation, pose: Pose2D) -> tuple[float, float]:
        """Act on a replan's outcome.

        ok: follow the new path; none (no frontier reachable): confirmation spin, which
        ends in done if still none; blocked (no passable cell at the robot) or
        unplannable (frontiers but no A* path): recovery; nomap: look around.
        """
        if status == "ok":
            self._state = "navigate"
            return self._follow(pose)
        if status in ("blocked", "unplannable"):
            self._start_recovery(obs.stamp, pose, status)
            return 0.0, 0.0
        if status == "nomap":
            self._start_spin("look", pose)
        else:
            self._start_spin("confirm", pose)
        return 0.0, self.limits.max_angular

    # spins ------------------------------------------------------------------
    def _start_spin(self, kind: str, pose: Pose2D) -> None:
        self._state = "spin"
        self._spin_kind = kind
        self._spin_turned = 0.0
        self._spin_last_yaw = pose.theta
        log.debug("spin (%s) at (%.2f, %.2f)", kind, pose.x, pose.y)

    def _do_spin(self, obs: Observation, pose: Pose2D) -> tuple[float, float]:
        self._spin_turned += abs(angle_diff(pose.theta, self._spin_last_yaw))
        self._spin_last_yaw = pose.theta
        complete = self._spin_turned >= 2.0 * math.pi - 0.05
        if self._spin_kind == "confirm":
            return self._confirm_step(obs, pose, complete)
        if complete:
            self._last_spin = (obs.stamp, pose.x, pose.y)
            return self._replan_and_go(obs, pose)
        return 0.0, self.limits.max_angular

    def _confirm_step(self, obs: Observation, pose: Pose2D, complete: bool) -> tuple[float, float]:
        """One tick of the confirmation spin (no frontier was left): replan every period;
        leave for a frontier found in two replans in a row (a single sighting is usually a
        few wall cells flickering between free and occupied as the scans graze them), be
        done when a whole turn found none."""
        if obs.stamp < self._next_plan:
            return 0.0, self.limits.max_angular
        status = self._replan(obs, pose, force=True)
        seen = self._goal.centroid if status == "ok" and self._goal is not None else None
        previous, self._confirm_seen = self._confirm_seen, seen
        repeated = (
            seen is not None
            and previous is not None
            and math.hypot(seen[0] - previous[0], seen[1] - previous[1])
            <= self.cfg.blacklist_radius
        )
        if status == "ok" and repeated:
            return self._handle(status, obs, pose)
        if complete and status == "none":
            self._last_spin = (obs.stamp, pose.x, pose.y)
            self._finish(obs.stamp)
            return 0.0, 0.0
        if complete and status not in ("ok", "nomap"):  # blocked, unplannable: recover
            return self._handle(status, obs, pose)
        # turning on: the spin is not complete, there is no map yet, or a frontier was seen
        # once (the next replan, one period later, decides)
        return 0.0, self.limits.max_angular

    def _finish(self, stamp: float) -> None:
        self._done = True
        self._state = "done"
        self.done_time = float(stamp)
        self._goal = None
        log.info("exploration done at t=%.1f s", stamp)

    # bumps, back-off and recovery --------------------------------------------
    def _on_bump(self, stamp: float, pose: Pose2D, event: BumperEvent | None = None) -> None:
        if self._goal is not None:
            self._goal.bumps += 1
            if self._goal.bumps >= self.cfg.max_bumps_per_goal:
                self._blacklist_goal(stamp, "too many bumps")
        self._state = "backoff"
        self._backoff_start = (stamp, pose.x, pose.y)
        self._backoff_dist = self._free_behind(pose, self.cfg.backoff_distance)
        self._after_backoff_turn = 0.0
        if self._backoff_dist < 0.5 * self.cfg.backoff_distance and event is not None:
            # No room to reverse (the bumpers cannot feel behind): turn away from the hit.
            side = {0: -1.0, 2: 1.0}.get(int(event.bumper), 0.0)
            if side == 0.0:
                side = 1.0 if self.rng.random() < 0.5 else -1.0
            self._after_backoff_turn = side * math.radians(self.cfg.bump_turn_deg)
        self._anchor = None
        log.debug("bump at (%.2f, %.2f): backing off %.2f m", pose.x, pose.y, self._backoff_dist)

    def _mark_bump(self, pose: Pose2D, event: BumperEvent) -> None:
        """Remember a bumper hit as a short virtual wall along the robot's edge.

        The mapper marks only the contact's surroundings; obstacles found by bumpers (low
        ones, or ones in the camera's dead zone) are usually wider, and every repeated hit
        costs odometry. These marks live only in the planner's memory, never in the map.
        """
        if self._grid is None or self._bump_marks is None:
            return
        point = bump_point(event.contact, event.bumper, self.limits.robot_radius)
        pts = bump_patch(
            pose, point, self.cfg.bump_mark_halfwidth, self.cfg.bump_mark_depth, self._res
        )
        h, w = self._bump_marks.shape
        for x, y in pts:
            r, c = self._cell(float(x), float(y))
            if 0 <= r < h and 0 <= c < w:
                self._bump_marks[r, c] = True

    def _clear_marks_under(self, pose: Pose2D) -> None:
        """Forget bump marks under the base: where the robot stands there is no obstacle
        (a mark there is an over-wide patch or an old one shifted by odometry)."""
        if self._grid is None or self._bump_marks is None:
            return
        res = self._res
        rad = self.limits.robot_radius - res  # [m] cell centres well inside the footprint
        k = int(math.ceil(rad / res)) + 1
        r, c = self._cell(pose.x, pose.y)
        h, w = self._bump_marks.shape
        r0, r1, c0, c1 = max(r - k, 0), min(r + k + 1, h), max(c - k, 0), min(c + k + 1, w)
        if r0 >= r1 or c0 >= c1:
            return
        win = self._bump_marks[r0:r1, c0:c1]
        if not win.any():
            return
        rr, cc = np.mgrid[r0:r1, c0:c1]
        x = self._origin[0] + (cc + 0.5) * res - pose.x
        y = self._origin[1] + (rr + 0.5) * res - pose.y
        win[x * x + y * y < rad * rad] = False

    def _free_behind(self, pose: Pose2D, distance: float) -> float:
        """How far [m] (up to ``distance``) the robot can reverse without its footprint
        meeting a remembered obstacle."""
        if self._grid is None or self._memory is None:
            return distance
        rad = self.limits.robot_radius + 0.5 * self._res + 0.01  # cell centres: half a cell
        cx, cy = self._obstacle_centres(pose, int(math.ceil((rad + distance) / self._res)) + 1)
        if cx.size == 0:
            return distance
        ox, oy = cx - pose.x, cy - pose.y
        ct, st = math.cos(pose.theta), math.sin(pose.theta)
        fx, ly = ox * ct + oy * st, -ox * st + oy * ct  # base frame
        # only cells behind come closer when reversing; a cell under the base now is a map
        # error (odometry drift, an over-wide mark), not an obstacle
        behind = (fx < -0.02) & (np.hypot(fx, ly) >= self.limits.robot_radius)
        fx, ly = fx[behind], ly[behind]
        step = 0.5 * self._res
        s = 0.0
        while s < distance:
            nxt = min(s + step, distance)
            if (np.hypot(fx + nxt, ly) < rad).any():
                return s
            s = nxt
        return distance

    def _start_recovery(self, stamp: float, pose: Pose2D, why: str) -> None:
        log.debug("recovery (%s) at (%.2f, %.2f)", why, pose.x, pose.y)
        if self._goal is not None:
            self._blacklist_goal(stamp, why)
        self._state = "recover"
        self._backoff_start = (stamp, pose.x, pose.y)
        self._backoff_dist = self._free_behind(pose, self.cfg.backoff_distance + 0.05)
        self._watch = None
        sign = 1.0 if self.rng.random() < 0.5 else -1.0
        self._after_backoff_turn = sign * math.radians(self.cfg.recovery_turn_deg)
        self._anchor = None

    def _do_backoff(self, obs: Observation, pose: Pose2D) -> tuple[float, float]:
        assert self._backoff_start is not None
        t0, x0, y0 = self._backoff_start
        moved = math.hypot(pose.x - x0, pose.y - y0)
        if moved >= self._backoff_dist - 1e-3 or obs.stamp - t0 >= self.cfg.backoff_timeout:
            self._anchor = None
            self._next_plan = -math.inf
            if self._after_backoff_turn != 0.0:
                self._turn_target = wrap_angle(pose.theta + self._after_backoff_turn)
                self._state = "turn"
                return self._do_turn(obs, pose)
            return self._replan_and_go(obs, pose)
        return -self.cfg.backoff_speed, 0.0

    def _do_turn(self, obs: Observation, pose: Pose2D) -> tuple[float, float]:
        assert self._turn_target is not None
        err = angle_diff(self._turn_target, pose.theta)
        if abs(err) < math.radians(5.0):
            self._turn_target = None
            return self._replan_and_go(obs, pose)
        return 0.0, self._turn_rate(err)

    def _turn_rate(self, err: float) -> float:
        return float(np.clip(2.0 * err, -self.limits.max_angular, self.limits.max_angular))

    def _no_progress_anywhere(self, stamp: float, pose: Pose2D) -> bool:
        """Watchdog: neither the robot moved ``watchdog_distance`` nor the map gained
        cells for ``watchdog_timeout`` (whatever the state machine believes it is doing)."""
        if self._grid is None or self._state in ("backoff", "recover", "done"):
            return False
        w = self._watch
        known = int((np.asarray(self._grid.data) >= 0).sum())
        if (
            w is None
            or math.hypot(pose.x - w[1], pose.y - w[2]) >= self.cfg.watchdog_distance
            or known > w[3] + 20
        ):
            self._watch = (stamp, pose.x, pose.y, known)
            return False
        if stamp - w[0] >= self.cfg.watchdog_timeout:
            self._watch = (stamp, pose.x, pose.y, known)
            return True
        return False

    def _is_stuck(self, stamp: float, pose: Pose2D) -> bool:
        if self._state not in ("navigate", "face", "turn", "spin"):
            self._anchor = None
            return False
        a = self._anchor
        if a is None:
            self._anchor = (stamp, pose.x, pose.y, pose.theta)
            return False
        moved = math.hypot(pose.x - a[1], pose.y - a[2]) >= self.cfg.stuck_distance
        turned = abs(angle_diff(pose.theta, a[3])) >= self.cfg.stuck_rotation
        commanding = abs(self._last_cmd[0]) > 0.02 or abs(self._last_cmd[1]) > 0.05
        if moved or turned or not commanding:
            self._anchor = (stamp, pose.x, pose.y, pose.theta)
            return False
        return stamp - a[0] >= self.cfg.stuck_timeout

    # navigation -----------------------------------------------------------------
    def _do_navigate(self, obs: Observation, pose: Pose2D) -> tuple[float, float]:
        goal = self._goal
        if goal is None:
            return self._replan_and_go(obs, pose)
        if obs.stamp >= self._next_plan or self._path_blocked(goal):
            status = self._replan(obs, pose, force=False)
            if status != "ok":
                return self._handle(status, obs, pose)
            goal = self._goal
            assert goal is not None
        if obs.stamp - goal.since > self.cfg.no_progress_timeout:
            self._blacklist_goal(obs.stamp, "no progress")
            return self._replan_and_go(obs, pose)
        if math.hypot(goal.target[0] - pose.x, goal.target[1] - pose.y) <= self.cfg.goal_tolerance:
            return self._arrive(obs, pose)
        return self._follow(pose)

    def _arrive(self, obs: Observation, pose: Pose2D) -> tuple[float, float]:
        goal = self._goal
        assert goal is not None
        self._arrivals.append(goal.centroid)
        near = [
            a
            for a in self._arrivals
            if math.hypot(a[0] - goal.centroid[0], a[1] - goal.centroid[1])
            <= self.cfg.blacklist_radius
        ]
        if len(near) >= self.cfg.max_arrivals_per_goal:
            # Visited and looked at repeatedly: nothing more to see from where the robot
            # can go. Exhausted until the map around it changes.
            self._blacklist_goal(obs.stamp, "reached repeatedly, frontier stays", exhausted=True)
            self._arrivals = [a for a in self._arrivals if a not in near]
        self._face_point = goal.centroid
        if math.hypot(goal.centroid[0] - pose.x, goal.centroid[1] - pose.y) < 0.15:
            # The frontier is around the robot, not ahead: no direction to face.
            self._face_point = None
        self._goal = None
        self._state = "face"
        self._face_since = obs.stamp
        return self._do_face(obs, pose)

    def _do_face(self, obs: Observation, pose: Pose2D) -> tuple[float, float]:
        fp = self._face_point
        if fp is None:
            return self._replan_and_go(obs, pose)
        err = angle_diff(math.atan2(fp[1] - pose.y, fp[0] - pose.x), pose.theta)
        timeout = math.pi / self.limits.max_angular + 3.0  # [s] half a turn and some
        if (
            abs(err) <= math.radians(self.cfg.face_tolerance_deg)
            or obs.stamp - self._face_since > timeout
        ):
            self._face_point = None
            if self._spin_pays(obs.stamp, pose):
                self._start_spin("look", pose)
                return self._do_spin(obs, pose)
            self._next_plan = -math.inf
            return self._replan_and_go(obs, pose)
        return 0.0, self._turn_rate(err)

    def _spin_pays(self, stamp: float, pose: Pose2D) -> bool:
        """A full turn pays where much around the robot is still unknown."""
        if self._grid is None:
            return False
        last = self._last_spin
        if last is not None and (
            stamp - last[0] < self.cfg.spin_min_interval
            or math.hypot(pose.x - last[1], pose.y - last[2]) < 1.0
        ):
            return False
        data = self._grid.data
        rad = self.cfg.spin_radius / self._res
        r, c = self._cell(pose.x, pose.y)
        h, w = data.shape
        n = int(math.ceil(rad))
        r0, r1, c0, c1 = max(r - n, 0), min(r + n + 1, h), max(c - n, 0), min(c + n + 1, w)
        if r0 >= r1 or c0 >= c1:
            return False
        rr, cc = np.mgrid[r0:r1, c0:c1]
        disc = (rr - r) ** 2 + (cc - c) ** 2 <= rad * rad
        win = data[r0:r1, c0:c1][disc]
        unknown = ((win < 0) | ((win >= FREE) & (win < OCCUPIED))).mean()
        return bool(unknown > self.cfg.spin_unknown_fraction)

    def _follow(self, pose: Pose2D) -> tuple[float, float]:
        """Pure pursuit along the committed path."""
        goal = self._goal
        if goal is None or len(goal.path) == 0:
            return 0.0, 0.0
        pts = goal.path
        # advance the progress index to the closest point in a window ahead
        lo = goal.index
        hi = min(len(pts), lo + 40)
        d = np.hypot(pts[lo:hi, 0] - pose.x, pts[lo:hi, 1] - pose.y)
        goal.index = lo + int(np.argmin(d))
        ahead = np.hypot(pts[goal.index :, 0] - pose.x, pts[goal.index :, 1] - pose.y)
        beyond = np.flatnonzero(ahead >= self.cfg.lookahead)
        j = goal.index + int(beyond[0]) if beyond.size else len(pts) - 1
        tx, ty = pts[j]
        alpha = angle_diff(math.atan2(ty - pose.y, tx - pose.x), pose.theta)
        if abs(alpha) > math.radians(self.cfg.turn_in_place_deg):
            return 0.0, self._turn_rate(alpha)
        dist_l = max(math.hypot(tx - pose.x, ty - pose.y), 1e-3)
        curvature = 2.0 * math.sin(alpha) / dist_l  # [1/m]
        remaining = math.hypot(goal.target[0] - pose.x, goal.target[1] - pose.y)
        v = self.limits.max_linear * max(math.cos(alpha), 0.0)
        v = min(v, max(0.08, 0.8 * remaining))
        w = curvature * v
        if abs(w) > self.limits.max_angular:
            v *= self.limits.max_angular / abs(w)
            w = math.copysign(self.limits.max_angular, w)
        if (
            v > 0.0
            and self._held
            and self._now - min(self._held.values()) < (self.cfg.contact_turn_timeout)
        ):
            # A bumper is still pressed (no room to back off): driving on would push the
            # obstacle, the wheels slip and odometry drifts. Turn in place away from the
            # contact until it lets go.
            return 0.0, self._away_from_contact(alpha)
        if abs(alpha) > math.radians(self.cfg.face_tolerance_deg) and self._arc_blocked(pose, v, w):
            # The arc would swing the base into a remembered obstacle (pure pursuit cuts
            # corners): turn in place towards the path first (a round base turns freely).
            return 0.0, self._turn_rate(alpha)
        return v, w

    def _away_from_contact(self, alpha: float) -> float:
        """Turn rate [rad/s] away from the pressed bumpers (towards the path, ``alpha``
        [rad], when the contact is ahead or on both sides)."""
        left = int(Bumper.LEFT) in self._held
        right = int(Bumper.RIGHT) in self._held
        if left != right:
            return -self.limits.max_angular if left else self.limits.max_angular
        return self.limits.max_angular if alpha >= 0.0 else -self.limits.max_angular

    def _obstacle_centres(self, pose: Pose2D, k: int) -> tuple[np.ndarray, np.ndarray]:
        """World centres [m] of the remembered obstacle cells (memory, occupied map cells,
        bump marks) within ``k`` cells of the robot's cell; empty arrays if there are none."""
        assert self._grid is not None and self._memory is not None
        r, c = self._cell(pose.x, pose.y)
        h, w = self._memory.shape
        r0, r1, c0, c1 = max(r - k, 0), min(r + k + 1, h), max(c - k, 0), min(c + k + 1, w)
        if r0 >= r1 or c0 >= c1:
            return np.zeros(0), np.zeros(0)
        win = self._memory[r0:r1, c0:c1] | (np.asarray(self._grid.data)[r0:r1, c0:c1] >= OCCUPIED)
        if self._bump_marks is not None:
            win |= self._bump_marks[r0:r1, c0:c1]
        rr, cc = np.nonzero(win)
        res = self._res
        return self._origin[0] + (cc + c0 + 0.5) * res, self._origin[1] + (rr + r0 + 0.5) * res

    def _arc_blocked(self, pose: Pose2D, v: float, w: float) -> bool:
        """True if driving (v [m/s], w [rad/s]) for ``arc_check_time`` brings the robot's
        edge within ``arc_clearance`` of a remembered obstacle, and closer than now."""
        horizon = self.cfg.arc_check_time
        if horizon <= 0.0 or v <= 0.0 or self._grid is None or self._memory is None:
            return False
        res = self._res
        rad = self.limits.robot_radius + 0.5 * res + self.cfg.arc_clearance  # [m] to centres
        reach = rad + v * horizon + res
        ox, oy = self._obstacle_centres(pose, int(math.ceil(reach / res)) + 1)
        if ox.size == 0:
            return False
        now = float(np.hypot(ox - pose.x, oy - pose.y).min())
        t = np.linspace(horizon / 6.0, horizon, 6)  # [s]
        if abs(w) < 1e-6:
            px = pose.x + v * t * math.cos(pose.theta)
            py = pose.y + v * t * math.sin(pose.theta)
        else:
            th = pose.theta + w * t
            px = pose.x + (v / w) * (np.sin(th) - math.sin(pose.theta))
            py = pose.y - (v / w) * (np.cos(th) - math.cos(pose.theta))
        ahead = float(np.hypot(ox[None, :] - px[:, None], oy[None, :] - py[:, None]).min())
        return ahead < rad and ahead < now - 1e-3

    def _path_blocked(self, goal: _Goal) -> bool:
        """True if an obstacle of the latest map now lies on the next stretch of path."""
        if self._grid is None or len(goal.path) == 0:
            return False
        data = self._grid.data
        h, w = data.shape
        n = int(self.cfg.path_check_distance / 0.05)
        seg = goal.path[goal.index : goal.index + n : 2]
        rad = self.limits.robot_radius / self._res
        k = int(math.ceil(rad))
        for x, y in seg:
            r, c = self._cell(x, y)
            r0, r1, c0, c1 = max(r - k, 0), min(r + k + 1, h), max(c - k, 0), min(c + k + 1, w)
            if r0 >= r1 or c0 >= c1:
                continue
            rr, cc = np.nonzero(data[r0:r1, c0:c1] >= OCCUPIED)
            if rr.size and (((rr + r0 - r) ** 2 + (cc + c0 - c) ** 2) < rad * rad).any():
                return True
        return False

    # planning ------------------------------------------------------------------
    def _set_grid(self, grid: OccupancyGrid) -> None:
        self._grid = grid
        self._res = float(grid.info.resolution)
        self._origin = (float(grid.info.origin.x), float(grid.info.origin.y))
        data = np.asarray(grid.data)
        if self._memory is None or self._memory.shape != data.shape:
            self._memory = np.zeros(data.shape, bool)
            self._bump_marks = np.zeros(data.shape, bool)
        forget = 100.0 / (1.0 + math.exp(self.cfg.obstacle_memory))  # p at -obstacle_memory
        self._memory |= data >= OCCUPIED
        if data.dtype == np.int8 and 0.0 < forget <= 127.0:
            # known and below ``forget`` <=> 0 <= value < ceil(forget): one unsigned compare
            # (-1 and every other negative value read >= 128 as uint8)
            self._memory &= data.view(np.uint8) >= math.ceil(forget)
        else:
            self._memory &= ~((data >= 0) & (data < forget))

    def _cell(self, x: float, y: float) -> tuple[int, int]:
        return (
            int(math.floor((y - self._origin[1]) / self._res)),
            int(math.floor((x - self._origin[0]) / self._res)),
        )

    def _world(self, r: float, c: float) -> tuple[float, float]:
        return (
            self._origin[0] + (c + 0.5) * self._res,
            self._origin[1] + (r + 0.5) * self._res,
        )

    def _prepare(self, pose: Pose2D) -> _Maps | None:
        grid = self._grid
        if grid is None or self._memory is None:
            return None
        data = np.asarray(grid.data)
        h, w = data.shape
        known = data >= 0
        rr, cc = self._cell(pose.x, pose.y)
        rows = np.flatnonzero(known.any(axis=1))
        cols = np.flatnonzero(known.any(axis=0))
        pad = 12
        if rows.size == 0:
            return None
        r0 = max(min(int(rows[0]), rr) - pad, 0)
        r1 = min(max(int(rows[-1]), rr) + pad + 1, h)
        c0 = max(min(int(cols[0]), cc) - pad, 0)
        c1 = min(max(int(cols[-1]), cc) + pad + 1, w)
        if not (0 <= rr < h and 0 <= cc < w):
            return None
        win = data[r0:r1, c0:c1]
        occ = win >= OCCUPIED
        free = (win >= 0) & (win < FREE)
        unknown = ~(occ | free)
        obstacles = self._memory[r0:r1, c0:c1] | occ
        if self._bump_marks is not None:
            obstacles |= self._bump_marks[r0:r1, c0:c1]
        free &= ~obstacles
        res = self._res
        cost = costmap(
            obstacles,
            unknown,
            robot_radius_cells=(self.limits.robot_radius + self.cfg.lethal_padding) / res,
            margin_cells=self.cfg.inflation_margin / res,
            falloff_cells=self.cfg.wall_falloff / res,
            unknown_cost=self.cfg.unknown_cost,
        )
        robot = (rr - r0, cc - c0)
        if not math.isfinite(cost[robot]):
            # Escape: the robot stands too close to an obstacle; let it plan out.
            n = int(math.ceil((self.limits.robot_radius + self.cfg.lethal_padding) / res)) + 1
            a0, a1 = max(robot[0] - n, 0), min(robot[0] + n + 1, cost.shape[0])
            b0, b1 = max(robot[1] - n, 0), min(robot[1] + n + 1, cost.shape[1])
            sub = cost[a0:a1, b0:b1]
            sub[np.isinf(sub) & ~obstacles[a0:a1, b0:b1]] = ESCAPE_COST
        passable = np.isfinite(cost) & free
        return _Maps(r0, c0, free, unknown, obstacles, cost, passable, robot)

    def _signature(self, x: float, y: float) -> tuple[int, int, int]:
        """Counts of free / occupied / unknown cells within 1 m of a point."""
        if self._grid is None:
            return (0, 0, 0)
        data = self._grid.data
        h, w = data.shape
        r, c = self._cell(x, y)
        n = int(round(1.0 / self._res))
        win = data[max(r - n, 0) : min(r + n + 1, h), max(c - n, 0) : min(c + n + 1, w)]
        free = int(((win >= 0) & (win < FREE)).sum())
        occ = int((win >= OCCUPIED).sum())
        return free, occ, int(win.size) - free - occ

    def _blacklist_point(
        self, stamp: float, x: float, y: float, why: str, exhausted: bool = False
    ) -> None:
        self._blacklist.append(_Blacklisted(x, y, stamp, self._signature(x, y), exhausted))
        log.debug("blacklisted (%.2f, %.2f): %s", x, y, why)

    def _blacklist_goal(self, stamp: float, why: str, exhausted: bool = False) -> None:
        goal = self._goal
        if goal is None:
            return
        self._blacklist_point(stamp, goal.target[0], goal.target[1], why, exhausted)
        self._blacklist_point(stamp, goal.centroid[0], goal.centroid[1], why, exhausted)
        self._goal = None

    def _refresh_blacklist(self) -> None:
        """Lift the entries whose surroundings changed (worth another try)."""
        keep = []
        for b in self._blacklist:
            sig = self._signature(b.x, b.y)
            change = sum(abs(p - q) for p, q in zip(sig, b.signature, strict=True)) // 2
            if change < self.cfg.blacklist_change_cells:
                keep.append(b)
            else:
                log.debug("blacklist lifted at (%.2f, %.2f): map changed", b.x, b.y)
        self._blacklist = keep

    def _is_blacklisted(self, x: float, y: float) -> bool:
        r = self.cfg.blacklist_radius
        return any(math.hypot(b.x - x, b.y - y) <= r for b in self._blacklist)

    def _frontier_cost(
        self, pose: Pose2D, f: Frontier, path_m: float, turn: float, interior: bool = False
    ) -> float:
        gain = min(f.size * self._res, self.cfg.max_gain)
        return (
            self.cfg.distance_weight * path_m
            - self.cfg.gain_weight * gain
            + self.cfg.turn_weight * abs(turn)
            + (self.cfg.interior_penalty if interior else 0.0)
        )

    def _interior(self, maps: _Maps, frontiers: list[Frontier]) -> list[bool]:
        """Which frontiers lead only into the inside of obstacles.

        The unknown space behind a frontier is followed (4-connected, through unknown
        cells) up to ``interior_depth``. It is an obstacle's inside, seen through a gap in
        its outline, when none of it lies farther than ``interior_clearance`` from a known
        obstacle and known obstacles make at least ``interior_share`` of the known cells
        around it. The camera cannot see into such space from anywhere the robot can
        stand (and it holds no floor worth mapping); an unknown sliver between free cells
        (a shadow) is not inside anything.
        """
        res = self._res
        k = self.cfg.interior_clearance / res  # [cells]
        steps = int(round(self.cfg.interior_depth / res))
        if not frontiers:
            return []
        space = maps.unknown & ~maps.obstacles
        roomy = space & (distance_transform(maps.obstacles, max_dist=k + 1.0) > k)
        known_free = maps.free & ~maps.obstacles
        h, w = space.shape
        flags = []
        for f in frontiers:
            cells = f.cells
            r0 = max(int(cells[:, 0].min()) - steps - 2, 0)
            r1 = min(int(cells[:, 0].max()) + steps + 3, h)
            c0 = max(int(cells[:, 1].min()) - steps - 2, 0)
            c1 = min(int(cells[:, 1].max()) + steps + 3, w)
            sp = space[r0:r1, c0:c1]
            ro = roomy[r0:r1, c0:c1]
            reach = np.zeros_like(sp)
            reach[cells[:, 0] - r0, cells[:, 1] - c0] = True
            reach &= sp
            found = bool((reach & ro).any())
            for _ in range(steps):
                if found:
                    break
                grow = _grow4(reach) & sp
                if np.array_equal(grow, reach):
                    break
                reach = grow
                found = bool((reach & ro).any())
            if found:
                flags.append(False)
                continue
            ring = _grow4(reach | self._frontier_mask(cells, r0, c0, sp.shape)) & ~reach
            n_obst = int((ring & maps.obstacles[r0:r1, c0:c1]).sum())
            n_free = int((ring & known_free[r0:r1, c0:c1]).sum())
            flags.append(n_obst >= self.cfg.interior_share * max(n_obst + n_free, 1))
        return flags

    @staticmethod
    def _frontier_mask(cells: np.ndarray, r0: int, c0: int, shape: tuple[int, int]) -> np.ndarray:
        m = np.zeros(shape, bool)
        m[cells[:, 0] - r0, cells[:, 1] - c0] = True
        return m

    def _initial_turn(self, pose: Pose2D, pts: np.ndarray) -> float:
        d = np.hypot(pts[:, 0] - pose.x, pts[:, 1] - pose.y)
        beyond = np.flatnonzero(d >= self.cfg.lookahead)
        tx, ty = pts[int(beyond[0])] if beyond.size else pts[-1]
        if math.hypot(tx - pose.x, ty - pose.y) < 1e-6:
            return 0.0
        return angle_diff(math.atan2(ty - pose.y, tx - pose.x), pose.theta)

    def _path_world(self, maps: _Maps, cells: list[tuple[int, int]]) -> np.ndarray:
        """A cell path as dense world points (about one per 5 cm)."""
        sm = smooth_path(maps.cost, cells, horizon=80)
        way = np.array([self._world(r + maps.r0, c + maps.c0) for r, c in sm], np.float64)
        if len(way) < 2:
            return way
        out = [way[:1]]
        for a, b in zip(way[:-1], way[1:], strict=True):
            n = max(int(math.ceil(math.hypot(*(b - a)) / (0.5 * self._res))), 1)
            t = np.arange(1, n + 1)[:, None] / n
            out.append(a + t * (b - a))
        return np.concatenate(out)

    def _evaluate(self, maps: _Maps, pose: Pose2D, cand: _Candidate) -> bool:
        """Plan A* to a candidate; update its cost from the real path. False: unreachable."""
        if maps.planner is None:  # one prepared grid for every candidate of this replan
            maps.planner = AStarGrid(maps.cost)
        # every cell may be expanded: a search that fails has proved there is no path
        path = maps.planner.path(maps.robot, cand.target, max_expansions=maps.cost.size)
        if path is None:
            return False
        cand.path = path
        pts = np.array([self._world(r + maps.r0, c + maps.c0) for r, c in path[:40]])
        turn = self._initial_turn(pose, pts) if len(pts) > 1 else 0.0
        cand.cost = self._frontier_cost(
            pose, cand.frontier, path_length(path) * self._res, turn, cand.interior
        )
        return True

    def _switch_margin(self, current: _Candidate) -> float:
        """How much cheaper than the current goal a new one must be to take over."""
        return (1.0 - self.cfg.commit_ratio) * abs(current.cost) + self.cfg.switch_margin

    def _can_prune(self) -> bool:
        """Lower bounds hold only when distance and turns never lower a cost."""
        return self.cfg.distance_weight >= 0.0 and self.cfg.turn_weight >= 0.0

    def _lower_bound(self, maps: _Maps, cand: _Candidate) -> float:
        """The least cost a candidate's plan can have: an octile path, no turn."""
        dr = abs(cand.target[0] - maps.robot[0])
        dc = abs(cand.target[1] - maps.robot[1])
        octile = max(dr, dc) + (math.sqrt(2.0) - 1.0) * min(dr, dc)  # [cells]
        gain = min(cand.frontier.size * self._res, self.cfg.max_gain)
        penalty = self.cfg.interior_penalty if cand.interior else 0.0
        return self.cfg.distance_weight * octile * self._res - self.cfg.gain_weight * gain + penalty

    def _replan(self, obs: Observation, pose: Pose2D, force: bool) -> str:
        """Search frontiers and (re)choose the goal. Returns 'ok', 'none' or 'blocked'."""
        self._next_plan = obs.stamp + self.cfg.replan_period
        maps = self._prepare(pose)
        if maps is None:
            return "nomap"
        self._refresh_blacklist()
        res = self._res
        gr = max(int(round(self.cfg.goal_radius / res)), 1)
        fs = frontier_search(
            maps.free,
            maps.unknown,
            maps.robot,
            max(int(math.ceil(self.cfg.min_frontier_size / res - 1e-9)), 1),
            passable=maps.passable,
            goal_radius=gr,
        )
        if fs.start is None:
            return "blocked"
        if fs.start != maps.robot:
            maps.robot = fs.start
        self.last_frontiers = fs.frontiers
        cands: list[_Candidate] = []
        skipped = 0
        interior = self._interior(maps, fs.frontiers)
        for f, inside in zip(fs.frontiers, interior, strict=True):
            tr, tc = f.middle_cell
            tx, ty = self._world(tr + maps.r0, tc + maps.c0)
            cx, cy = self._world(f.centroid[0] + maps.r0, f.centroid[1] + maps.c0)
            if self._is_blacklisted(tx, ty) or self._is_blacklisted(cx, cy):
                skipped += 1
                continue
            turn = angle_diff(math.atan2(ty - pose.y, tx - pose.x), pose.theta)
            cost = self._frontier_cost(pose, f, f.middle_distance * res, turn, inside)
            cands.append(_Candidate(f, (tr, tc), cost, interior=inside))
        if not cands:
            retry = [b for b in self._blacklist if not b.exhausted]
            if skipped and retry:
                # Only blacklisted frontiers remain: never give up on them, retry the oldest
                # (frontiers already reached and looked at repeatedly are not retried).
                oldest = min(retry, key=lambda b: b.stamp)
                self._blacklist.remove(oldest)
                log.debug(
                    "only blacklisted frontiers left: retrying (%.2f, %.2f)", oldest.x, oldest.y
                )
                return self._replan(obs, pose, force)
            self._goal = None
            return "none"
        cands.sort(key=lambda k: (k.cost, k.target))
        # the current goal's frontier, if it still exists
        current: _Candidate | None = None
        goal = self._goal
        if goal is not None and not force:
            best_d = (self.cfg.goal_radius + 0.3) / res
            gr_, gc_ = self._cell(*goal.target)
            for k in cands:
                cells = k.frontier.cells
                d = np.hypot(cells[:, 0] + maps.r0 - gr_, cells[:, 1] + maps.c0 - gc_).min()
                if d <= best_d:
                    best_d = d
                    current = k
        if current is not None and not self._evaluate(maps, pose, current):
            current = None
        # With a current goal, a candidate whose cost cannot drop below the switching
        # threshold even on a straight path is not planned: it could never be chosen.
        threshold = math.inf  # [cost] no current goal: plan every candidate
        if current is not None and self._can_prune():
            threshold = current.cost - self._switch_margin(current)
        evaluated: list[_Candidate] = []
        planned = 0
        for k in cands:
            if planned >= self.cfg.candidates_planned:
                break
            if k is current:
                evaluated.append(k)
                planned += 1
            elif self._lower_bound(maps, k) >= threshold:
                planned += 1  # counted as planned: it could only lose to the current goal
            elif self._evaluate(maps, pose, k):
                evaluated.append(k)
                planned += 1
            else:
                tx, ty = self._world(k.target[0] + maps.r0, k.target[1] + maps.c0)
                # retrying it unchanged would fail again: only a map change revives it
                self._blacklist_point(obs.stamp, tx, ty, "no path", exhausted=True)
        if not evaluated and current is None:
            self._goal = None
            return "unplannable"
        best = min(evaluated, key=lambda k: (k.cost, k.target)) if evaluated else current
        assert best is not None
        choice = best
        if (
            current is not None
            and current.path is not None
            and best is not current
            and not best.cost < current.cost - self._switch_margin(current)
        ):
            choice = current
        self._commit(obs, maps, pose, choice, keep=choice is current and goal is not None)
        return "ok"

    def _commit(
        self, obs: Observation, maps: _Maps, pose: Pose2D, cand: _Candidate, keep: bool
    ) -> None:
        assert cand.path is not None
        tr, tc = cand.target
        target = self._world(tr + maps.r0, tc + maps.c0)
        centroid = self._world(
            cand.frontier.centroid[0] + maps.r0, cand.frontier.centroid[1] + maps.c0
        )
        path = self._path_world(maps, cand.path)
        remaining = path_length(cand.path) * self._res
        known = int((np.asarray(self._grid.data) >= 0).sum()) if self._grid is not None else 0
        old = self._goal
        if keep and old is not None:
            progressed = remaining < old.best_remaining - 0.1 or known > old.known_at_progress + 20
            since = obs.stamp if progressed else old.since
            best_remaining = min(old.best_remaining, remaining)
            known_at = known if progressed else old.known_at_progress
            bumps = old.bumps
        else:
            since, best_remaining, known_at, bumps = obs.stamp, remaining, known, 0
            log.debug(
                "goal (%.2f, %.2f) frontier %d cells%s, cost %.2f",
                target[0],
                target[1],
                cand.frontier.size,
                " (interior)" if cand.interior else "",
                cand.cost,
            )
        self._goal = _Goal(
            target=target,
            centroid=centroid,
            cost=cand.cost,
            path=path,
            since=since,
            best_remaining=best_remaining,
            known_at_progress=known_at,
            bumps=bumps,
        )
