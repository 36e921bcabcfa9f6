"""A sweep's YAML: which worlds, seeds, strategies and parameter grid, expanded into runs.

```yaml
worlds: [maze, practice, /path/to/world.sdf]      # or a generator spec:
# worlds: {generate: {kind: rooms, count: 3, seed: 7}}
# (a list may mix names, paths and generator specs)
seeds: [0, 1]
strategies: [frontier, random-walk, my_explorer.py:MyExplorer]  # files: from the sweep's folder
time_limit: 120
config: base.yaml             # optional base config file (relative to the sweep file)
params:                       # dotted config keys -> lists of values, swept as a grid
  random_walk.scan_chance: [0.1, 0.3]
strategy_params:              # the strategy's own parameters (ctx.params), a grid too
  gain: [0.5, 1.0]
record: true                  # every run also writes a ROS 2 bag, run.mcap (record extra)
isolate: true                 # strategies run in their own process (default: all but built-ins)
starts: {yaw_step: 25}        # [deg] seed k starts turned by k x 25 deg from the world's start
targets: {strategy: frontier, min_coverage_300s: 0.95, beats: random-walk}  # see targets.py
report:                       # optional: where report.md goes and its title
  file: comparison.md         # relative to the sweep file (default OUT/report.md)
  title: "Strategy comparison"
```

The frontier strategy is deterministic for a given start, so its seeds repeat one run unless
``starts`` turns them apart; a run whose turn is 0 (seed 0) starts from the world's pose.

Reading (``parse_sweep``) checks everything and has no side effects; expanding
(``expand_sweep``) writes generated worlds under the output folder and fixes each run's
identity: its folder name (``run_id``) and a hash of everything that defines its result
(``spec_hash``: the world file's contents, the seed, the strategy and its file's contents,
the time limit, the full config and the parameters).
"""

from __future__ import annotations

import contextlib
import difflib
import hashlib
import itertools
import json
import math
import os
import re
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from tb_explore.config import (
    config_to_dict,
    load_config,
    read_yaml_file,
    shorten,
    with_overrides,
)
from tb_explore.errors import ConfigError, StrategyError, TbExploreError
from tb_explore.msgs import Pose2D
from tb_explore.sweep.targets import Targets, parse_targets
from tb_explore.trial.job import JobSpec, check_seed
from tb_explore.trial.registry import (
    BUILTIN,
    is_file_spec,
    read_strategy_file,
    resolve_strategy,
    strategy_label,
)

SWEEP_KEYS = (
    "worlds",
    "seeds",
    "strategies",
    "time_limit",
    "params",
    "strategy_params",
    "config",
    "record",
    "starts",
    "targets",
    "report",
    "isolate",
)
START_KEYS = ("yaw_step",)
REPORT_KEYS = ("file", "title")
MAX_GENERATED_WORLDS = 1000  # worlds one sweep may generate (all generate: entries together)
MAX_RUNS = 100_000  # runs one sweep may expand to
MAX_WORLD_TEXT = 20_000_000  # [bytes] world files up to this size travel with each Ray task


@dataclass(frozen=True)
class StrategySource:
    """A file strategy's code, read once when the sweep is loaded (it travels with tasks)."""

    path: str  # absolute path of the file it was read from
    class_name: str
    text: str


@dataclass(frozen=True)
class SweepRun:
    """One run of a sweep, the folder name that identifies it and the hash of its spec."""

    run_id: str
    job: JobSpec
    world_label: str  # what the results table shows in its ``world`` column
    spec_hash: str = ""  # what defines the run's result (see the module docstring)
    strategy_source: StrategySource | None = None
    world_text: str | None = None  # the world file's text (for workers without the file)
    record: bool = False  # the run also writes a ROS 2 bag, run.mcap (not part of its result)
    isolate: bool = False  # the strategy runs in its own process (not part of its result)

    def task(self) -> dict[str, Any]:
        """The run as a plain dict for a worker process or a Ray task (it pickles anywhere)."""
        return {
            "run_id": self.run_id,
            "spec_hash": self.spec_hash,
            "job": asdict(self.job),
            "strategy_source": asdict(self.strategy_source) if self.strategy_source else None,
            "world_text": self.world_text,
            "record": self.record,
            "isolate": self.isolate,
        }


