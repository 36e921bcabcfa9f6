"""A sweep's YAML: which worlds, seeds, strategies and parameter grid, expanded into runs.

```yaml
worlds: [maze, practice, /path/to/world.sdf]      # or a generator spec:
# worlds: {generate: {kind: rooms, count: 3, seed: 7}}
# (a list may mix names, paths and generator specs)
seeds: [0, 1]
strategies: [frontier, random-walk]
time_limit: 120
config: base.yaml             # optional base config file (relative to the sweep file)
params:                       # dotted config keys -> lists of values, swept as a grid
  random_walk.scan_chance: [0.1, 0.3]
```
"""

from __future__ import annotations

import difflib
import hashlib
import itertools
import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from tb_explore.config import Config, with_overrides
from tb_explore.errors import ConfigError, StrategyError
from tb_explore.run.job import JobSpec
from tb_explore.run.registry import (
    is_file_spec,
    read_strategy_file,
    resolve_strategy,
    strategy_label,
)

SWEEP_KEYS = ("worlds", "seeds", "strategies", "time_limit", "params", "config")


@dataclass(frozen=True)
class SweepRun:
    """One run of a sweep and the folder name that identifies it."""

    run_id: str
    job: JobSpec
    world_label: str  # what the results table shows in its ``world`` column


@dataclass(frozen=True)
class Sweep:
    """A parsed sweep file."""

    runs: tuple[SweepRun, ...]
    param_keys: tuple[str, ...]
    source: Path


def _err(path: Path, message: str) -> ConfigError:
    return ConfigError(f"sweep file '{path}': {message}")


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


def _expand_worlds(path: Path, value: Any, out_dir: Path) -> list[str]:
    from tb_explore.worldgen.generate import KINDS, write_worlds

    entries = value if isinstance(value, list) else [value]
    worlds: list[str] = []
    for entry in entries:
        if isinstance(entry, str):
            candidate = (path.parent / entry).resolve()
            worlds.append(str(candidate) if candidate.is_file() else entry)
        elif isinstance(entry, dict) and set(entry) == {"generate"}:
            gen = entry["generate"] or {}
            unknown = set(gen) - {"kind", "count", "seed"}
            if unknown:
                raise _err(
                    path, f"unknown generator key '{sorted(unknown)[0]}' (kind, count, seed)"
                )
            kind = gen.get("kind")
            if kind not in KINDS:
                raise _err(path, f"generator kind must be one of {', '.join(KINDS)}, got {kind!r}")
            count, seed = gen.get("count", 1), gen.get("seed", 0)
            if not isinstance(count, int) or count < 1 or not isinstance(seed, int):
                raise _err(path, "generator 'count' must be a positive integer, 'seed' an integer")
            worlds += [str(p) for p in write_worlds(kind, count, seed, out_dir / "worlds")]
        else:
            raise _err(
                path, f"a 'worlds' entry must be a name, a path or {{generate: ...}}: {entry!r}"
            )
    if not worlds:
        raise _err(path, "'worlds' must not be empty")
    return worlds


def _resolve_strategy_entry(path: Path, text: str) -> str:
    """A strategy entry checked now (not mid-sweep); a file path made absolute from the
    sweep file's folder."""
    try:
        if is_file_spec(text):
            file_path, _, class_name = read_strategy_file(text, path.parent)
            text = f"{file_path}:{class_name}"
        resolve_strategy(text, path.parent)
    except StrategyError as exc:
        raise _err(path, str(exc)) from None
    return text


def _param_tag(params: dict[str, Any]) -> str:
    if not params:
        return ""
    text = json.dumps(params, sort_keys=True)
    return "__p" + hashlib.sha1(text.encode()).hexdigest()[:8]


def _safe(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text)


def load_sweep(path: Path, out_dir: Path) -> Sweep:
    """Parse and validate a sweep file (generated worlds are written under ``out_dir``)."""
    if not path.is_file():
        raise ConfigError(f"sweep file '{path}' not found")
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise ConfigError(
            f"sweep file '{path}' is not valid YAML: {str(exc).splitlines()[0]}"
        ) from None
    if not isinstance(data, dict):
        raise _err(path, "expected a mapping with keys " + ", ".join(SWEEP_KEYS))
    for key in data:
        if key not in SWEEP_KEYS:
            close = difflib.get_close_matches(str(key), SWEEP_KEYS, n=1)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            raise _err(path, f"unknown key '{key}'{hint}")
    if "worlds" not in data:
        raise _err(path, "'worlds' is required")
    worlds = _expand_worlds(path, data["worlds"], out_dir)
    seeds = _list_of(path, "seeds", data.get("seeds", [0]), int)
    strategies = _list_of(path, "strategies", data.get("strategies", ["frontier"]), str)
    strategies = [_resolve_strategy_entry(path, s) for s in strategies]
    time_limit = data.get("time_limit")
    if time_limit is not None and (
        isinstance(time_limit, bool) or not isinstance(time_limit, (int, float)) or time_limit <= 0
    ):
        raise _err(path, f"'time_limit' must be a positive number of seconds, got {time_limit!r}")
    config_file = data.get("config")
    if config_file is not None:
        config_file = str((path.parent / str(config_file)).resolve())
    params = data.get("params") or {}
    if not isinstance(params, dict):
        raise _err(path, "'params' must map config keys to lists of values")
    keys = tuple(sorted(params))
    grids = [_list_of(path, f"params.{k}", params[k], object) for k in keys]
    combos = [dict(zip(keys, values, strict=True)) for values in itertools.product(*grids)]
    for combo in combos:  # validate every value now, not in the middle of the sweep
        try:
            with_overrides(Config(), combo)
        except ConfigError as exc:
            raise _err(path, str(exc)) from None
    runs = []
    for world, strategy, seed, combo in itertools.product(worlds, strategies, seeds, combos):
        label = Path(world).stem if world.endswith((".sdf", ".world")) else world
        strategy_tag = strategy_label(strategy) if is_file_spec(strategy) else strategy
        run_id = _safe(f"{label}__{strategy_tag}__seed{seed}{_param_tag(combo)}")
        job = JobSpec(
            world=world,
            strategy=strategy,
            seed=seed,
            time_limit=float(time_limit) if time_limit is not None else None,
            config_file=config_file,
            params=combo,
        )
        runs.append(SweepRun(run_id, job, label))
    return Sweep(tuple(runs), keys, path)
