"""A sweep's summary: report.md with per-group statistics and coverage-over-time plots."""

from __future__ import annotations

import csv
import math
import os
import uuid
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

GROUP_METRICS = (
    ("coverage", "final coverage", 100.0),
    ("coverage_60s", "coverage @60 s", 100.0),
    ("coverage_180s", "coverage @180 s", 100.0),
    ("coverage_300s", "coverage @300 s", 100.0),
    ("time_to_95_s", "time to 95% [s]", 1.0),
    ("key_obstacles_found", "key obstacles", 1.0),
    ("bumper_events", "bumper events", 1.0),
)


def _number(value: Any) -> float | None:
    try:
        x = float(value)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def group_key(row: dict[str, Any], param_keys: tuple[str, ...]) -> tuple[str, ...]:
    """(strategy, param=value, ...) of a row."""
    return (row["strategy"], *(f"{k}={row.get(k)}" for k in param_keys))


def coverage_curve(run_dir: Path, grid: np.ndarray) -> np.ndarray | None:
    """A run's coverage.csv resampled (step-wise) onto ``grid`` [s]; None when missing."""
    path = run_dir / "coverage.csv"
    if not path.is_file():
        return None
    with open(path, encoding="utf-8") as fh:
        data = [(float(r["t"]), float(r["coverage"])) for r in csv.DictReader(fh)]
    if not data:
        return None
    t, c = np.array(data).T
    idx = np.searchsorted(t, grid, side="right") - 1
    out = np.where(idx >= 0, c[np.clip(idx, 0, None)], 0.0)
    out[grid > t[-1]] = c[-1]  # a run that ended explored keeps its final coverage
    return out


def write_report(out_dir: Path, rows: list[dict[str, Any]], param_keys: tuple[str, ...]) -> Path:
    """Write report.md (and coverage.png through viz) for the finished rows, grouped by
    strategy and the swept columns ``param_keys`` (``Sweep.columns``)."""
    ok = [r for r in rows if r.get("status") == "ok"]
    groups: dict[tuple[str, ...], list[dict[str, Any]]] = defaultdict(list)
    for row in ok:
        groups[group_key(row, param_keys)].append(row)
    lines = [
        "# Sweep report",
        "",
        f"{len(rows)} runs, {len(ok)} finished, {len(rows) - len(ok)} failed.",
        "",
        "Mean +/- standard deviation over worlds and seeds; time to 95% over the runs "
        "that got there.",
        "",
        "| group | runs | " + " | ".join(label for _, label, _ in GROUP_METRICS) + " | explored |",
        "|---|---|" + "---|" * len(GROUP_METRICS) + "---|",
    ]
    curves: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    time_limit = max((_number(r.get("time_limit_s")) or 0.0 for r in ok), default=0.0)
    grid = np.linspace(0.0, max(time_limit, 1.0), 200)
    for key, members in sorted(groups.items()):
        cells = []
        for field, _, scale in GROUP_METRICS:
            vals = [v for v in (_number(m.get(field)) for m in members) if v is not None]
            if not vals:
                cells.append("-")
            else:
                arr = np.asarray(vals) * scale
                cells.append(
                    f"{arr.mean():.1f} +/- {arr.std():.1f}"
                    + (f" (n={len(vals)})" if len(vals) != len(members) else "")
                )
        explored = sum(1 for m in members if m.get("stop_reason") == "explored")
        lines.append(
            f"| {' '.join(key)} | {len(members)} | "
            + " | ".join(cells)
            + f" | {explored}/{len(members)} |"
        )
        stack = [
            c
            for c in (coverage_curve(out_dir / "runs" / m["run_id"], grid) for m in members)
            if c is not None
        ]
        if stack:
            curves[" ".join(key)] = (np.mean(stack, axis=0), np.std(stack, axis=0))
    failed = [r for r in rows if r.get("status") != "ok"]
    if failed:
        lines += ["", "## Failed runs", ""]
        lines += [f"- `{r['run_id']}`: {r.get('error', '')}" for r in failed]
    if curves:
        from tb_explore.viz.sweep_plots import save_coverage_bands

        save_coverage_bands(grid, curves, out_dir / "coverage.png")
        lines += ["", "![coverage over time](coverage.png)"]
    path = out_dir / "report.md"
    tmp = path.with_name(f".report.md.{os.getpid()}-{uuid.uuid4().hex[:8]}")
    tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
    os.replace(tmp, path)  # a reader never sees half a report
    return path
