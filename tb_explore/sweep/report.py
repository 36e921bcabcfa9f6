"""A sweep's summary: report.md with per-group and per-world tables, the targets and plots.

The report holds, in order: the group table (mean +/- standard deviation over worlds and
seeds per strategy and swept parameters), the per-world table (mean over seeds: coverage at
60/180/300 s and the time limit, time to 90/95 %, key and low obstacles, bumps, stop
reasons), the targets table when the sweep file sets ``targets``, every run, the failed
runs, and two figures beside the report: ``<prefix>coverage.png`` (one band per group) and
``<prefix>coverage_by_world.png`` (one panel per world); the prefix is empty for
``report.md`` and ``<stem>_`` for a report file of another name.
"""

from __future__ import annotations

import hashlib
import os
import uuid
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from tb_explore.sweep.figures import (
    MARKS,
    RunFigures,
    Series,
    figures_of,
    mean,
    number,
    pct,
    read_coverage,
    secs,
    stops,
)
from tb_explore.sweep.targets import Targets, describe, judge_world, names_strategy

GROUP_METRICS = (
    ("coverage", "final coverage", 100.0),
    ("coverage_60s", "coverage @60 s", 100.0),
    ("coverage_180s", "coverage @180 s", 100.0),
    ("coverage_300s", "coverage @300 s", 100.0),
    ("time_to_95_s", "time to 95% [s]", 1.0),
    ("key_obstacles_found", "key obstacles", 1.0),
    ("bumper_events", "bumper events", 1.0),
)
DEFAULT_REPORT = "report.md"
LABEL_VALUE_CHARS = 24  # a swept value longer than this is shortened in groups' labels
SHORTENED_NOTE = (
    f"A swept value longer than {LABEL_VALUE_CHARS} characters is shown as its first 8, "
    "`...` and `#` with 8 hex digits of its SHA-1; results.csv holds it whole."
)
COVERAGE_NOTE = (
    "Coverage = share of the truly free cells 4-connected to the start that the robot's "
    "map marks free (tb_explore/trial/metrics.py). An `explored` run keeps its final "
    "coverage at later marks. Times are simulated seconds; time to 90 % / 95 % is the "
    "mean over the seeds that reached it ((k/n) when not all did). Key obstacles: boxes, "
    "cylinders and walls found / total, summed over seeds; low: obstacles under the scan "
    "plane (bumpers only)."
)


def short_value(value: Any) -> str:
    """A swept value as the report's labels show it: as it is up to ``LABEL_VALUE_CHARS``
    characters, a longer one (a 900 kB string) as its first 8 characters and 8 hex digits
    of its SHA-1, which keep distinct values apart (``SHORTENED_NOTE``)."""
    text = str(value)
    if len(text) <= LABEL_VALUE_CHARS:
        return text
    digest = hashlib.sha1(text.encode("utf-8", "replace")).hexdigest()[:8]
    return f"{text[:8]}...#{digest}"


def group_key(row: dict[str, Any], param_keys: tuple[str, ...]) -> tuple[str, ...]:
    """(strategy, param=value, ...) of a row, long values shortened (``short_value``)."""
    return (row["strategy"], *(f"{k}={short_value(row.get(k))}" for k in param_keys))


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return lines + ["| " + " | ".join(cells) + " |" for cells in rows]


def _group_table(
    groups: dict[tuple[str, ...], list[dict[str, Any]]],
) -> list[list[str]]:
    out = []
    for key, members in sorted(groups.items()):
        cells = [" ".join(key), str(len(members))]
        for field, _, scale in GROUP_METRICS:
            vals = [v for v in (number(m.get(field)) for m in members) if v is not None]
            if not vals:
                cells.append("-")
                continue
            arr = np.asarray(vals) * scale
            cells.append(
                f"{arr.mean():.1f} +/- {arr.std():.1f}"
                + (f" (n={len(vals)})" if len(vals) != len(members) else "")
            )
        explored = sum(1 for m in members if m.get("stop_reason") == "explored")
        out.append([*cells, f"{explored}/{len(members)}"])
    return out


