"""Errors a user can fix. The CLI prints them on one line and exits with code 2."""

from __future__ import annotations


class TbExploreError(Exception):
    """Base class of every error caused by bad input (not by a bug)."""


class WorldError(TbExploreError):
    """A world file is missing, is not SDF, or has an element that cannot be read."""


class ConfigError(TbExploreError):
    """A configuration key is unknown or a value is invalid."""


class StartPoseError(TbExploreError):
    """The requested start pose is inside an obstacle or outside the world."""


class StrategyError(TbExploreError):
    """A strategy cannot be found or built, or breaks its contract (``step`` must return a
    ``Twist``). Failures inside a running strategy's own code are not this: they end the run
    with ``stop_reason: strategy_error`` and the user's traceback."""
