"""Sweep pictures: mean coverage over time with its spread, one band per group."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure


def coverage_bands_figure(
    grid: np.ndarray, curves: dict[str, tuple[np.ndarray, np.ndarray]], title: str = ""
) -> Figure:
    """Mean coverage [%] over time [s] with a +/- one standard deviation band per group."""
    fig = Figure(figsize=(7, 4), dpi=110)
    ax = fig.add_subplot()
    for label, (mean, std) in curves.items():
        (line,) = ax.plot(grid, 100 * mean, label=label)
        ax.fill_between(
            grid,
            100 * (mean - std),
            100 * np.minimum(1.0, mean + std),
            color=line.get_color(),
            alpha=0.2,
        )
    for level in (90, 95):
        ax.axhline(level, color="grey", linestyle=":", linewidth=0.8)
    ax.set_xlim(grid[0], grid[-1])
    ax.set_ylim(0, 100)
    ax.set_xlabel("simulated time [s]")
    ax.set_ylabel("coverage [%]")
    if title:
        ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    return fig


def save_coverage_bands(
    grid: np.ndarray, curves: dict[str, tuple[np.ndarray, np.ndarray]], path: Path, title: str = ""
) -> None:
    """Write the coverage-band figure."""
    coverage_bands_figure(grid, curves, title).savefig(path)
