"""What a strategy is given when the run builds it: the :class:`StrategyContext`.

What a strategy must provide and may report is :mod:`tb_explore.contract`. The speed
governor caps every command afterwards, so a strategy cannot break the contest's speed rules.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from tb_explore.config import Config, LimitsConfig
from tb_explore.control.base import DEFAULT_CAMERA_OFFSET
from tb_explore.msgs import Pose2D

if TYPE_CHECKING:  # the navigation layer is imported only when a strategy asks for it
    from tb_explore.control.nav import Navigator


@dataclass(frozen=True, eq=False)
class StrategyContext:
    """What a strategy is given when the run builds it.

    ``rng`` is the run's only source of randomness (seeded from the run's seed: same seed,
    same run); ``params`` holds the user's own parameters (``--param KEY=VALUE`` and the
    config file's ``strategy_params:`` mapping); ``config`` is the run's whole
    configuration and ``limits`` its speed caps (``config.limits``).
    """

    rng: np.random.Generator
    params: dict[str, Any]
    config: Config
    seed: int = 0
    camera_offset: Pose2D = DEFAULT_CAMERA_OFFSET  # static tf base_footprint -> camera
    logger: logging.Logger = field(default_factory=lambda: logging.getLogger("tb_explore.user"))

    @property
    def limits(self) -> LimitsConfig:
        """The contest's speed caps the governor enforces (``config.limits``)."""
        return self.config.limits

    @property
    def control_period(self) -> float:
        """[s] simulated time between two ``step`` calls (1 / ``config.sim.control_hz``)."""
        return 1.0 / self.config.sim.control_hz

    def navigator(self) -> Navigator:
        """A new :class:`~tb_explore.control.nav.Navigator` bound to this run: the costmap,
        planner, path follower and recovery behaviours the frontier strategy uses."""
        from tb_explore.control.nav import Navigator

        return Navigator.from_context(self)

    @classmethod
    def create(
        cls,
        config: Config | None = None,
        seed: int = 0,
        params: dict[str, Any] | None = None,
        camera_offset: Pose2D = DEFAULT_CAMERA_OFFSET,
    ) -> StrategyContext:
        """A context outside a run (for tests and notebooks): rng seeded from ``seed``."""
        return cls(
            rng=np.random.default_rng(seed),
            params=dict(params or {}),
            config=config or Config(),
            seed=seed,
            camera_offset=camera_offset,
        )