def _world_table(by_world: dict[str, dict[str, list[RunFigures]]]) -> list[list[str]]:
    out = []
    for world, groups in by_world.items():
        for group, runs in groups.items():
            out.append(
                [
                    world,
                    group,
                    str(len(runs)),
                    *(pct(mean([r.marks.get(m) for r in runs])) for m in MARKS),
                    pct(mean([r.coverage_end for r in runs])),
                    secs([r.t90 for r in runs]),
                    secs([r.t95 for r in runs]),
                    f"{sum(r.key for r in runs)}/{sum(r.key_total for r in runs)}",
                    f"{sum(r.low for r in runs)}/{sum(r.low_total for r in runs)}",
                    f"{mean([r.bumps for r in runs]):.1f}",
                    stops([r.stop for r in runs]),
                    secs([r.explored_time for r in runs]),
                ]
            )
    return out


def _every_run_table(runs: list[RunFigures]) -> list[list[str]]:
    def opt(v: float | None) -> str:
        return "–" if v is None else f"{v:.0f}"

    out = []
    for r in sorted(runs, key=lambda r: (r.world, r.group, r.seed)):
        out.append(
            [
                r.world,
                r.group,
                str(r.seed),
                *(pct(r.marks.get(m)) for m in MARKS),
                pct(r.coverage_end),
                opt(r.t90),
                opt(r.t95),
                f"{r.key}/{r.key_total}",
                f"{r.low}/{r.low_total}",
                str(r.bumps),
                r.stop,
                opt(r.explored_time),
                f"{100.0 * r.false_free:.2f}",
                f"{r.max_v_free:.3f} / {r.max_v:.3f}",
                f"{r.max_w_free:.3f} / {r.max_w:.3f}",
                f"{r.distance:.1f}",
                f"{r.wall:.0f}",
            ]
        )
    return out


def _is(strategy: str, row_strategy: str, row_name: str) -> bool:
    return names_strategy(strategy, row_strategy, row_name)


def _targets_section(
    targets: Targets,
    by_world: dict[str, dict[str, list[RunFigures]]],
    names: dict[str, str],
) -> list[str]:
    """The targets table: one row per world and group of the judged strategy."""
    rows: list[list[str]] = []
    header: list[str] = []
    for world, groups in by_world.items():
        for group, runs in groups.items():
            strategy = runs[0].strategy
            if not _is(targets.strategy, strategy, names.get(strategy, "")):
                continue
            suffix = group.removeprefix(strategy)
            rivals = {
                g: rs
                for g, rs in groups.items()
                if targets.beats is not None
                and _is(targets.beats, rs[0].strategy, names.get(rs[0].strategy, ""))
            }
            same = [rs for g, rs in rivals.items() if g.removeprefix(rs[0].strategy) == suffix]
            rival = [r for rs in (same or list(rivals.values())) for r in rs]
            checks = judge_world(targets, runs, rival)
            header = ["world", *(["group"] if suffix else []), *(c.column for c in checks)]
            rows.append([world, *([group] if suffix else []), *(c.cell() for c in checks)])
    lines = [f"## {targets.strategy} against the targets (worst seed per world)", ""]
    lines += [describe(targets), ""]
    if not rows:
        return [*lines, f"No finished runs of {targets.strategy}."]
    return lines + _table(header, rows)


def _image_names(path: Path) -> tuple[str, str]:
    prefix = "" if path.name == DEFAULT_REPORT else f"{path.stem}_"
    return f"{prefix}coverage.png", f"{prefix}coverage_by_world.png"


