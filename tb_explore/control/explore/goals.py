"""Goal choice from frontiers (the explore_lite half): ``(costmap view, pose) -> goal | done``.

:class:`FrontierGoals` finds the reachable frontiers (:func:`~tb_explore.core.frontier.
frontier_search` on the view's passable cells), scores them (:mod:`.scoring`), plans A* to
the best few with the navigation planner, and commits to a goal: the current one is kept
unless a new one is cheaper than ``commit_ratio`` of its recomputed cost and by
``switch_margin`` (no flip-flop). Goals that cannot be planned, make no progress or were
reached repeatedly go on the :class:`~.blacklist.Blacklist`; when only blacklisted frontiers
remain the oldest entry is retried (frontiers A* proved unreachable, or reached and looked at
repeatedly, wait for the map to change instead). The choice is also made on a *tight* view of
the costmap (the faces taken on the obstacle cells' centres, half a cell closer), so a door
the map shows a cell too narrow is still tried: whenever a goal is chosen afresh, while a
tight goal is held, and when the normal view has no goal or only a weak one (leading inside
obstacles, or given up on once). A tight choice considers only goals the normal view cannot
reach, with a blacklist of its own (a frontier given up on from this side of a door is still
tried through it); its goal competes with the normal one on cost (a held tight goal keeps
its commitment), wins over a weak one unless it is weak itself, and is the goal when the
normal view has none. Blacklisted tight goals are retried only when the normal view has no
sound goal. A goal chosen that way keeps its tight view while the robot stands where only it
lets the base be. Points are world x, y [m].
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from tb_explore.config import Config
from tb_explore.control.explore.blacklist import Blacklist
from tb_explore.control.explore.scoring import (
    can_prune,
    frontier_cost,
    initial_turn,
    interior_flags,
    lower_bound,
)
from tb_explore.control.nav.costmap import Costmap
from tb_explore.control.nav.planner import dense_path, plan_cells
from tb_explore.control.nav.view import Cell, CostmapView
from tb_explore.core.frontier import Frontier, frontier_search
from tb_explore.core.geometry import angle_diff
from tb_explore.core.planning import path_length
from tb_explore.msgs import Pose2D

log = logging.getLogger(__name__)

TURN_POINTS = 40  # first plan cells that decide a candidate's initial turn

# choose() outcomes
OK = "ok"  # a goal is committed
NONE = "none"  # no frontier is left (the world is explored, from here)
BLOCKED = "blocked"  # no passable cell at or near the robot
UNPLANNABLE = "unplannable"  # frontiers, but no A* plan to any


@dataclass
class FrontierGoal:
    """The committed goal."""

    target: tuple[float, float]  # [m] world point the robot drives to (a reached cell)
    centroid: tuple[float, float]  # [m] frontier centroid (faced on arrival)
    cost: float  # last computed goal cost
    path: np.ndarray  # (N, 2) [m] world points, dense, from the robot to the target
    bumps: int = 0  # bumper hits on the way
    kept: bool = False  # the goal before, kept (its target may have moved): the same errand
    tight: bool = False  # chosen on a tight view (see the module docstring)
    interior: bool = False  # its frontier leads only inside obstacles


@dataclass(eq=False)
class Candidate:
    """A frontier considered in one choice."""

    frontier: Frontier
    target: Cell  # local cell of the view
    cost: float
    path: list[Cell] | None = None
    interior: bool = False  # leads only into obstacle-bounded space


class FrontierGoals:
    """Frontier goal choice with commitment and a blacklist (see the module docstring).

    ``costmap`` gives the map signatures, cell conversions and known-cell counts.
    """

    def __init__(self, config: Config, costmap: Costmap) -> None:
        cfg = config.explore
        self.cfg = cfg
        self.lookahead = config.nav.follower.lookahead  # [m] decides a plan's initial turn
        self.costmap = costmap
        self.blacklist = Blacklist(cfg.blacklist_radius, cfg.blacklist_change_cells)
        self.tight_blacklist = Blacklist(cfg.blacklist_radius, cfg.blacklist_change_cells)
        self._tight = False  # the choice under way is on a tight view
        self._normal_reach: tuple[int, int, np.ndarray] | None = None  # r0, c0, reached
        self._retried = False  # the last choice retried a blacklisted frontier
        self.interior_given_up = False  # interior frontiers are not chosen (patience.py)
        self.goal: FrontierGoal | None = None
        self.arrivals: list[tuple[float, float]] = []  # [m] frontier centroids reached
        self.last_frontiers: list[Frontier] = []  # the latest search's (for inspection)

    # ----------------------------------------------------------------- blacklist
    def blacklist_point(
        self, stamp: float, x: float, y: float, why: str, exhausted: bool = False
    ) -> None:
        """Blacklist world point x, y [m] at ``stamp`` [s]; ``why`` is logged. During a
        tight choice, or for a tight goal, on the tight choices' own list."""
        tight = self._tight or (self.goal is not None and self.goal.tight)
        blacklist = self.tight_blacklist if tight else self.blacklist
        blacklist.add(x, y, stamp, self.costmap.signature(x, y), exhausted)
        log.debug("blacklisted (%.2f, %.2f): %s", x, y, why)

    def blacklist_goal(self, stamp: float, why: str, exhausted: bool = False) -> None:
        """Blacklist the committed goal (its target and centroid) and drop it."""
        goal = self.goal
        if goal is None:
            return
        self.blacklist_point(stamp, goal.target[0], goal.target[1], why, exhausted)
        self.blacklist_point(stamp, goal.centroid[0], goal.centroid[1], why, exhausted)
        self.goal = None

    def arrived(self, stamp: float) -> tuple[float, float]:
        """The robot reached the committed goal: drop it and return its frontier's centroid
        [m]. A frontier reached ``max_arrivals_per_goal`` times is exhausted (nothing more
        to see from where the robot can go) until the map around it changes."""
        goal = self.goal
        assert goal is not None
        if not goal.interior:
            self.interior_given_up = False  # new ground: its interiors are worth a look
        self.arrivals.append(goal.centroid)
        near = [
            a
            for a in self.arrivals
            if math.hypot(a[0] - goal.centroid[0], a[1] - goal.centroid[1])
            <= self.cfg.blacklist_radius
        ]
        if len(near) >= self.cfg.max_arrivals_per_goal:
            self.blacklist_goal(stamp, "reached repeatedly, frontier stays", exhausted=True)
            self.arrivals = [a for a in self.arrivals if a not in near]
        self.goal = None
        return goal.centroid

    # ----------------------------------------------------------------- choice
    def choose(
        self,
        view: CostmapView,
        pose: Pose2D,
        stamp: float,
        force: bool,
        radius: float | None = None,
    ) -> str:
        """Search the frontiers of ``view`` from the robot at ``pose`` and (re)choose the
        goal at ``stamp`` [s]; ``force`` ignores the current goal (no commitment). Returns
        ``"ok"`` (``goal`` set), ``"none"``, ``"blocked"`` or ``"unplannable"``. Without a
        reachable frontier the choice is made again on the tight view (module docstring),
        cut to the same ``radius`` [m] around the robot as ``view`` (None: none)."""
        if self.goal is not None and self.goal.tight and view.escaped and not view.tight:
            view = self.costmap.crop(pose, tight=True, radius=radius) or view
        old = self.goal
        kept = old if old is not None and old.tight else None  # a tight goal's commitment
        self._retried = False
        status = self._choose(view, pose, stamp, force)
        normal = self.goal
        # a goal only inside obstacles, or one given up on before, is worth less than a
        # frontier behind a tight door; a sound one competes with it on cost whenever the
        # goal is chosen afresh or a tight goal is held
        weak = normal is not None and (normal.interior or self._retried)
        compete = status == OK and (weak or force or kept is not None)
        if (status in (NONE, UNPLANNABLE) or compete) and not view.tight:
            tight = self.costmap.crop(pose, tight=True, radius=radius)
            frontiers = self.last_frontiers
            self.goal = kept
            # blacklisted tight goals are retried only when the normal view has no sound goal
            retry = status != OK or weak
            if tight is not None and self._choose(tight, pose, stamp, force, retry) == OK:
                goal = self.goal
                assert goal is not None
                wins = weak or self._beats(goal, normal, kept)
                if status != OK or (not goal.interior and wins):
                    return OK
            self.goal = normal if status == OK else None
            self.last_frontiers = frontiers
        return status

    def _beats(
        self, tight: FrontierGoal, normal: FrontierGoal | None, kept: FrontierGoal | None
    ) -> bool:
        """Whether the tight view's goal wins over the normal view's: on cost, and a tight
        goal already held keeps its commitment (the normal one must undercut it by the
        switching margin)."""
        if normal is None:
            return True
        if kept is not None and math.dist(kept.target, tight.target) <= self.cfg.blacklist_radius:
            return not normal.cost < tight.cost - self._switch_margin(tight.cost)
        return tight.cost < normal.cost

    def _choose(
        self, view: CostmapView, pose: Pose2D, stamp: float, force: bool, retry: bool = True
    ) -> str:
        """:meth:`choose` on one view; ``retry``: when only blacklisted frontiers remain,
        retry the oldest."""
        self._tight = view.tight
        try:
            return self._choose_on(view, pose, stamp, force, retry)
        finally:
            self._tight = False

    @property
    def _blacklist(self) -> Blacklist:
        return self.tight_blacklist if self._tight else self.blacklist

    def _choose_on(
        self, view: CostmapView, pose: Pose2D, stamp: float, force: bool, retry: bool
    ) -> str:
        cfg = self.cfg
        self._blacklist.refresh(self.costmap.signature)
        res = view.resolution
        fs = frontier_search(
            view.free,
            view.unknown,
            view.robot,
            max(int(math.ceil(cfg.min_frontier_size / res - 1e-9)), 1),
            passable=view.passable,
            goal_radius=max(int(round(cfg.goal_radius / res)), 1),
        )
        if fs.start is None:
            return BLOCKED
        start = fs.start
        if not view.tight:
            self._normal_reach = (view.r0, view.c0, np.isfinite(fs.distance))
        self.last_frontiers = fs.frontiers
        interior = interior_flags(view, fs.frontiers, cfg)
        cands, skipped = self._candidates(view, pose, fs.frontiers, interior)
        while not cands:
            # Only blacklisted frontiers remain: never give up on them, retry the oldest
            # (frontiers already reached and looked at repeatedly are not retried).
            oldest = self._blacklist.retry_oldest() if skipped and retry else None
            if oldest is None:
                self.goal = None
                return NONE
            log.debug("only blacklisted frontiers left: retrying (%.2f, %.2f)", oldest.x, oldest.y)
            self._retried = True
            cands, skipped = self._candidates(view, pose, fs.frontiers, interior)
        cands.sort(key=lambda k: (k.cost, k.target))
        current = self._current(view, cands) if not force else None
        if current is not None and not self._evaluate(view, start, pose, current):
            current = None
        # With a current goal, a candidate whose cost cannot drop below the switching
        # threshold even on a straight path is not planned: it could never be chosen.
        threshold = math.inf  # [cost] no current goal: plan every candidate
        if current is not None and can_prune(cfg):
            threshold = current.cost - self._switch_margin(current.cost)
        evaluated: list[Candidate] = []
        planned = 0
        for k in cands:
            if planned >= cfg.candidates_planned:
                break
            if k is current:
                evaluated.append(k)
                planned += 1
            elif lower_bound(cfg, k.frontier, k.target, start, res, k.interior) >= threshold:
                planned += 1  # counted as planned: it could only lose to the current goal
            elif self._evaluate(view, start, pose, k):
                evaluated.append(k)
                planned += 1
            else:
                tx, ty = view.to_world(*k.target)
                # retrying it unchanged would fail again: only a map change revives it
                self.blacklist_point(stamp, tx, ty, "no path", exhausted=True)
        if not evaluated and current is None:
            self.goal = None
            return UNPLANNABLE
        best = min(evaluated, key=lambda k: (k.cost, k.target)) if evaluated else current
        assert best is not None
        choice = best
        if (
            current is not None
            and current.path is not None
            and best is not current
            and not best.cost < current.cost - self._switch_margin(current.cost)
        ):
            choice = current
        self._commit(view, choice, keep=choice is current and self.goal is not None)
        return OK

    # ----------------------------------------------------------------- internals
    def _candidates(
        self, view: CostmapView, pose: Pose2D, frontiers: list[Frontier], interior: list[bool]
    ) -> tuple[list[Candidate], int]:
        """The frontiers not blacklisted, with their straight-line costs; and how many were
        skipped. On a tight view only goals the last normal view did not reach count;
        interior frontiers do not once they were given up."""
        cands: list[Candidate] = []
        skipped = 0
        normal = self._normal_reach if self._tight else None
        if normal is not None and (normal[0], normal[1], normal[2].shape) != (
            view.r0,
            view.c0,
            view.shape,
        ):
            normal = None
        for f, inside in zip(frontiers, interior, strict=True):
            tr, tc = f.middle_cell
            if normal is not None and normal[2][tr, tc]:
                continue  # the normal choice had it
            if inside and self.interior_given_up:
                continue
            tx, ty = view.to_world(tr, tc)
            cx, cy = view.to_world(f.centroid[0], f.centroid[1])
            if self._blacklist.contains(tx, ty) or self._blacklist.contains(cx, cy):
                skipped += 1
                continue
            turn = angle_diff(math.atan2(ty - pose.y, tx - pose.x), pose.theta)
            cost = frontier_cost(
                self.cfg, f, view.resolution, f.middle_distance * view.resolution, turn, inside
            )
            cands.append(Candidate(f, (tr, tc), cost, interior=inside))
        return cands, skipped

    def _current(self, view: CostmapView, cands: list[Candidate]) -> Candidate | None:
        """The candidate of the committed goal's frontier, if it still exists."""
        goal = self.goal
        if goal is None:
            return None
        current = None
        best_d = (self.cfg.goal_radius + self.cfg.goal_match) / view.resolution
        gr, gc = self.costmap.cell(*goal.target)
        for k in cands:
            cells = k.frontier.cells
            d = np.hypot(cells[:, 0] + view.r0 - gr, cells[:, 1] + view.c0 - gc).min()
            if d <= best_d:
                best_d = d
                current = k
        return current

    def _evaluate(self, view: CostmapView, start: Cell, pose: Pose2D, cand: Candidate) -> bool:
        """Plan A* to a candidate; update its cost from the real path. False: unreachable."""
        path = plan_cells(view, start, cand.target)
        if path is None:
            return False
        cand.path = path
        pts = np.array([view.to_world(r, c) for r, c in path[:TURN_POINTS]])
        turn = initial_turn(pose, pts, self.lookahead) if len(pts) > 1 else 0.0
        cand.cost = frontier_cost(
            self.cfg,
            cand.frontier,
            view.resolution,
            path_length(path) * view.resolution,
            turn,
            cand.interior,
        )
        return True

    def _switch_margin(self, cost: float) -> float:
        """How much cheaper than a current goal of ``cost`` a new one must be to take over."""
        return (1.0 - self.cfg.commit_ratio) * abs(cost) + self.cfg.switch_margin

    def _commit(self, view: CostmapView, cand: Candidate, keep: bool) -> None:
        assert cand.path is not None
        target = view.to_world(*cand.target)
        centroid = view.to_world(cand.frontier.centroid[0], cand.frontier.centroid[1])
        path = dense_path(view, cand.path)
        old = self.goal
        kept = keep and old is not None
        if kept:
            assert old is not None
            bumps = old.bumps
        else:
            bumps = 0
            if old is not None and math.dist(old.target, target) <= self.cfg.blacklist_radius:
                bumps = old.bumps  # chosen again after a bump: the same way, the same hits
            log.debug(
                "goal (%.2f, %.2f) frontier %d cells%s, cost %.2f",
                target[0],
                target[1],
                cand.frontier.size,
                " (interior)" if cand.interior else "",
                cand.cost,
            )
        self.goal = FrontierGoal(
            target=target,
            centroid=centroid,
            cost=cand.cost,
            path=path,
            bumps=bumps,
            kept=kept,
            tight=view.tight,
            interior=cand.interior,
        )
