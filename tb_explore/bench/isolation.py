"""What running the strategy in its own process costs: the same command with and without
``--isolate``.

Runs ``python -m tb_explore --world W --strategy S --time-limit T --quiet`` in-process and
isolated, alternating (the machine's load then hits both alike), ``--repeat`` times each,
and prints one line per variant (every wall time, the median and the fastest) and the
ratio of the medians, with whether every isolated run's trajectory.csv equals the
in-process one byte for byte. The wall time is the whole command's: the strategy's process
start, its imports and the per-tick round trips are all in it. A short warm-up run goes
first (numba's cache, file caches).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGET_RATIO = 1.10  # isolated / in-process wall time, at most (issue 29)


def timed_command(args: list[str], out: Path) -> float:
    """Wall time [s] of one ``python -m tb_explore`` command writing into ``out``."""
    t0 = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-m", "tb_explore", *args, "--quiet", "--out", str(out)],
        capture_output=True,
        text=True,
    )
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"bench_isolation: the run failed: {done.stderr.strip()}")
    return wall


def describe(name: str, walls: list[float]) -> str:
    """One line: every wall time, the median and the fastest."""
    each = " ".join(f"{w:.1f}" for w in walls)
    return (
        f"{name:<10} median {statistics.median(walls):6.2f} s, fastest {min(walls):6.2f} s ({each})"
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="bench_isolation", description=__doc__.splitlines()[0])
    p.add_argument("--world", default="practice")
    p.add_argument("--strategy", default="frontier")
    p.add_argument("--time", type=float, default=900.0, help="simulated seconds")
    p.add_argument("--repeat", type=int, default=3, help="runs of each variant")
    args = p.parse_args(argv)
    run = ["--world", args.world, "--strategy", args.strategy, "--time-limit", f"{args.time:g}"]
    walls: dict[str, list[float]] = {"in-process": [], "isolated": []}
    same = True
    with tempfile.TemporaryDirectory() as tmp:
        warm = ["--world", args.world, "--strategy", args.strategy, "--time-limit", "5"]
        timed_command([*warm, "--isolate"], Path(tmp) / "warm")
        for i in range(max(1, args.repeat)):
            order = ("in-process", "isolated") if i % 2 == 0 else ("isolated", "in-process")
            for name in order:
                out = Path(tmp) / f"{name}{i}"
                walls[name].append(timed_command(run + ["--isolate"] * (name == "isolated"), out))
            ref = (Path(tmp) / f"in-process{i}" / "trajectory.csv").read_bytes()
            same &= (Path(tmp) / f"isolated{i}" / "trajectory.csv").read_bytes() == ref
    label = f"{args.world} {args.strategy} {args.time:g} s"
    for name, values in walls.items():
        print(f"bench_isolation {label} | {describe(name, values)}")
    ratio = statistics.median(walls["isolated"]) / statistics.median(walls["in-process"])
    verdict = "ok" if ratio <= TARGET_RATIO else f"over the {TARGET_RATIO:g} target"
    print(
        f"bench_isolation {label} | isolated / in-process {ratio:.3f} (medians; {verdict})"
        f" | same trajectory.csv: {same}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
