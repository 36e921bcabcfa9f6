"""Exploration goals (the explore_lite half): frontiers -> a goal to drive to, or done.

:class:`FrontierGoals` chooses and commits to frontier goals on a navigation costmap view;
:mod:`.scoring` holds the goal cost and the obstacle-interior test; :class:`Blacklist` the
points not to go to until the map around them changes; :func:`unreachable_frontiers` what is
left that the robot cannot get to.
"""

from tb_explore.control.explore.blacklist import Blacklist, BlacklistEntry
from tb_explore.control.explore.goals import (
    BLOCKED,
    NONE,
    OK,
    UNPLANNABLE,
    Candidate,
    FrontierGoal,
    FrontierGoals,
)
from tb_explore.control.explore.leftover import Leftover, unreachable_frontiers
from tb_explore.control.explore.scoring import (
    can_prune,
    frontier_cost,
    initial_turn,
    interior_flags,
    lower_bound,
)

__all__ = [
    "BLOCKED",
    "NONE",
    "OK",
    "UNPLANNABLE",
    "Blacklist",
    "BlacklistEntry",
    "Candidate",
    "FrontierGoal",
    "FrontierGoals",
    "Leftover",
    "can_prune",
    "frontier_cost",
    "initial_turn",
    "interior_flags",
    "lower_bound",
    "unreachable_frontiers",
]
