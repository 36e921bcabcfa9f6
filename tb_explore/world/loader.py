"""The one entry point for a user's ``--world``: an SDF world or a floor plan (map yaml)."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from tb_explore.world.floorplan import DEFAULT_WALL_HEIGHT, load_floorplan
from tb_explore.world.model import World
from tb_explore.world.sdf import load_world

FLOORPLAN_SUFFIXES = (".yaml", ".yml")


def is_floorplan(path_or_name: str | os.PathLike[str]) -> bool:
    """True when the world names a map_server yaml (a floor plan) rather than an SDF world."""
    return Path(str(path_or_name).strip()).suffix.lower() in FLOORPLAN_SUFFIXES


def load(
    path_or_name: str | os.PathLike[str],
    model_path: Sequence[str] | None = None,
    wall_height: float | None = None,
) -> World:
    """Load a world: a map_server yaml (``.yaml``/``.yml``) as a floor plan with walls
    ``wall_height`` [m] tall (None: the config default), anything else as an SDF file or
    bundled world name (``model_path``: folders for ``model://`` URIs). One-line WorldError
    for anything that cannot be read."""
    if is_floorplan(path_or_name):
        height = DEFAULT_WALL_HEIGHT if wall_height is None else wall_height
        return load_floorplan(str(path_or_name).strip(), wall_height=height)
    return load_world(path_or_name, model_path)
