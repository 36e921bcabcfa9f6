"""Coverage over time of several strategies on several worlds (the sweep report's figures)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

Series = Sequence[tuple[float, float]]  # (t [s], coverage 0..1)

STRATEGY_COLORS = {"random-walk": "tab:orange", "frontier": "tab:blue"}


def resample(series: Series, times: np.ndarray, hold_last: bool = True) -> np.ndarray:
    """Coverage at ``times`` [s] (last sample at or before each time; NaN before the first).

    With ``hold_last`` the last value is kept after the series ends (an ``explored`` run's
    map is final); otherwise those times are NaN.
    """
    if not series:
        return np.full(times.shape, np.nan)
    ts = np.array([s[0] for s in series], np.float64)
    cs = np.array([s[1] for s in series], np.float64)
    idx = np.searchsorted(ts, times + 1e-9, side="right") - 1
    out = np.where(idx >= 0, cs[np.clip(idx, 0, None)], np.nan)
    if not hold_last:
        out[times > ts[-1] + 1e-9] = np.nan
    return out


def coverage_figure(
    runs: Mapping[str, Mapping[str, Sequence[Series]]],
    time_limit: float,
    step: float = 5.0,
) -> Figure:
    """One panel per world: mean coverage over seeds per strategy, min..max band.

    ``runs[world][strategy]`` is the list of coverage series (one per seed).
    """
    worlds = list(runs)
    n = max(len(worlds), 1)
    ncols = min(4, n)
    nrows = int(np.ceil(n / ncols))
    fig = Figure(figsize=(3.6 * ncols, 2.8 * nrows + 0.4), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False, sharey=True)
    times = np.arange(0.0, time_limit + step / 2, step)
    for k, world in enumerate(worlds):
        ax = axes[k // ncols][k % ncols]
        for strategy, series_list in runs[world].items():
            if not series_list:
                continue
            curves = np.stack([resample(s, times) for s in series_list])
            mean = np.nanmean(curves, axis=0) * 100.0
            lo = np.nanmin(curves, axis=0) * 100.0
            hi = np.nanmax(curves, axis=0) * 100.0
            color = STRATEGY_COLORS.get(strategy)
            ax.plot(times, mean, color=color, label=f"{strategy} (n={len(series_list)})")
            ax.fill_between(times, lo, hi, color=color, alpha=0.2, linewidth=0)
        for level in (90, 95):
            ax.axhline(level, color="0.7", linewidth=0.6, linestyle=":")
        ax.set_title(world, fontsize=9)
        ax.set_xlim(0, time_limit)
        ax.set_ylim(0, 100)
        ax.grid(alpha=0.3)
        if k % ncols == 0:
            ax.set_ylabel("coverage [%]")
        if k // ncols == nrows - 1:
            ax.set_xlabel("simulated time [s]")
        ax.legend(fontsize=7, loc="lower right")
    for k in range(len(worlds), nrows * ncols):
        axes[k // ncols][k % ncols].set_visible(False)
    fig.suptitle("Coverage of the reachable free region over time (mean over seeds, min-max band)")
    return fig


def save_coverage_comparison(
    runs: Mapping[str, Mapping[str, Sequence[Series]]],
    time_limit: float,
    path: Path,
) -> Path:
    """Write :func:`coverage_figure` as a PNG and return its path."""
    fig = coverage_figure(runs, time_limit)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path
