"""Sweep speed-up: the same sweep with 1 and with N local workers (and optionally Ray).

    tools/bench_sweep [--workers 2] [--time-limit 120] [--ray] [--out DIR] [--json]

The sweep is issue 6's check: 2 strategies x 3 generated worlds (rooms, open, clutter) x 2
seeds. Prints the wall time of each backend, the speed-up and whether the results.csv rows
equal the serial ones (wall-clock fields and output paths aside).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import tempfile
import time
from pathlib import Path

from tb_explore.sweep.runner import WALL_CLOCK_FIELDS, run_sweep
from tb_explore.sweep.spec import load_sweep

SWEEP = """\
worlds:
  - {{generate: {{kind: rooms, count: 1, seed: 11}}}}
  - {{generate: {{kind: open, count: 1, seed: 11}}}}
  - {{generate: {{kind: clutter, count: 1, seed: 11}}}}
seeds: [0, 1]
strategies: [frontier, random-walk]
time_limit: {time_limit}
"""


def _rows(path: Path) -> list[dict[str, str]]:
    skip = (*WALL_CLOCK_FIELDS, "world_file")
    with open(path, newline="") as fh:
        return [{k: v for k, v in r.items() if k not in skip} for r in csv.DictReader(fh)]


def _timed(spec: Path, out: Path, workers: int, backend: str) -> float:
    sweep = load_sweep(spec, out)
    t0 = time.perf_counter()
    run_sweep(sweep, out, workers=workers, backend=backend, progress=False)
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``tools/bench_sweep``; returns the exit code."""
    p = argparse.ArgumentParser(prog="bench_sweep", description=__doc__.splitlines()[0])
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--time-limit", type=float, default=120.0)
    p.add_argument("--ray", action="store_true", help="also time the Ray backend")
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    base = args.out or Path(tempfile.mkdtemp(prefix="bench_sweep_"))
    base.mkdir(parents=True, exist_ok=True)
    spec = base / "sweep.yaml"
    spec.write_text(SWEEP.format(time_limit=args.time_limit))
    result: dict[str, object] = {"runs": len(load_sweep(spec, base / "serial").runs)}
    result["serial_s"] = round(_timed(spec, base / "serial", 1, "local"), 2)
    result["parallel_s"] = round(_timed(spec, base / "parallel", args.workers, "local"), 2)
    result["workers"] = args.workers
    result["speedup"] = round(result["serial_s"] / result["parallel_s"], 3)
    serial_rows = _rows(base / "serial" / "results.csv")
    result["parallel_equals_serial"] = _rows(base / "parallel" / "results.csv") == serial_rows
    if args.ray:
        result["ray_s"] = round(_timed(spec, base / "ray", args.workers, "ray"), 2)
        result["ray_equals_serial"] = _rows(base / "ray" / "results.csv") == serial_rows
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        for key, value in result.items():
            print(f"{key:24s} {value}")
        print(f"outputs in {base}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