@dataclass(frozen=True)
class SweepPlan:
    """A checked sweep file, before anything is written."""

    source: Path
    world_entries: tuple[Any, ...]  # names, absolute paths, or {"generate": {...}}
    seeds: tuple[int, ...]
    strategies: tuple[str, ...]
    time_limit: float | None
    config_file: str | None
    combos: tuple[dict[str, Any], ...]
    strategy_combos: tuple[dict[str, Any], ...]
    param_keys: tuple[str, ...]
    strategy_param_keys: tuple[str, ...]
    sources: dict[str, StrategySource] = field(default_factory=dict)
    record: bool = False  # every run also writes run.mcap
    isolate: bool | None = None  # strategies in their own process (None: all but built-ins)
    yaw_step: float = 0.0  # [deg] seed k starts turned by k x this from the world's start
    targets: Targets | None = None
    report_file: str | None = None  # absolute path of the report (None: OUT/report.md)
    title: str | None = None  # the report's heading

    @property
    def world_count(self) -> int:
        """How many worlds the sweep runs on (generated ones included)."""
        return sum(
            int(e["generate"].get("count", 1)) if isinstance(e, dict) else 1
            for e in self.world_entries
        )


@dataclass(frozen=True)
class Sweep:
    """A parsed sweep file."""

    runs: tuple[SweepRun, ...]
    param_keys: tuple[str, ...]
    source: Path
    strategy_param_keys: tuple[str, ...] = ()
    targets: Targets | None = None
    report_file: str | None = None  # absolute path of the report (None: OUT/report.md)
    title: str | None = None  # the report's heading

    @property
    def columns(self) -> tuple[str, ...]:
        """The swept columns of results.csv: config keys, then ``strategy_params.NAME``."""
        return (*self.param_keys, *(f"strategy_params.{k}" for k in self.strategy_param_keys))


def _err(path: Path, message: str) -> ConfigError:
    return ConfigError(shorten(f"sweep file '{path}': {message}"))


def _list_of(path: Path, key: str, value: Any, kind: type) -> list[Any]:
    items = value if isinstance(value, list) else [value]
    if not items:
        raise _err(path, f"'{key}' must not be empty")
    for item in items:
        if kind is int and (isinstance(item, bool) or not isinstance(item, int)):
            raise _err(path, f"'{key}' entries must be integers, got {item!r}")
        if kind is str and not isinstance(item, str):
            raise _err(path, f"'{key}' entries must be strings, got {item!r}")
    return items


def _check_worlds(path: Path, value: Any) -> list[Any]:
    """World entries with file paths made absolute; generator specs checked, not run."""
    from tb_explore.worldgen.generate import KINDS

    entries = value if isinstance(value, list) else [value]
    out: list[Any] = []
    generated = 0
    for entry in entries:
        if isinstance(entry, str):
            candidate = (path.parent / entry).resolve()
            out.append(str(candidate) if candidate.is_file() else entry)
        elif isinstance(entry, dict) and set(entry) == {"generate"}:
            gen = entry["generate"] or {}
            if not isinstance(gen, dict):
                raise _err(path, "'generate' must be a mapping (kind, count, seed)")
            unknown = set(gen) - {"kind", "count", "seed"}
            if unknown:
                raise _err(
                    path, f"unknown generator key '{sorted(unknown)[0]}' (kind, count, seed)"
                )
            kind = gen.get("kind")
            if kind not in KINDS:
                raise _err(path, f"generator kind must be one of {', '.join(KINDS)}, got {kind!r}")
            count, seed = gen.get("count", 1), gen.get("seed", 0)
            if isinstance(count, bool) or not isinstance(count, int) or count < 1:
                raise _err(path, f"generator 'count' must be a positive integer, got {count!r}")
            if isinstance(seed, bool) or not isinstance(seed, int):
                raise _err(path, f"generator 'seed' must be an integer, got {seed!r}")
            generated += count
            if generated > MAX_GENERATED_WORLDS:
                raise _err(
                    path,
                    f"the generate: entries ask for {generated} or more worlds "
                    f"(at most {MAX_GENERATED_WORLDS} per sweep)",
                )
            out.append({"generate": {"kind": kind, "count": count, "seed": seed}})
        else:
            raise _err(
                path, f"a 'worlds' entry must be a name, a path or {{generate: ...}}: {entry!r}"
            )
    if not out:
        raise _err(path, "'worlds' must not be empty")
    return out


def runs_isolated(strategy: str, isolate: bool | None) -> bool:
    """Whether a sweep's runs of ``strategy`` run it in its own process: as the sweep file's
    ``isolate`` says, else every strategy but the built-ins (user code is isolated)."""
    return isolate if isolate is not None else strategy not in BUILTIN


