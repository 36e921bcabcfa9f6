"""``tools/bench_sensors``: the cost of one scan and one physics step against the raw work."""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

SENSOR_TARGET = 1.2  # acceptable tb_explore / raw ratio of the sensor bench
SENSOR_CMD = (0.2, 0.3)  # (v [m/s], w [rad/s]) driven while stepping


def sensor_costs(world_name: str, scans: int = 10, steps: int = 96, rounds: int = 30) -> dict:
    """The cost of one scan and one physics step against the raw PyBullet work inside them.

    "scan" is ``Simulation.scan_now`` (band render through the culler, depth image,
    LaserScan); its raw part is the time inside the render calls (``cull_stats.raw_render``),
    and "whole scene" the render time of a simulation without render shortcuts, what a plain
    loop drawing every body pays. "step" is one physics step inside ``Simulation.advance``
    (bumper and odometry sampling included, scans switched off); its raw part is the
    simulation's own physics timer. Measurements alternate in short rounds; times are
    medians and ratios the medians of the per-round ratios (the machine's load changes
    between rounds). Public simulation methods only.
    """
    import dataclasses
    import statistics

    from tb_explore.config import Config
    from tb_explore.msgs import Twist
    from tb_explore.sim.culling import Shortcuts
    from tb_explore.sim.simulation import Simulation
    from tb_explore.world.loader import load

    world = load(world_name)
    cfg = Config()
    # scans off for the step measurement (only the one at t = 0)
    no_scan = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, scan_hz=1e-6))
    sims = [
        Simulation(world, cfg),
        Simulation(world, no_scan),
        Simulation(world, cfg, shortcuts=Shortcuts.none()),  # every body drawn
    ]
    sim, sim_steps, whole = sims
    ours_scan, raw_scan, whole_scan, ours_step, raw_step = [], [], [], [], []
    n_steps = max(24, steps - steps % 24)
    clock = time.perf_counter
    try:
        bodies = len(sim.built.bodies)
        for _ in range(rounds):
            raw0 = sim.cull_stats.raw_render if sim.cull_stats else sim.timings()["rendering"]
            t0 = clock()
            for _ in range(scans):
                sim.scan_now()
            ours_scan.append((clock() - t0) / scans)
            raw1 = sim.cull_stats.raw_render if sim.cull_stats else sim.timings()["rendering"]
            raw_scan.append((raw1 - raw0) / scans)
            r0 = whole.timings()["rendering"]
            for _ in range(scans):
                whole.scan_now()
            whole_scan.append((whole.timings()["rendering"] - r0) / scans)
            p0 = sim_steps.timings()["physics"]
            t0 = clock()
            for _ in range(n_steps // 24):
                sim_steps.apply(Twist.from_vw(*SENSOR_CMD))
                sim_steps.advance(0.1)
            ours_step.append((clock() - t0) / n_steps)
            raw_step.append((sim_steps.timings()["physics"] - p0) / n_steps)
    finally:
        for s in sims:
            s.close()

    def ratio(a: list[float], b: list[float]) -> float:
        return statistics.median(x / y for x, y in zip(a, b, strict=True) if y > 0)

    res: dict[str, Any] = {
        "world": world.name,
        "bodies": bodies,
        "scan_ms": 1e3 * statistics.median(ours_scan),
        "bare_scan_ms": 1e3 * statistics.median(raw_scan),
        "bare_whole_scene_scan_ms": 1e3 * statistics.median(whole_scan),
        "step_us": 1e6 * statistics.median(ours_step),
        "bare_step_us": 1e6 * statistics.median(raw_step),
        # medians of the paired per-round ratios: robust to load changing between rounds
        "scan_ratio": ratio(ours_scan, raw_scan),
        "scan_ratio_vs_whole_scene": ratio(ours_scan, whole_scan),
        "step_ratio": ratio(ours_step, raw_step),
        "target_ratio": SENSOR_TARGET,
    }
    res["ok"] = (
        res["scan_ratio_vs_whole_scene"] <= SENSOR_TARGET and res["step_ratio"] <= SENSOR_TARGET
    )
    return res


def format_sensor_costs(res: dict[str, Any], rounds: int) -> str:
    """The sensor bench's figures as a plain-text table."""
    return "\n".join(
        [
            f"world {res['world']} ({res['bodies']} bodies), medians of {rounds} rounds",
            f"{'':22}{'tb_explore':>12}{'raw':>12}{'ratio':>8}",
            f"{'scan (640x10 + conv)':22}{res['scan_ms']:>10.3f}ms{res['bare_scan_ms']:>10.3f}ms"
            f"{res['scan_ratio']:>8.2f}",
            f"{'  vs whole scene':22}{res['scan_ms']:>10.3f}ms"
            f"{res['bare_whole_scene_scan_ms']:>10.3f}ms{res['scan_ratio_vs_whole_scene']:>8.2f}",
            f"{'physics step':22}{res['step_us']:>10.1f}us{res['bare_step_us']:>10.1f}us"
            f"{res['step_ratio']:>8.2f}",
            f"target: scan vs whole scene and step ratios <= {SENSOR_TARGET}: "
            f"{'met' if res['ok'] else 'NOT met'} (the first scan ratio is the culling's own cost)",
        ]
    )


def sensors_main(argv: list[str] | None = None) -> int:
    """Entry point of ``tools/bench_sensors``; returns the exit code."""
    from tb_explore.errors import TbExploreError

    ap = argparse.ArgumentParser(
        prog="bench_sensors", description=sensor_costs.__doc__.split("\n")[0]
    )
    ap.add_argument("world", nargs="?", default="practice", help="world file or bundled name")
    ap.add_argument("--scans", type=int, default=10, help="scans per round")
    ap.add_argument("--steps", type=int, default=96, help="physics steps per round")
    ap.add_argument("--rounds", type=int, default=30, help="alternating measurement rounds")
    ap.add_argument("--json", action="store_true", help="print the results as JSON only")
    args = ap.parse_args(argv)
    if min(args.scans, args.steps, args.rounds) < 1:
        print("bench_sensors: --scans, --steps and --rounds must be at least 1", file=sys.stderr)
        return 2
    try:
        res = sensor_costs(args.world, args.scans, args.steps, args.rounds)
    except TbExploreError as exc:
        print(f"bench_sensors: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(res, indent=2) if args.json else format_sensor_costs(res, args.rounds))
    return 0


if __name__ == "__main__":
    sys.exit(sensors_main())
