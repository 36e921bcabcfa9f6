"""Gymnasium environments (the optional ``gym`` extra): ``tb_explore/Explore-v0``.

``register_envs()`` adds the environment to Gymnasium's registry; importing this package
calls it, so ``gymnasium.make("tb_explore.envs:tb_explore/Explore-v0")`` works with no
import of its own. ``ExploreEnv`` is loaded on first use (it pulls in the simulator).
"""

from __future__ import annotations

import importlib.util
from typing import Any

ENV_ID = "tb_explore/Explore-v0"
ENTRY_POINT = "tb_explore.envs.explore:ExploreEnv"

__all__ = ["ENV_ID", "ExploreEnv", "register_envs"]


def register_envs() -> bool:
    """Register ``tb_explore/Explore-v0`` with Gymnasium; safe to call any number of times.

    Returns True when the environment is in Gymnasium's registry afterwards, False when
    Gymnasium is not installed (nothing happens then).
    """
    if importlib.util.find_spec("gymnasium") is None:
        return False
    from gymnasium.envs.registration import register, registry

    if ENV_ID not in registry:
        register(id=ENV_ID, entry_point=ENTRY_POINT, nondeterministic=False)
    return True


def __getattr__(name: str) -> Any:
    if name == "ExploreEnv":
        from tb_explore.envs.explore import ExploreEnv

        return ExploreEnv
    raise AttributeError(f"module 'tb_explore.envs' has no attribute '{name}'")


register_envs()