def _check_strategy(
    path: Path, text: str, sources: dict[str, StrategySource], isolate: bool | None
) -> str:
    """A strategy entry checked now (not mid-sweep); a file path made absolute from the
    sweep file's folder and its source kept (it defines the run and travels with tasks).
    An isolated strategy is checked without running its code here."""
    from tb_explore.trial.isolation import isolation_target

    try:
        if is_file_spec(text):
            file_path, source, class_name = read_strategy_file(text, path.parent)
            text = f"{file_path}:{class_name}"
            sources[text] = StrategySource(str(file_path), class_name, source)
        if runs_isolated(text, isolate):
            isolation_target(text, path.parent)
        else:
            resolve_strategy(text, path.parent)
    except StrategyError as exc:
        raise _err(path, str(exc)) from None
    return text


def _grid(path: Path, key: str, value: Any, prefix: str) -> tuple[tuple[str, ...], list[dict]]:
    """Names and every combination of a ``{name: [values...]}`` grid."""
    if value is None:
        value = {}
    if not isinstance(value, dict):
        raise _err(path, f"'{key}' must map names to lists of values")
    for name in value:
        if not isinstance(name, str) or not name:
            raise _err(path, f"'{key}' names must be strings")
    keys = tuple(sorted(value))
    grids = [_list_of(path, f"{prefix}{k}", value[k], object) for k in keys]
    return keys, [dict(zip(keys, vals, strict=True)) for vals in itertools.product(*grids)]


def _check_starts(path: Path, value: Any) -> float:
    """The ``starts`` mapping's yaw step [deg] (0 without one)."""
    if value is None:
        return 0.0
    if not isinstance(value, dict):
        raise _err(path, "'starts' must be a mapping (" + ", ".join(START_KEYS) + ")")
    for key in value:
        if key not in START_KEYS:
            raise _err(path, f"unknown 'starts' key '{key}' (" + ", ".join(START_KEYS) + ")")
    step = value.get("yaw_step", 0.0)
    if isinstance(step, bool) or not isinstance(step, (int, float)) or not abs(step) < 1e6:
        raise _err(path, f"'starts.yaw_step' must be a number of degrees, got {step!r}")
    return step


def _check_report(path: Path, value: Any) -> tuple[str | None, str | None]:
    """The ``report`` mapping: the report's absolute path (from the sweep file's folder) and
    its title, each None when not given."""
    if value is None:
        return None, None
    if not isinstance(value, dict):
        raise _err(path, "'report' must be a mapping (" + ", ".join(REPORT_KEYS) + ")")
    for key, item in value.items():
        if key not in REPORT_KEYS:
            raise _err(path, f"unknown 'report' key '{key}' (" + ", ".join(REPORT_KEYS) + ")")
        if not isinstance(item, str) or not item.strip():
            raise _err(path, f"'report.{key}' must be a non-empty string, got {item!r}")
    file = value.get("file")
    if file is not None:
        if not file.endswith(".md"):
            raise _err(path, f"'report.file' must name a .md file, got {file!r}")
        file = str((path.parent / file).resolve())
    return file, value.get("title")


def start_of(
    world_start: Pose2D | None, seed: int, yaw_step: float
) -> tuple[float, float, float] | None:
    """Seed ``seed``'s start: the world's start pose (None: the origin) turned by seed x
    ``yaw_step`` [deg]; None (the world's own start) when the turn is 0."""
    offset = math.radians(seed * yaw_step)  # [rad]
    if not offset:
        return None
    s0 = world_start or Pose2D()
    return (s0.x, s0.y, s0.theta + offset)


def _world_start(world: str) -> Pose2D | None:
    """The start pose a world file names (None: none, or the world cannot be loaded, which
    the run itself then reports)."""
    from tb_explore.world.loader import load

    try:
        return load(world).start
    except TbExploreError:
        return None