def write_report(
    out_dir: Path,
    rows: list[dict[str, Any]],
    param_keys: tuple[str, ...],
    *,
    targets: Targets | None = None,
    report_file: Path | None = None,
    title: str | None = None,
    command: str | None = None,
) -> Path:
    """Write the report (default ``out_dir/report.md``) and its two figures for the rows,
    grouped by strategy and the swept columns ``param_keys`` (``Sweep.columns``).

    ``targets`` adds the targets table; ``command`` is named as what generated the report.
    """
    path = Path(report_file) if report_file else out_dir / DEFAULT_REPORT
    ok = [r for r in rows if r.get("status") == "ok"]
    groups: dict[tuple[str, ...], list[dict[str, Any]]] = defaultdict(list)
    names: dict[str, str] = {}
    by_world: dict[str, dict[str, list[RunFigures]]] = {}
    series: dict[str, dict[str, list[Series]]] = {}
    runs: list[RunFigures] = []
    for row in ok:
        key = group_key(row, param_keys)
        groups[key].append(row)
        names[row["strategy"]] = str(row.get("strategy_name", ""))
        cov = read_coverage(out_dir / "runs" / row["run_id"] / "coverage.csv")
        fig = figures_of(row, cov, " ".join(key))
        runs.append(fig)
        by_world.setdefault(fig.world, {}).setdefault(fig.group, []).append(fig)
        series.setdefault(fig.world, {}).setdefault(fig.group, []).append(cov)
    time_limit = max((r.time_limit for r in runs), default=0.0)
    tl = f"{time_limit:g}"
    lines = [f"# {title or 'Sweep report'}", ""]
    if command:
        lines += [f"Generated by `{command}`.", ""]
    lines += [
        f"{len(rows)} runs, {len(ok)} finished, {len(rows) - len(ok)} failed.",
        "",
        COVERAGE_NOTE,
        "",
    ]
    bands_name, worlds_name = _image_names(path)
    if runs:
        lines += [f"![coverage over time by world]({worlds_name})", ""]
    lines += [
        "## Mean +/- standard deviation over worlds and seeds",
        "",
        "Time to 95% over the runs that got there.",
        "",
        *([SHORTENED_NOTE, ""] if any("...#" in part for key in groups for part in key) else []),
        *_table(
            ["group", "runs", *(label for _, label, _ in GROUP_METRICS), "explored"],
            _group_table(groups),
        ),
        "",
        "## Mean over seeds per world",
        "",
        *_table(
            [
                "world",
                "group",
                "runs",
                *(f"cov {m:g} s" for m in MARKS),
                f"cov {tl} s",
                "t90 [s]",
                "t95 [s]",
                "key found",
                "low found",
                "bumps",
                "stop reason",
                "explored at [s]",
            ],
            _world_table(by_world),
        ),
        "",
    ]
    if targets is not None:
        lines += [*_targets_section(targets, by_world, names), ""]
    lines += [
        "## Every run",
        "",
        "max v / max w: the largest true speeds while the base touches nothing / over the "
        "whole run, collisions included.",
        "",
        *_table(
            [
                "world",
                "group",
                "seed",
                *(f"cov {m:g}" for m in MARKS),
                f"cov {tl}",
                "t90",
                "t95",
                "key",
                "low",
                "bumps",
                "stop",
                "explored at",
                "false-free [%]",
                "max v [m/s]",
                "max w [rad/s]",
                "distance [m]",
                "wall [s]",
            ],
            _every_run_table(runs),
        ),
    ]
    failed = [r for r in rows if r.get("status") != "ok"]
    if failed:
        lines += ["", "## Failed runs", ""]
        lines += [f"- `{r['run_id']}`: {r.get('error', '')}" for r in failed]
    path.parent.mkdir(parents=True, exist_ok=True)
    if runs:
        _write_figures(path.parent, bands_name, worlds_name, series, time_limit)
        lines += ["", f"![coverage over time by group]({bands_name})"]
    tmp = path.with_name(f".{path.name}.{os.getpid()}-{uuid.uuid4().hex[:8]}")
    tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
    os.replace(tmp, path)  # a reader never sees half a report
    return path


def _write_figures(
    folder: Path,
    bands_name: str,
    worlds_name: str,
    series: dict[str, dict[str, list[Series]]],
    time_limit: float,
) -> None:
    """The band figure (mean +/- std per group over every world) and the per-world one."""
    from tb_explore.viz.compare_plot import resample, save_coverage_comparison
    from tb_explore.viz.sweep_plots import save_coverage_bands

    grid = np.linspace(0.0, max(time_limit, 1.0), 200)
    stacks: dict[str, list[np.ndarray]] = {}
    for groups in series.values():
        for group, members in groups.items():
            for s in members:
                if s:  # before its first sample a run counts 0; after its last, its last
                    curve = np.nan_to_num(resample(s, grid), nan=0.0)
                    stacks.setdefault(group, []).append(curve)
    curves = {
        g: (np.mean(stack, axis=0), np.std(stack, axis=0))
        for g, stack in sorted(stacks.items())
        if stack
    }
    if curves:
        save_coverage_bands(grid, curves, folder / bands_name)
    save_coverage_comparison(series, max(time_limit, 1.0), folder / worlds_name)
