"""Gymnasium environments (the optional ``gym`` extra): ``tb_explore/Explore-v0``.

``register_envs()`` adds the environment to Gymnasium's registry; importing this package
calls it, so ``gymnasium.make("tb_explore.envs:tb_explore/Explore-v0")`` works with no
import of its own. ``ExploreEnv`` is loaded on first use (it pulls in the simulator).

The registration's ``max_episode_steps`` is the default time limit's step count (900 s at
10 Hz: 9,000), and ``gym.make`` wraps the environment in ``EpisodeSummary`` outside
Gymnasium's ``TimeLimit``, so the step a ``TimeLimit`` truncates carries ``info["summary"]``.
"""

from __future__ import annotations

import importlib.util
from typing import Any

ENV_ID = "tb_explore/Explore-v0"
ENTRY_POINT = "tb_explore.envs.explore:ExploreEnv"

__all__ = ["ENV_ID", "ExploreEnv", "default_max_episode_steps", "register_envs"]


def default_max_episode_steps() -> int:
    """Steps of an episode at the default config's time limit (``run.time_limit`` x
    ``sim.control_hz``): the registration's ``max_episode_steps``."""
    from tb_explore.config import Config

    cfg = Config()
    return int(round(cfg.run.time_limit * cfg.sim.control_hz))


def register_envs() -> bool:
    """Register ``tb_explore/Explore-v0`` with Gymnasium; safe to call any number of times.

    Returns True when the environment is in Gymnasium's registry afterwards, False when
    Gymnasium is not installed (nothing happens then).
    """
    if importlib.util.find_spec("gymnasium") is None:
        return False
    from gymnasium.envs.registration import WrapperSpec, register, registry

    from tb_explore.envs.summary import WRAPPER_ENTRY_POINT

    if ENV_ID not in registry:
        register(
            id=ENV_ID,
            entry_point=ENTRY_POINT,
            nondeterministic=False,
            max_episode_steps=default_max_episode_steps(),
            additional_wrappers=(WrapperSpec("EpisodeSummary", WRAPPER_ENTRY_POINT, {}),),
        )
    return True


def __getattr__(name: str) -> Any:
    if name == "ExploreEnv":
        from tb_explore.envs.explore import ExploreEnv

        return ExploreEnv
    raise AttributeError(f"module 'tb_explore.envs' has no attribute '{name}'")


register_envs()
