"""``EpisodeSummary``: the run's summary on the last step when a wrapper ends the episode.

Gymnasium's ``TimeLimit`` sets ``truncated`` after ``ExploreEnv.step`` has returned, so the
environment cannot know that step was the last. This wrapper sits outside ``TimeLimit``
(``gym.make`` applies it so, from the registered spec's ``additional_wrappers``): on a step
that ends the episode without a summary it calls ``ExploreEnv.end_episode()`` and puts the
result in ``info["summary"]``. Wrapping an environment by hand, put it outermost:
``EpisodeSummary(TimeLimit(ExploreEnv(...), 600))``.
"""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
from gymnasium.utils import RecordConstructorArgs

WRAPPER_ENTRY_POINT = "tb_explore.envs.summary:EpisodeSummary"


class EpisodeSummary(gym.Wrapper, RecordConstructorArgs):
    """Add ``info["summary"]`` to the step that an inner wrapper truncates or terminates.

    Steps that end with the environment's own summary, and steps that do not end the
    episode, pass through unchanged. Made through ``gym.make`` with the registered
    ``max_episode_steps``, it warns when the environment's time limit is longer (the
    ``TimeLimit`` then ends every episode first).
    """

    def __init__(self, env: gym.Env) -> None:
        RecordConstructorArgs.__init__(self)
        gym.Wrapper.__init__(self, env)
        if not hasattr(env.unwrapped, "end_episode"):
            raise TypeError(f"EpisodeSummary wraps ExploreEnv, not {type(env.unwrapped).__name__}")
        from tb_explore.envs import default_max_episode_steps

        limit = getattr(env.spec, "max_episode_steps", None)
        own = int(getattr(env.unwrapped, "max_steps", 0))
        if limit == default_max_episode_steps() and own > limit:  # the registered limit
            gym.logger.warn(
                f"time_limit {env.unwrapped.time_limit:g} s ({own} steps) is longer than "
                f"max_episode_steps={limit}: "
                f"TimeLimit ends episodes at step {limit}; pass max_episode_steps={own} "
                "(or -1) to gym.make for the longer limit"
            )

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step the inner environment; fetch the summary if an inner wrapper ended it."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        if (terminated or truncated) and "summary" not in info:
            info = {**info, "summary": self.env.unwrapped.end_episode()}
        return obs, reward, terminated, truncated, info


__all__ = ["WRAPPER_ENTRY_POINT", "EpisodeSummary"]
