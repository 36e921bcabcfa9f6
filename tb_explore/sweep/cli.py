"""``python -m tb_explore sweep CONFIG.yaml [--workers N] [--backend local|ray] [--out DIR]``."""

from __future__ import annotations

import argparse
import logging
import os
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path

from tb_explore.cli import PROG, OneLineParser, setup_logging
from tb_explore.errors import TbExploreError

log = logging.getLogger(__name__)


def build_parser() -> argparse.ArgumentParser:
    """Parser of the ``sweep`` command."""
    p = OneLineParser(prog=f"{PROG} sweep", description="Run a sweep of contest trials.")
    p.add_argument("config", type=Path, help="sweep YAML (worlds, seeds, strategies, params)")
    p.add_argument(
        "--workers",
        type=int,
        default=os.cpu_count() or 1,
        help="parallel runs (default: the number of cores)",
    )
    p.add_argument("--backend", choices=("local", "ray"), default="local")
    p.add_argument("--address", default=None, help="Ray cluster address (default: start one)")
    p.add_argument("--out", type=Path, default=None, help="output folder (default sweeps/NAME)")
    p.add_argument("--quiet", action="store_true")
    p.add_argument("--verbose", action="store_true")
    return p


def main(argv: Sequence[str]) -> int:
    """Run the ``sweep`` command; returns the exit code.

    Bad input is one line and exit code 2; a disk that fails while the sweep writes is one
    line and exit code 1; Ctrl-C stops every run at once and exits with 130.
    """
    from tb_explore.sweep.report import write_report
    from tb_explore.sweep.runner import SweepLock, run_sweep
    from tb_explore.sweep.spec import expand_sweep, parse_sweep
    from tb_explore.trial.outputs import OutputError

    args = build_parser().parse_args(list(argv))
    setup_logging(args.quiet, args.verbose)
    if args.workers < 1:
        sys.stderr.write(f"{PROG} sweep: error: --workers must be at least 1\n")
        return 2
    if args.address and args.backend != "ray":
        sys.stderr.write(f"{PROG} sweep: error: --address needs --backend ray\n")
        return 2
    out_dir = args.out or Path("sweeps") / args.config.stem
    try:
        plan = parse_sweep(args.config)  # everything checked before anything is written
        with SweepLock(out_dir):
            sweep = expand_sweep(plan, out_dir)
            rows = run_sweep(
                sweep, out_dir, args.workers, args.backend, args.address, progress=not args.quiet
            )
            report = write_report(
                out_dir,
                rows,
                sweep.columns,
                targets=sweep.targets,
                report_file=Path(sweep.report_file) if sweep.report_file else None,
                title=sweep.title,
                command="python -m tb_explore " + shlex.join(["sweep", *argv]),
            )
    except OutputError as exc:
        sys.stderr.write(f"{PROG} sweep: error: {exc}\n")
        return 1
    except TbExploreError as exc:
        sys.stderr.write(f"{PROG} sweep: error: {exc}\n")
        return 2
    except OSError as exc:  # the report's files
        sys.stderr.write(f"{PROG} sweep: error: cannot write to '{out_dir}': {exc.strerror}\n")
        return 1
    except KeyboardInterrupt:
        sys.stderr.write(
            f"\n{PROG} sweep: interrupted; finished runs are in {out_dir}/results.csv\n"
        )
        return 130
    failed = sum(1 for r in rows if r.get("status") != "ok")
    print(f"{len(rows)} runs ({failed} failed): {out_dir / 'results.csv'}, {report}")
    return 0
