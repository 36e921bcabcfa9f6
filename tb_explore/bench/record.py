"""What recording a bag and the live view cost: the same run without and with each.


Runs the trial plainly, then with a ``BagRecorder``, then with an off-screen ``LiveView``
at its default refresh (drawing as it would into a window), and prints one line per run:
wall time, extra wall time against the plain run, and the observer's own measured time
(the recorder's conversion and writing, the view's drawing) as a share of that run's wall
time. The machine's load moves the wall times; the observer's own share is the steadier
figure. A short warm-up run goes first (the first run in a process also compiles the
kernels); ``--repeat`` runs each variant N times, interleaved, and keeps the fastest of each.
Each run's trajectory is checked to equal the plain run's (observers only watch).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from tb_explore.config import Config
from tb_explore.trial.job import simulate


def timed_run(world: str, limit: float, observers: list) -> tuple[float, list]:
    """Wall time [s] and trajectory rows of one frontier run (seed 0)."""
    t0 = time.perf_counter()
    record = simulate(world, Config(), "frontier", time_limit=limit, observers=observers)
    return time.perf_counter() - t0, record.rows


def extra(wall: float, plain: float) -> str:
    """The extra wall time against the plain run, in percent."""
    return f"{100.0 * (wall / plain - 1.0):+5.1f}%"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="bench_record", description=__doc__.splitlines()[0])
    p.add_argument("--world", default="maze.sdf")
    p.add_argument("--time", type=float, default=900.0, help="simulated seconds")
    p.add_argument("--no-view", action="store_true", help="skip the live view run")
    p.add_argument("--repeat", type=int, default=1, help="runs of each variant (fastest kept)")
    args = p.parse_args(argv)
    from tb_explore.record import BagRecorder
    from tb_explore.viz.live import LiveView

    label = f"{args.world} frontier {args.time:g} s"
    timed_run(args.world, 5.0, [])  # warm-up: imports, compiled kernels, file caches
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / "run.mcap"
        best: dict[str, tuple[float, list, object, float]] = {}  # wall, rows, observer, MB
        for _ in range(max(1, args.repeat)):
            variants: list[tuple[str, object]] = [("plain", None), ("recording", BagRecorder(bag))]
            if not args.no_view:
                variants.append(("view", LiveView(offscreen=True)))
            for name, observer in variants:
                wall, run_rows = timed_run(args.world, args.time, [observer] if observer else [])
                if name not in best or wall < best[name][0]:
                    size = bag.stat().st_size / 1e6 if name == "recording" else 0.0
                    best[name] = (wall, run_rows, observer, size)
    plain, rows, _, _ = best["plain"]
    print(f"bench_record {label} | plain      {plain:7.1f} s wall")
    wall, rec_rows, rec, size = best["recording"]
    print(
        f"bench_record {label} | recording  {wall:7.1f} s wall ({extra(wall, plain)})"
        f" | recorder {rec.write_time:5.2f} s = {100 * rec.write_time / wall:4.1f}% of its run"
        f" | {size:.1f} MB, {rec.counts['/scan']} scans, {rec.counts['/map']} maps"
        f" | same run: {rec_rows == rows}"
        + (f" | recording stopped: {rec.error}" if rec.error else "")
    )
    if not args.no_view:
        wall, view_rows, view, _ = best["view"]
        print(
            f"bench_record {label} | live view  {wall:7.1f} s wall ({extra(wall, plain)})"
            f" | drawing {view.draw_time:5.2f} s = {100 * view.draw_time / wall:4.1f}% of its run"
            f" + first frame {view.setup_time:.2f} s"
            f" | {view.draws} frames ({view.draws / wall:.1f}/s at refresh {view.refresh_hz:g} Hz)"
            f" | same run: {view_rows == rows}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
