"""A right-hand wall follower: the smallest useful exploration strategy.

Run it:  python -m tb_explore --world practice --strategy examples/wall_follower.py:WallFollower
Tune it: --param distance=0.5 --param speed=0.2
"""

from __future__ import annotations

import math

import numpy as np

from tb_explore import BumperState, Observation, StrategyContext, Twist


class WallFollower:
    """Keeps a wall on its right at ``distance`` [m]; turns left when the way ahead closes."""

    name = "wall-follower"

    def __init__(self, ctx: StrategyContext) -> None:
        self.distance = float(ctx.params.get("distance", 0.6))  # [m] wall to the camera
        self.speed = float(ctx.params.get("speed", 0.2))  # [m/s] cruising speed
        self.turn_rate = ctx.limits.max_angular  # [rad/s]
        self.rng = ctx.rng
        self.state = "search"
        self._backoff_until = -math.inf  # [s] simulated time

    def step(self, obs: Observation) -> Twist:
        """One 10 Hz tick: back off after a bump, else steer on the scan."""
        if any(e.state == BumperState.PRESSED for e in obs.bumper_events):
            self._backoff_until = obs.stamp + 1.0
        if obs.stamp < self._backoff_until:
            self.state = "backoff"
            return Twist.from_vw(-0.1, 0.4)
        if obs.scan is None:
            return Twist()
        ranges = np.asarray(obs.scan.ranges, dtype=np.float64)
        n = len(ranges)
        # ranges[0] is the robot's right, ranges[-1] its left; NaN: no return (too near or far)
        right = np.nanmin(ranges[: n // 5]) if np.isfinite(ranges[: n // 5]).any() else math.inf
        ahead_beams = ranges[2 * n // 5 : 3 * n // 5]
        finite = ahead_beams[np.isfinite(ahead_beams)]
        ahead = float(finite.min()) if finite.size else math.inf
        # a front with too few returns is either open space or a wall inside the 0.45 m dead zone
        blind = finite.size < 0.2 * ahead_beams.size
        if ahead < self.distance + 0.2 or (blind and right < self.distance):
            self.state = "turn"
            return Twist.from_vw(0.0, self.turn_rate)
        if right == math.inf:
            self.state = "search"
            return Twist.from_vw(self.speed, -0.3)
        self.state = "follow"
        error = right - self.distance  # [m] > 0: too far from the wall, steer right
        w = float(np.clip(-1.5 * error, -self.turn_rate, self.turn_rate))
        return Twist.from_vw(self.speed, w)
