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
