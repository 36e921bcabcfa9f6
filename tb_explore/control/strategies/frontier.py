"""Frontier exploration: explore_lite's goal choice driving the public Navigator.

A short state machine over :class:`~tb_explore.control.explore.FrontierGoals` (which frontier
to go to) and :class:`~tb_explore.control.nav.Navigator` (costmap, planner, path follower,
recovery, arrival and progress), which it drives through its tasks as explore_lite drives
move_base:

- ``start``: a full spin in place (the camera sees only 60 deg);
- every ``replan_period`` choose a goal and hand it to the navigator with its A* path
  (``go_to``; a goal kept from the last choice keeps the navigator's progress measure);
  when the navigator ends the go_to ``failed`` (``no progress``, ``no path`` ...) the goal is
  blacklisted with that reason, as it is after ``max_bumps_per_goal`` bumps or being stuck;
- on ``arrived`` turn to ``face`` the frontier, then ``spin`` a full turn where much around
  the robot is still unknown;
- with no frontier left, a confirmation ``spin``: replan every period, leave for a frontier
  seen in two replans in a row, be ``done`` when a whole turn found none. ``stop_reason`` is
  then ``explored``, or ``explored_unreachable_left`` when frontiers remain that the robot
  cannot get to (``unreachable``: their centroids and lengths);
- interior frontiers (leading only inside obstacles) are chased last, and given up
  (``explore.interior_patience``, :mod:`~tb_explore.control.explore.patience`) once the
  chase grew the map by less than ``explore.interior_min_growth`` in that time, until a sound
  frontier is reached again;
- bumps and being stuck are the navigator's (``backoff``, ``recover`` and the ``turn`` after
  them); after each the goal is chosen afresh.

Its keys: ``frontier.*`` (the spins and facing), ``explore.*`` (the goal choice, blacklist
and ``max_bumps_per_goal``) and ``nav.planner.replan_period``; the Navigator reads the
``nav.*`` sections (arrival ``nav.goal``, progress ``nav.progress``).

Deterministic given the context's rng; all timers run on ``obs.stamp``.
"""

from __future__ import annotations

import logging
import math
from typing import TYPE_CHECKING

from tb_explore.control.base import Observation
from tb_explore.control.explore import (
    BLOCKED,
    NONE,
    OK,
    UNPLANNABLE,
    FrontierGoals,
    Leftover,
    unreachable_frontiers,
)
from tb_explore.control.explore.patience import InteriorPatience
from tb_explore.control.nav import FULL_TURN, Navigator
from tb_explore.control.nav.view import CostmapView
from tb_explore.core.frontier import Frontier
from tb_explore.msgs import Pose2D, Twist

if TYPE_CHECKING:
    from tb_explore.strategy import StrategyContext

log = logging.getLogger(__name__)

NOMAP = "nomap"  # a choice without a map yet
EXPLORED = "explored"  # done, nothing left
UNREACHABLE_LEFT = "explored_unreachable_left"  # done, frontiers left the robot cannot reach


