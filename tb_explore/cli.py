"""Command line: ``python -m tb_explore --world maze.sdf`` runs one contest trial.

Bad input (a missing or malformed world, a bad config key or value, a start pose inside an
obstacle) is one line on stderr and exit code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

from tb_explore.contract import EXIT_CODES, STRATEGY_ERROR, STRATEGY_TIMEOUT, TAMPERING
from tb_explore.errors import TbExploreError

log = logging.getLogger("tb_explore")

PROG = "tb-explore"


class OneLineParser(argparse.ArgumentParser):
    """argparse that reports a usage error in one line (and exit code 2)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message} (see --help)\n")
        raise SystemExit(2)


def finite_number(text: str) -> float:
    """An argparse type: a finite number."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"'{text}' is not a finite number")
    return value


def positive_number(text: str) -> float:
    """An argparse type: a finite number above 0."""
    value = finite_number(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"'{text}' must be a positive number")
    return value


def parse_param(text: str) -> tuple[str, Any]:
    """``KEY=VALUE`` of ``--param``: the value read as a YAML scalar (``0.2``, ``true``, ``a``)."""
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"'{text}' is not KEY=VALUE")
    if len(raw) > 10_000:
        raise argparse.ArgumentTypeError(f"the value of '{key}' is longer than 10000 characters")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError:
        value = raw
    if isinstance(value, (dict, list)):
        value = raw  # a scalar was asked for: keep the text as written
    return key, value


def parse_seed(text: str) -> int:
    """A run seed: an integer from 0 to 2**63 - 1."""
    from tb_explore.trial.job import MAX_SEED

    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not an integer") from None
    if not 0 <= value <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"'{text}' must be from 0 to 2**63 - 1")
    return value


def build_run_parser() -> argparse.ArgumentParser:
    """The parser of the main job."""
    p = OneLineParser(
        prog=PROG,
        description="Explore and map an unknown world with a simulated TurtleBot 2 "
        "(MIE443 Contest 1 rules). Other commands: bench, worlds, sweep, replay, bag, strategies.",
    )
    p.add_argument(
        "--world", required=True, help="SDF/.world file, bundled world name or map_server map.yaml"
    )
    p.add_argument(
        "--strategy",
        default="frontier",
        metavar="NAME|FILE.py:CLASS|MODULE:CLASS",
        help="frontier (default), random-walk, a plug-in's name, or your own class "
        "(python -m tb_explore strategies lists the names)",
    )
    p.add_argument(
        "--param",
        type=parse_param,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a parameter of the strategy (ctx.params; repeatable; YAML scalar values)",
    )
    p.add_argument(
        "--time-limit",
        type=positive_number,
        default=None,
        metavar="S",
        help="simulated seconds (default 900, the contest's 15 minutes)",
    )
    p.add_argument("--seed", type=parse_seed, default=0, help="0 .. 2**63-1 (default 0)")
    p.add_argument(
        "--start",
        type=finite_number,
        nargs=3,
        metavar=("X", "Y", "YAW"),
        help="start pose [m, m, rad] (default: the world's saved robot pose or 0 0 0)",
    )
    p.add_argument("--out", type=Path, default=None, help="output folder (default runs/...)")
    p.add_argument("--config", type=Path, default=None, help="YAML file overriding constants")
    p.add_argument(
        "--model-path",
        type=Path,
        action="append",
        default=[],
        metavar="DIR",
        help="a folder of Gazebo models searched first for model:// URIs (repeatable; then "
        "GAZEBO_MODEL_PATH, GZ_SIM_RESOURCE_PATH, IGN_GAZEBO_RESOURCE_PATH)",
    )
    p.add_argument(
        "--strict-world",
        action="store_true",
        help="refuse a world loaded with warnings (geometry skipped, nothing within the map)",
    )
    p.add_argument("--gui", action="store_true", help="open PyBullet's window, real time")
    p.add_argument("--animate", action="store_true", help="also write map.gif")
    p.add_argument(
        "--record",
        type=Path,
        default=None,
        metavar="FILE.mcap",
        help="write a ROS 2 bag of the run (needs the record extra)",
    )
    p.add_argument(
        "--record-depth", action="store_true", help="with --record: the full depth images too"
    )
    p.add_argument(
        "--view", action="store_true", help="watch the map, scan and plan grow in a 2-D window"
    )
    p.add_argument(
        "--isolate",
        action="store_true",
        help="run the strategy in its own process: it cannot reach the simulator, the ground "
        "truth or the run's files, and a crash or hang there ends only the run",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar, errors only")
    p.add_argument("--verbose", action="store_true", help="debug logs and PyBullet's own output")
    return p


def setup_logging(quiet: bool, verbose: bool) -> None:
    """Warnings (or debug with --verbose) on stderr in a compact one-line form."""
    level = logging.DEBUG if verbose else logging.ERROR if quiet else logging.WARNING
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter(f"{PROG}: %(levelname)s: %(message)s"))
    root = logging.getLogger()
    root.handlers[:] = [handler]
    root.setLevel(level)
    for noisy in ("matplotlib", "PIL"):
        logging.getLogger(noisy).setLevel(max(level, logging.WARNING))


def bar(frac: float, width: int) -> str:
    """A text bar ``[####....]`` filled to ``frac`` (0..1) of ``width`` characters."""
    filled = int(max(0.0, min(1.0, frac)) * width)
    return f"[{'#' * filled}{'.' * (width - filled)}]"


def default_out_dir(world: str, strategy: str, seed: int) -> Path:
    """A new folder under runs/ named after the run (the wall clock only names it)."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    base = Path("runs") / f"{world}_{strategy}_seed{seed}_{stamp}"
    out, n = base, 1
    while out.exists():
        out = base.with_name(f"{base.name}_{n}")
        n += 1
    return out


def world_warning_note(summary: dict) -> str:
    """The result line's part that says the world was not loaded whole ('' when it was)."""
    lines = summary.get("world_warnings") or []
    if not lines:
        return ""
    return f"| WARNING {len(lines)} world problem(s), see world_warnings in summary.json "


def run_main(args: argparse.Namespace) -> int:
    """The main job: one contest trial and its outputs."""
    from tb_explore.progress import RunProgress
    from tb_explore.trial.job import JobOptions, JobSpec, run_job
    from tb_explore.trial.registry import strategy_label

    spec = JobSpec(
        world=args.world,
        strategy=args.strategy,
        seed=args.seed,
        time_limit=args.time_limit,
        start=tuple(args.start) if args.start else None,
        config_file=str(args.config) if args.config else None,
        strategy_params=dict(args.param),
        params={"world.strict": True} if args.strict_world else {},
        model_path=tuple(str(p) for p in args.model_path),
    )
    world_label = Path(args.world).stem
    label = strategy_label(args.strategy)
    out_dir = args.out or default_out_dir(world_label, label, args.seed)
    if args.record_depth and not args.record:
        raise TbExploreError("--record-depth needs --record FILE.mcap")
    if args.record is not None and not args.record.parent.is_dir():
        raise TbExploreError(f"cannot write the bag '{args.record}': no such folder")
    if args.record is not None:
        from tb_explore.record.bag import check_bag_path

        check_bag_path(args.record, out_dir)
    options = JobOptions(
        gui=args.gui,
        animate=args.animate,
        verbose=args.verbose,
        record=str(args.record) if args.record else None,
        record_depth=args.record_depth,
        isolate=args.isolate,
    )
    observers = []
    view = None
    if args.view:
        from tb_explore.viz.live import LiveView

        view = LiveView(title=f"{world_label} | {label}")
        observers.append(view)
    s = run_job(
        spec,
        out_dir,
        options,
        progress_factory=lambda label, total: RunProgress(total, label, not args.quiet),
        observers=observers,
    )
    done = (
        f"explored at {s['explored_time_s']:.0f} s"
        if s["explored_time_s"] is not None
        else s["stop_reason"]
    )
    reason = s["stop_reason"]
    code = EXIT_CODES.get(reason, 1)
    if reason in (STRATEGY_ERROR, STRATEGY_TIMEOUT):
        sys.stderr.write(s.get("strategy_traceback") or f"{s.get('strategy_error')}\n")
        when = s.get("strategy_error_time_s")
        when = s["sim_time_s"] if when is None else when
        what = "raised" if reason == STRATEGY_ERROR else "timed out:"
        error = str(s.get("strategy_error"))
        at = "" if " at t=" in error else f" at t={when:.1f} s"  # said once
        sys.stderr.write(
            f"{PROG}: error: strategy '{label}' {what} {error}{at}; outputs written to {out_dir}\n"
        )
        return code
    if reason == TAMPERING:
        done = f"TAMPERING: {'; '.join(s.get('tampering') or [])}"
    print(
        f"{s['world']} | {label} seed {args.seed} | coverage {100 * s['coverage']:.1f}% "
        f"| key obstacles {s['key_obstacles_found']}/{s['key_obstacles_total']} "
        f"| low {s['low_obstacles_found']}/{s['low_obstacles_total']} | bumps {s['bumper_events']} "
        f"| {done} | {s['sim_time_s']:.0f} s simulated in {s['wall_time_s']:.1f} s "
        f"{world_warning_note(s)}| outputs in {out_dir}"
    )
    if view is not None and view.has_window:
        sys.stderr.write(f"{PROG}: close the view window to exit\n")
        view.wait_closed()
    return code


SUBCOMMANDS = {
    "bench": "tb_explore.bench:main",
    "strategies": "tb_explore.cli:list_strategies",
    "replay": "tb_explore.replay:main",
    "worlds": "tb_explore.worldgen.cli:main",
    "sweep": "tb_explore.sweep.cli:main",
    "bag": "tb_explore.record.cli:main",
}


def list_strategies(argv: Sequence[str]) -> int:
    """``python -m tb_explore strategies``: the strategies reachable by name."""
    from tb_explore.trial.registry import registered_strategies

    if argv:
        sys.stderr.write(f"{PROG} strategies: error: takes no arguments\n")
        return 2
    for name, target in registered_strategies().items():
        print(f"{name:<16} {target}")
    print("or give your own: --strategy path/to/file.py:Class | package.module:Class")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the process exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        if argv and argv[0] in SUBCOMMANDS:
            module_name, func = SUBCOMMANDS[argv[0]].split(":")
            try:
                import importlib

                module = importlib.import_module(module_name)
            except ModuleNotFoundError:
                sys.stderr.write(f"{PROG}: error: command '{argv[0]}' is not available yet\n")
                return 2
            return int(getattr(module, func)(argv[1:]))
        args = build_run_parser().parse_args(argv)
        setup_logging(args.quiet, args.verbose)
        if args.strict_world:  # the world's warnings become the one-line error, not lines
            for name in ("tb_explore.world", "tb_explore.sim"):
                logging.getLogger(name).setLevel(logging.ERROR)
        return run_main(args)
    except TbExploreError as exc:
        sys.stderr.write(f"{PROG}: error: {exc}\n")
        return getattr(exc, "exit_code", 2)  # 4 for a disk that failed (OutputError)
    except KeyboardInterrupt:
        sys.stderr.write(f"\n{PROG}: interrupted\n")
        return 130


def entry_point() -> None:
    """Console script ``tb-explore``."""
    sys.exit(main())
