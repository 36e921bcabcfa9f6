"""The navigation layer's settings, read from the run's configuration.

The navigator's sections are ``config.nav.*`` (costmap, planner, follower, recovery, goal),
with the robot's radius and speed caps (``config.limits``) and the mapper's occupancy
thresholds (``config.mapper``), so a user's Navigator and the frontier strategy's behave the
same.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

from tb_explore.config import Config
from tb_explore.control.nav.costmap import Costmap
from tb_explore.control.nav.follower import FollowerParams
from tb_explore.control.nav.layers import Layer
from tb_explore.control.nav.recovery import RecoveryParams


def costmap_from_config(cfg: Config, layers: Iterable[Layer] = ()) -> Costmap:
    """An empty costmap with the configuration's layers (thresholds, memory, bump marks,
    inflation), then a user's ``layers`` before the inflation."""
    return Costmap(cfg, layers=layers)


def follower_params(cfg: Config) -> FollowerParams:
    """The path follower's settings (angles converted from degrees to radians)."""
    fc, lim = cfg.nav.follower, cfg.limits
    return FollowerParams(
        max_linear=lim.max_linear,
        max_angular=lim.max_angular,
        robot_radius=lim.robot_radius,
        lookahead=fc.lookahead,
        turn_in_place=math.radians(fc.turn_in_place_deg),
        face_tolerance=math.radians(cfg.nav.goal.face_tolerance_deg),
        contact_turn_timeout=fc.contact_turn_timeout,
        arc_check_time=fc.arc_check_time,
        arc_clearance=fc.arc_clearance,
        passage_speed=lim.slow_linear,
    )


def recovery_params(cfg: Config) -> RecoveryParams:
    """The recovery behaviours' settings (angles converted from degrees to radians)."""
    fc, lim = cfg.nav.recovery, cfg.limits
    return RecoveryParams(
        robot_radius=lim.robot_radius,
        max_angular=lim.max_angular,
        backoff_distance=fc.backoff_distance,
        backoff_speed=fc.backoff_speed,
        backoff_timeout=fc.backoff_timeout,
        bump_turn=math.radians(fc.bump_turn_deg),
        recovery_turn=math.radians(fc.recovery_turn_deg),
        stuck_timeout=fc.stuck_timeout,
        stuck_distance=fc.stuck_distance,
        stuck_rotation=fc.stuck_rotation,
        watchdog_timeout=fc.watchdog_timeout,
        watchdog_distance=fc.watchdog_distance,
    )