class FrontierExplorer:
    """Frontier exploration strategy (see the module docstring); built from a
    :class:`~tb_explore.strategy.StrategyContext`."""

    name = "frontier"

    def __init__(self, ctx: StrategyContext) -> None:
        self.cfg = ctx.config.frontier  # the strategy's own keys
        self.explore = ctx.config.explore
        self.replan_period = ctx.config.nav.planner.replan_period  # [s]
        self.limits = ctx.limits
        self.nav = Navigator.from_context(ctx)
        self.goals = FrontierGoals(ctx.config, self.nav.costmap)
        self.patience = InteriorPatience(
            self.explore.interior_patience, self.explore.interior_min_growth
        )
        self._state = "start"
        self._done = False
        self.done_time: float | None = None
        self._next_plan = -math.inf  # [s]
        self._spin_kind = ""  # "initial", "confirm" or "look"
        self._confirm_seen: tuple[float, float] | None = None  # [m] frontier centroid
        self._last_spin: tuple[float, float, float] | None = None  # stamp [s], x, y [m]
        self.stop_reason = EXPLORED  # why it is done (see the module docstring)
        self.unreachable: list[Leftover] = []  # (x, y [m], length [m]) frontiers left

    # ----------------------------------------------------------------- protocol
    @property
    def state(self) -> str:
        """What the strategy is doing: start, spin, navigate, face, backoff, recover, turn,
        done (for one tick after a go_to ends: arrived, choose)."""
        if not self._done and self.nav.recovering:
            return self.nav.mode
        return self._state

    @property
    def done(self) -> bool:
        """True once no reachable frontier is left (after a confirmation spin)."""
        return self._done

    @property
    def last_frontiers(self) -> list[Frontier]:
        """The frontiers of the latest goal choice (for inspection and plots)."""
        return self.goals.last_frontiers

    def step(self, obs: Observation) -> Twist:
        """This tick's velocity command."""
        if self._done:
            return Twist()
        event = self.nav.observe(obs)
        goal = self.goals.goal
        if event == "bump" and goal is not None:
            goal.bumps += 1
            if goal.bumps >= self.explore.max_bumps_per_goal:
                self.goals.blacklist_goal(obs.stamp, "too many bumps")
        elif event == "stuck":
            self.goals.blacklist_goal(obs.stamp, event)
        v, w = self._dispatch(obs, obs.odom.pose2d)
        return self.nav.emit(v, w)

    # ----------------------------------------------------------------- states
    def _dispatch(self, obs: Observation, pose: Pose2D) -> tuple[float, float]:
        if self.nav.recovering:
            cmd = self.nav.command()
            if self.nav.recovering:
                return cmd
            if self.nav.status == "failed":  # the goal timed out during the recovery
                self.goals.blacklist_goal(obs.stamp, self.nav.reason or "failed")
            return self._replan_and_go(obs, pose)
        if self._state == "start":
            self._start_spin("initial")
        if self._state == "spin":
            return self._do_spin(obs, pose)
        if self._state == "face":
            return self._do_face(obs, pose)
        if self._state == "navigate":
            return self._do_navigate(obs, pose)
        if self._state == "arrived":
            return self._arrive(obs, pose)
        return self._replan_and_go(obs, pose)

    def _replan(self, obs: Observation, pose: Pose2D, force: bool) -> str:
        """Choose the goal now: ``ok``, ``none``, ``blocked``, ``unplannable`` or ``nomap``.
        Frontiers are sought within ``explore.search_radius`` of the robot first, over the
        whole map only when none is reachable there."""
        self._next_plan = obs.stamp + self.replan_period
        radius = self.explore.search_radius or None
        view = self.nav.costmap.crop(pose, radius=radius)
        if view is None:
            return NOMAP
        status = self._choose(view, pose, obs.stamp, force, radius)
        goal = self.goals.goal
        if status != OK or goal is None or not goal.interior:
            self.patience.reset()
        elif self.patience.exhausted(obs.stamp, self.nav.costmap.known_cells()):
            log.info(
                "t=%.1f s: interior frontiers given up (the map grew by less than %.2f%% in "
                "%.0f s)",
                obs.stamp,
                100.0 * self.explore.interior_min_growth,
                self.explore.interior_patience,
            )
            self.goals.interior_given_up = True
            self.goals.goal = None
            self.patience.reset()
            status = self._choose(view, pose, obs.stamp, True, radius)
        return status

    def _choose(
        self, view: CostmapView, pose: Pose2D, stamp: float, force: bool, radius: float | None
    ) -> str:
        """The goal choice on ``view``, then on the whole map when ``view`` was cut to the
        search window and left no reachable frontier."""
        status = self.goals.choose(view, pose, stamp, force, radius)
        if status in (NONE, UNPLANNABLE) and view.clipped:
            whole = self.nav.costmap.crop(pose)
            if whole is not None:
                status = self.goals.choose(whole, pose, stamp, force)
        return status

    def _replan_and_go(self, obs: Observation, pose: Pose2D) -> tuple[float, float]:
        return self._handle(self._replan(obs, pose, force=True), obs.stamp)

    def _handle(self, status: str, stamp: float) -> tuple[float, float]:
        """Act on a choice: ok: follow the goal's path; blocked / unplannable: recovery;
        nomap: look around; none (no frontier reachable): the confirmation spin."""
        if status == OK:
            self._state = "navigate"
            self._go()
            return self._drive(stamp)
        if status in (BLOCKED, UNPLANNABLE):
            self.goals.blacklist_goal(stamp, status)
            self.nav.recover(status)
            return 0.0, 0.0
        self._start_spin("look" if status == NOMAP else "confirm")
        return 0.0, self.limits.max_angular

    def _start_spin(self, kind: str) -> None:
        self._state = "spin"
        self._spin_kind = kind
        self.nav.spin(None if kind == "confirm" else FULL_TURN)

    def _do_spin(self, obs: Observation, pose: Pose2D) -> tuple[float, float]:
        cmd = self.nav.command()
        if self._spin_kind == "confirm":
            return self._confirm_step(obs, pose, self.nav.spun >= FULL_TURN)
        if self.nav.status == "arrived":
            self._last_spin = (obs.stamp, pose.x, pose.y)
            return self._replan_and_go(obs, pose)
        return cmd

    def _confirm_step(self, obs: Observation, pose: Pose2D, complete: bool) -> tuple[float, float]:
        """One tick of the confirmation spin (no frontier was left): replan every period;
        leave for a frontier found in two replans in a row (a single sighting is usually a
        few wall cells flickering between free and occupied as the scans graze them), be
        done when a whole turn found none."""
        if obs.stamp < self._next_plan:
            return 0.0, self.limits.max_angular
        status = self._replan(obs, pose, force=True)
        goal = self.goals.goal
        seen = goal.centroid if status == OK and goal is not None else None
        previous, self._confirm_seen = self._confirm_seen, seen
        repeated = (
            seen is not None
            and previous is not None
            and math.hypot(seen[0] - previous[0], seen[1] - previous[1])
            <= self.explore.blacklist_radius
        )
        if status == OK and repeated:
            return self._handle(status, obs.stamp)
        if complete and status == NONE:
            self._last_spin = (obs.stamp, pose.x, pose.y)
            self._done = True
            self._state = "done"
            self.done_time = float(obs.stamp)
            self.goals.goal = None
            view = self.nav.costmap.crop(pose, tight=True)  # the most the base may get to
            self.unreachable = unreachable_frontiers(view, self.explore) if view is not None else []
            self.stop_reason = UNREACHABLE_LEFT if self.unreachable else EXPLORED
            log.info(
                "exploration done at t=%.1f s: %s (%d frontiers, %.2f m left)",
                obs.stamp,
                self.stop_reason,
                len(self.unreachable),
                sum(u[2] for u in self.unreachable),
            )
            return 0.0, 0.0
        if complete and status not in (OK, NOMAP):  # blocked, unplannable: recover
            return self._handle(status, obs.stamp)
        # turning on: the spin is not complete, there is no map yet, or a frontier was seen
        # once (the next replan, one period later, decides)
        return 0.0, self.limits.max_angular

    def _do_navigate(self, obs: Observation, pose: Pose2D) -> tuple[float, float]:
        if self.goals.goal is None or self.nav.status != "active":
            return self._replan_and_go(obs, pose)
        if obs.stamp >= self._next_plan:
            status = self._replan(obs, pose, force=False)
            if status != OK:
                return self._handle(status, obs.stamp)
            self._go()
        cmd = self._drive(obs.stamp)
        if self._state == "arrived":
            return self._arrive(obs, pose)
        return cmd

    def _go(self) -> None:
        """Hand the committed goal to the navigator (its path as the first plan); a goal
        kept from the last choice continues the navigator's progress measure."""
        goal = self.goals.goal
        assert goal is not None
        self.nav.go_to(goal.target[0], goal.target[1], path=goal.path, keep_progress=goal.kept)

    def _drive(self, stamp: float) -> tuple[float, float]:
        """The navigator's command towards the goal. When it ends the go_to, the state says
        so: ``arrived``, or ``choose`` after a failure (the goal is blacklisted with the
        navigator's reason, and the next tick chooses afresh)."""
        cmd = self.nav.command()
        if self.nav.status == "arrived":
            self._state = "arrived"
        elif self.nav.status == "failed":
            self.goals.blacklist_goal(stamp, self.nav.reason or "failed")
            self._state = "choose"
        return cmd

    def _arrive(self, obs: Observation, pose: Pose2D) -> tuple[float, float]:
        centroid = self.goals.arrived(obs.stamp)
        self._state = "face"
        if math.hypot(centroid[0] - pose.x, centroid[1] - pose.y) < self.cfg.face_min_distance:
            # The frontier is around the robot, not ahead: no direction to face.
            return self._replan_and_go(obs, pose)
        self.nav.face(centroid[0], centroid[1])
        return self._do_face(obs, pose)

    def _do_face(self, obs: Observation, pose: Pose2D) -> tuple[float, float]:
        cmd = self.nav.command()
        if self.nav.status != "arrived":
            return cmd
        if self._spin_pays(obs.stamp, pose):
            self._start_spin("look")
            return self._do_spin(obs, pose)
        return self._replan_and_go(obs, pose)

    def _spin_pays(self, stamp: float, pose: Pose2D) -> bool:
        """A full turn pays where much around the robot is still unknown."""
        last = self._last_spin
        if last is not None and (
            stamp - last[0] < self.cfg.spin_min_interval
            or math.hypot(pose.x - last[1], pose.y - last[2]) < self.cfg.spin_min_distance
        ):
            return False
        share = self.nav.costmap.unknown_share(pose.x, pose.y, self.cfg.spin_radius)
        return self.nav.costmap.ready and share > self.cfg.spin_unknown_fraction