def parse_sweep(path: Path) -> SweepPlan:
    """Read and check a sweep file without writing anything (one-line ConfigError)."""
    data = read_yaml_file(path, "sweep file")
    if not isinstance(data, dict):
        raise _err(path, "expected a mapping with keys " + ", ".join(SWEEP_KEYS))
    for key in data:
        if key not in SWEEP_KEYS:
            close = difflib.get_close_matches(str(key), SWEEP_KEYS, n=1)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            raise _err(path, f"unknown key '{key}'{hint}")
    if "worlds" not in data:
        raise _err(path, "'worlds' is required")
    worlds = _check_worlds(path, data["worlds"])
    seeds = _list_of(path, "seeds", data.get("seeds", [0]), int)
    for seed in seeds:
        try:
            check_seed(seed)
        except ConfigError as exc:
            raise _err(path, f"'seeds': {exc}") from None
    isolate = data.get("isolate")
    if isolate is not None and not isinstance(isolate, bool):
        raise _err(path, f"'isolate' must be true or false, got {isolate!r}")
    sources: dict[str, StrategySource] = {}
    strategies = _list_of(path, "strategies", data.get("strategies", ["frontier"]), str)
    strategies = [_check_strategy(path, s, sources, isolate) for s in strategies]
    time_limit = data.get("time_limit")
    if time_limit is not None and (
        isinstance(time_limit, bool)
        or not isinstance(time_limit, (int, float))
        or not 0 < time_limit < float("inf")
    ):
        raise _err(path, f"'time_limit' must be a positive number of seconds, got {time_limit!r}")
    config_file = data.get("config")
    if config_file is not None:
        config_file = str((path.parent / str(config_file)).resolve())
    try:
        base = load_config(config_file)
    except ConfigError as exc:
        raise _err(path, str(exc)) from None
    keys, combos = _grid(path, "params", data.get("params"), "params.")
    skeys, scombos = _grid(path, "strategy_params", data.get("strategy_params"), "strategy_params.")
    for combo in combos:  # validate every value now, not in the middle of the sweep
        try:
            cfg = with_overrides(base, combo) if combo else base
        except ConfigError as exc:
            raise _err(path, str(exc)) from None
        limit = time_limit if time_limit is not None else cfg.run.time_limit
        if limit * cfg.sim.control_hz > 1e8:
            raise _err(path, f"a time limit of {limit:g} s is more than 10**8 control ticks")
    record = data.get("record", False)
    if not isinstance(record, bool):
        raise _err(path, f"'record' must be true or false, got {record!r}")
    yaw_step = _check_starts(path, data.get("starts"))
    targets = parse_targets(data.get("targets"), lambda message: _err(path, message))
    report_file, title = _check_report(path, data.get("report"))
    plan = SweepPlan(
        yaw_step=yaw_step,
        targets=targets,
        report_file=report_file,
        title=title,
        record=record,
        isolate=isolate,
        source=path,
        world_entries=tuple(worlds),
        seeds=tuple(seeds),
        strategies=tuple(strategies),
        time_limit=float(time_limit) if time_limit is not None else None,
        config_file=config_file,
        combos=tuple(combos),
        strategy_combos=tuple(scombos),
        param_keys=keys,
        strategy_param_keys=skeys,
        sources=sources,
    )
    n_runs = plan.world_count * len(seeds) * len(strategies) * len(combos) * len(scombos)
    if n_runs > MAX_RUNS:
        raise _err(path, f"it expands to {n_runs} runs (at most {MAX_RUNS})")
    return plan


def _param_tag(params: dict[str, Any], strategy_params: dict[str, Any]) -> str:
    tagged = dict(params)
    tagged.update({f"strategy_params.{k}": v for k, v in strategy_params.items()})
    if not tagged:
        return ""
    text = json.dumps(tagged, sort_keys=True, default=str)
    return "__p" + hashlib.sha1(text.encode()).hexdigest()[:8]


def _safe(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text)


def strategy_tag(strategy: str, base_dir: Path) -> str:
    """The strategy's part of a run id: a name as it is; ``file.py:Class`` and
    ``module:Class`` as the class name and a short hash of where it lives (two classes of
    the same name in different files get different run ids)."""
    if ":" not in strategy:
        return strategy
    where = strategy
    if is_file_spec(strategy):
        file_part, _, class_name = strategy.rpartition(":")
        with contextlib.suppress(ValueError):  # another drive (Windows): the absolute path
            where = f"{os.path.relpath(file_part, base_dir)}:{class_name}"
    digest = hashlib.sha1(where.replace("\\", "/").encode()).hexdigest()[:6]
    return f"{strategy_label(strategy)}-{digest}"


