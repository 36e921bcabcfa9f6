"""tb_explore: autonomous exploration of unknown indoor worlds with a simulated TurtleBot 2.

The public surface is what ``__all__`` lists: the messages a strategy sees and sends (ROS
field names and units, REP-103 frames), the strategy context, and ``run``. Write a strategy
as a class built with a ``StrategyContext`` whose ``step(obs: Observation) -> Twist`` is called
at 10 Hz; run it with ``tb_explore.run(world, "my_file.py:MyStrategy")`` or
``python -m tb_explore --world W --strategy my_file.py:MyStrategy``.
"""

from tb_explore.api import RunResult, run
from tb_explore.control.base import Observation
from tb_explore.msgs import (
    Bumper,
    BumperEvent,
    BumperState,
    LaserScan,
    OccupancyGrid,
    Odometry,
    Pose2D,
    Twist,
    Vector3,
)
from tb_explore.strategy import StrategyContext

__version__ = "0.1.0"

__all__ = [
    "Bumper",
    "BumperEvent",
    "BumperState",
    "LaserScan",
    "Observation",
    "OccupancyGrid",
    "Odometry",
    "Pose2D",
    "RunResult",
    "StrategyContext",
    "Twist",
    "Vector3",
    "run",
]


def _register_gym_envs() -> None:
    """Register ``tb_explore/Explore-v0`` with Gymnasium when it is installed."""
    import importlib.util

    if importlib.util.find_spec("gymnasium") is None:
        return
    try:
        from tb_explore.envs import register_envs
    except ImportError:  # the environment module is not part of this build
        return
    register_envs()


_register_gym_envs()
