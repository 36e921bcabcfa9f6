"""A finished run's figures for the sweep report, read from its results row and coverage.csv."""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tb_explore.trial.outputs import coverage_at

EXPLORED_STOPS = ("explored", "explored_unreachable_left")  # the map is final at the stop
MARKS = (60.0, 180.0, 300.0)  # [s] coverage marks of the tables (the time limit comes last)

Series = list[tuple[float, float]]  # (t [s], coverage 0..1)


def number(value: Any) -> float | None:
    """``value`` as a finite float (a CSV string or a number), else None."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def read_coverage(path: Path) -> Series:
    """The (t [s], coverage) rows of a run's coverage.csv; empty when it is missing."""
    if not path.is_file():
        return []
    with open(path, newline="", encoding="utf-8") as fh:
        return [(float(r["t"]), float(r["coverage"])) for r in csv.DictReader(fh)]


@dataclass(frozen=True)
class RunFigures:
    """What the report's tables show of one finished run."""

    world: str
    strategy: str  # the strategy as the sweep names it
    group: str  # strategy and swept parameters, as the group table labels them
    seed: int
    time_limit: float  # [s]
    marks: dict[float, float | None]  # [s] -> coverage; None: the run had ended, not explored
    coverage_end: float | None  # coverage at the time limit (the last sample, explored rule)
    final: float  # the run's final coverage score
    t90: float | None  # [s] first time at 90 % coverage
    t95: float | None  # [s]
    key: int
    key_total: int
    low: int
    low_total: int
    bumps: int
    stop: str
    explored_time: float | None  # [s]
    false_free: float  # share of truly occupied cells the map marks free
    max_v: float  # [m/s] true linear speed peak over the whole run
    max_w: float  # [rad/s] true yaw rate peak over the whole run
    max_v_free: float  # [m/s] ... while the base touches nothing
    max_w_free: float  # [rad/s]
    max_v_near: float | None  # [m/s] ... with the robot's edge near a tall obstacle
    distance: float  # [m]
    wall: float  # [s] wall clock

    @property
    def explored(self) -> bool:
        """The run stopped with its map final."""
        return self.stop in EXPLORED_STOPS

    def coverage_or_final(self, mark: float | None) -> float:
        """Coverage at ``mark`` [s] (None: the end); a run that ended sooner counts its
        final coverage."""
        value = self.final if mark is None else self.marks.get(mark)
        return self.final if value is None else value


def _int(value: Any) -> int:
    x = number(value)
    return 0 if x is None else int(x)


def figures_of(row: dict[str, Any], series: Series, group: str) -> RunFigures:
    """The figures of a finished run from its results row and its coverage series."""
    stop = str(row.get("stop_reason", ""))
    limit = number(row.get("time_limit_s")) or 0.0
    explored = stop in EXPLORED_STOPS
    marks = {m: number(row.get(f"coverage_{int(m)}s")) for m in MARKS if m <= limit + 1e-9}
    max_v = number(row.get("max_true_linear_speed")) or 0.0
    max_w = number(row.get("max_true_angular_speed")) or 0.0
    max_v_free = number(row.get("max_true_linear_speed_free"))  # absent: the overall peak
    max_w_free = number(row.get("max_true_angular_speed_free"))
    return RunFigures(
        world=str(row.get("world", "")),
        strategy=str(row.get("strategy", "")),
        group=group,
        seed=_int(row.get("seed")),
        time_limit=limit,
        marks=marks,
        coverage_end=coverage_at(series, limit, explored=explored),
        final=number(row.get("coverage")) or 0.0,
        t90=number(row.get("time_to_90_s")),
        t95=number(row.get("time_to_95_s")),
        key=_int(row.get("key_obstacles_found")),
        key_total=_int(row.get("key_obstacles_total")),
        low=_int(row.get("low_obstacles_found")),
        low_total=_int(row.get("low_obstacles_total")),
        bumps=_int(row.get("bumper_events")),
        stop=stop,
        explored_time=number(row.get("explored_time_s")),
        false_free=number(row.get("false_free")) or 0.0,
        max_v=max_v,
        max_w=max_w,
        max_v_free=max_v if max_v_free is None else max_v_free,
        max_w_free=max_w if max_w_free is None else max_w_free,
        max_v_near=number(row.get("max_true_linear_speed_near")),
        distance=number(row.get("distance_m")) or 0.0,
        wall=number(row.get("wall_time_s")) or 0.0,
    )


def mean(values: Sequence[float | None]) -> float | None:
    """Mean of the values that are not None; None when there are none."""
    vals = [v for v in values if v is not None]
    return sum(vals) / len(vals) if vals else None


def pct(value: float | None) -> str:
    """A share as a percentage with one decimal ('–' for None)."""
    return "–" if value is None else f"{100.0 * value:.1f}"


def secs(values: Sequence[float | None]) -> str:
    """Mean time [s] over the runs that got there, with '(k/n)' when not all did."""
    got = [v for v in values if v is not None]
    if not got:
        return "never"
    text = f"{sum(got) / len(got):.0f}"
    return text if len(got) == len(values) else f"{text} ({len(got)}/{len(values)})"


def stops(values: Sequence[str]) -> str:
    """How often each stop reason occurred ('explored 4, time_limit 1')."""
    counts: dict[str, int] = {}
    for v in values:
        counts[v] = counts.get(v, 0) + 1
    return ", ".join(f"{k} {n}" for k, n in sorted(counts.items()))
