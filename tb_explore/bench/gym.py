"""Benchmark the Gymnasium environment: env steps per wall second with a random policy.

``tools/bench_gym [--world practice] [--steps 2000] [--seed 0] [--map] [--json]``

Actions are drawn uniformly from the action space beforehand (the policy costs nothing); an
episode that ends is reset and the reset's wall time is counted apart; one more reset at
the end shows the cost of a warm one (a new simulator and session). Steps per CPU second
(this process's own time) is printed too: on a shared machine it is the idle-core rate.
"""

from __future__ import annotations

import argparse
import json
import sys
import time


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print its figures; the exit code."""
    ap = argparse.ArgumentParser(prog="bench_gym", description=__doc__.splitlines()[0])
    ap.add_argument("--world", default="practice", help="bundled world name or SDF file")
    ap.add_argument("--steps", type=int, default=2000, help="env steps to time (default 2000)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--map", action="store_true", help="include the robot's map in observations")
    ap.add_argument("--json", action="store_true", help="print one JSON line")
    args = ap.parse_args(argv)
    if args.steps < 1:
        print("tools/bench_gym: --steps must be at least 1", file=sys.stderr)
        return 2
    try:
        import gymnasium as gym
        import numpy as np

        from tb_explore.envs import ENV_ID, register_envs
        from tb_explore.errors import TbExploreError
    except ImportError as exc:
        print(f"tools/bench_gym: {exc} (pip install 'tb_explore[gym]')", file=sys.stderr)
        return 2
    register_envs()
    try:
        env = gym.make(ENV_ID, world=args.world, include_map=args.map)
    except (TbExploreError, ValueError) as exc:
        print(f"tools/bench_gym: {exc}", file=sys.stderr)
        return 2
    space = env.action_space
    rng = np.random.default_rng(args.seed)
    actions = rng.uniform(space.low, space.high, (args.steps, 2)).astype(np.float32)
    t0 = time.perf_counter()
    env.reset(seed=args.seed)
    reset_time = time.perf_counter() - t0
    resets = 1
    step_time = 0.0
    step_cpu = 0.0
    for a in actions:
        t0, c0 = time.perf_counter(), time.process_time()
        _, _, terminated, truncated, _ = env.step(a)
        step_time += time.perf_counter() - t0
        step_cpu += time.process_time() - c0
        if terminated or truncated:
            t0 = time.perf_counter()
            env.reset()
            reset_time += time.perf_counter() - t0
            resets += 1
    t0 = time.perf_counter()
    env.reset(seed=args.seed)  # warm: the first reset also loads and compiles the kernels
    warm_reset = time.perf_counter() - t0
    env.close()
    out = {
        "world": args.world,
        "steps": args.steps,
        "steps_per_s": round(args.steps / step_time, 1),
        "step_ms": round(1e3 * step_time / args.steps, 3),
        # steps per second of this process's own CPU time: the rate on an idle core
        "steps_per_cpu_s": round(args.steps / step_cpu, 1) if step_cpu > 0 else None,
        "resets": resets,
        "reset_ms": round(1e3 * reset_time / resets, 1),
        "warm_reset_ms": round(1e3 * warm_reset, 1),
        "include_map": args.map,
    }
    if args.json:
        print(json.dumps(out))
    else:
        print(
            f"{out['world']}: {out['steps_per_s']} env steps/s ({out['step_ms']} ms/step over "
            f"{args.steps} steps; {out['steps_per_cpu_s']} per CPU second), "
            f"reset {out['reset_ms']} ms (x{resets}, the first one included), "
            f"a warm reset {out['warm_reset_ms']} ms"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
