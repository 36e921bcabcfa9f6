"""A Gymnasium loop on tb_explore/Explore-v0: a scripted policy, or random actions.

Run it:  python examples/gym_random_policy.py --time-limit 60 [--random] [--seed 3]

The scripted policy drives forward while the scan ahead is clear and no bumper is pressed,
else turns on the spot towards the side with more room. The governor caps every action.
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import tb_explore.envs  # noqa: F401  (registers tb_explore/Explore-v0)


def scripted(obs: dict[str, np.ndarray], v_max: float, w_max: float) -> np.ndarray:
    """Forward when the middle third of the scan is clear, else turn towards more room."""
    scan = obs["scan"]  # [m], 0 where a beam has no return; index 0 is the robot's right
    third = len(scan) // 3
    ahead = scan[third : 2 * third]
    blocked = obs["bumpers"].any() or np.any((ahead > 0) & (ahead < 0.8))
    if not blocked:
        return np.array([v_max, 0.0], np.float32)
    left, right = scan[2 * third :].mean(), scan[:third].mean()
    return np.array([0.0, w_max if left >= right else -w_max], np.float32)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", default="practice")
    ap.add_argument("--time-limit", type=float, default=60.0, help="[s] simulated")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--random", action="store_true", help="random actions instead")
    args = ap.parse_args()

    env = gym.make("tb_explore/Explore-v0", world=args.world, time_limit=args.time_limit)
    env.action_space.seed(args.seed)
    v_max, w_max = env.action_space.high
    obs, info = env.reset(seed=args.seed)
    episode_return, done = 0.0, False
    while not done:
        action = env.action_space.sample() if args.random else scripted(obs, v_max, w_max)
        obs, reward, terminated, truncated, info = env.step(action)
        episode_return += reward
        done = terminated or truncated
    summary = info["summary"]
    print(
        f"return {episode_return:.2f} m2, coverage {info['coverage']:.1%}, "
        f"stop {summary['stop_reason']} at {summary['sim_time_s']} s, "
        f"{summary['bumper_events']} bumps, {summary['distance_m']} m driven"
    )
    env.close()


if __name__ == "__main__":
    main()