def _digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _world_identity(world: str) -> tuple[str, str | None]:
    """(hash of the world file's contents, its text if small enough to travel) of a world
    name or path; a world that cannot be found hashes its name (the run will fail)."""
    from tb_explore.world.sdf import locate_world

    try:
        path = locate_world(world)
        digest = hashlib.sha256()
        kept: list[bytes] = []
        size = 0
        with open(path, "rb") as fh:
            while chunk := fh.read(1 << 20):
                digest.update(chunk)
                size += len(chunk)
                if size <= MAX_WORLD_TEXT:
                    kept.append(chunk)
    except (TbExploreError, OSError):
        return "missing:" + world, None
    text = None
    if size <= MAX_WORLD_TEXT:
        try:
            text = b"".join(kept).decode("utf-8")
        except UnicodeDecodeError:
            text = None
    return digest.hexdigest(), text


def spec_hash(job: JobSpec, world_digest: str, strategy_digest: str, config: dict[str, Any]) -> str:
    """The hash of everything that defines a run's result."""
    limit = job.time_limit if job.time_limit is not None else config["run"]["time_limit"]
    ident = {
        "world": world_digest,
        "seed": job.seed,
        "strategy": strategy_digest,
        "time_limit": float(limit),
        "start": list(job.start) if job.start else None,
        "config": config,
        "params": job.params,
        "strategy_params": job.strategy_params,
    }
    text = json.dumps(ident, sort_keys=True, default=repr)
    return _digest(text.encode())


def _generate(plan: SweepPlan, out_dir: Path) -> list[str]:
    from tb_explore.worldgen.generate import write_worlds

    worlds: list[str] = []
    for entry in plan.world_entries:
        if isinstance(entry, str):
            worlds.append(entry)
            continue
        gen = entry["generate"]
        try:
            paths = write_worlds(gen["kind"], gen["count"], gen["seed"], out_dir / "worlds")
        except (ValueError, OSError) as exc:
            raise _err(plan.source, f"cannot generate worlds: {exc}") from None
        worlds += [str(p) for p in paths]
    return worlds


def expand_sweep(plan: SweepPlan, out_dir: Path) -> Sweep:
    """The runs of a checked sweep (generated worlds are written under ``out_dir/worlds``)."""
    path = plan.source
    worlds = _generate(plan, out_dir)
    world_ids = {w: _world_identity(w) for w in dict.fromkeys(worlds)}
    configs: dict[str, dict[str, Any]] = {}
    world_starts: dict[str, Pose2D | None] = {}
    runs = []
    for world, strategy, seed, combo, scombo in itertools.product(
        worlds, plan.strategies, plan.seeds, plan.combos, plan.strategy_combos
    ):
        label = Path(world).stem if world.endswith((".sdf", ".world")) else world
        if plan.yaw_step and world not in world_starts:
            world_starts[world] = _world_start(world)
        tag = strategy_tag(strategy, path.parent)
        run_id = _safe(f"{label}__{tag}__seed{seed}{_param_tag(combo, scombo)}")
        job = JobSpec(
            world=world,
            strategy=strategy,
            seed=seed,
            time_limit=plan.time_limit,
            start=start_of(world_starts[world], seed, plan.yaw_step) if plan.yaw_step else None,
            config_file=plan.config_file,
            params=combo,
            strategy_params=scombo,
        )
        key = json.dumps(combo, sort_keys=True, default=repr)
        if key not in configs:
            base = load_config(plan.config_file)
            configs[key] = config_to_dict(with_overrides(base, combo) if combo else base)
        source = plan.sources.get(strategy)
        sdigest = (
            f"file:{source.class_name}:{_digest(source.text.encode())}" if source else strategy
        )
        wdigest, wtext = world_ids[world]
        digest = spec_hash(job, wdigest, sdigest, configs[key])
        isolated = runs_isolated(strategy, plan.isolate)
        runs.append(SweepRun(run_id, job, label, digest, source, wtext, plan.record, isolated))
    ids = [r.run_id for r in runs]
    if len(set(ids)) != len(ids):
        dup = next(i for i in ids if ids.count(i) > 1)
        raise _err(path, f"two runs would share the folder '{dup}' (a world listed twice?)")
    return Sweep(
        tuple(runs),
        plan.param_keys,
        path,
        plan.strategy_param_keys,
        targets=plan.targets,
        report_file=plan.report_file,
        title=plan.title,
    )


def load_sweep(path: Path, out_dir: Path) -> Sweep:
    """Parse and validate a sweep file (generated worlds are written under ``out_dir``)."""
    return expand_sweep(parse_sweep(path), out_dir)
