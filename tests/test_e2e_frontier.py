"""Headless end-to-end run of the frontier strategy on a bundled world."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tb_explore.trial.job import JobSpec, run_job


@pytest.mark.slow
def test_frontier_explores_the_bundled_maze(tmp_path: Path) -> None:
    """maze.sdf, seed 0: explored before the limit, nearly all mapped, within the caps."""
    summary = run_job(
        JobSpec(world="maze", strategy="frontier", seed=0, time_limit=600.0), tmp_path
    )
    assert summary["stop_reason"] == "explored"
    assert summary["explored_time_s"] is not None and summary["explored_time_s"] < 600.0
    assert summary["coverage"] >= 0.97
    assert summary["coverage_300s"] >= 0.95
    assert summary["key_obstacles_found"] == summary["key_obstacles_total"]
    assert summary["false_free"] < 0.01
    assert summary["max_true_linear_speed"] <= 0.255
    assert summary["max_true_angular_speed"] <= 0.534
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk["stop_reason"] == "explored"
    for name in ("map.pgm", "map.yaml", "coverage.csv", "trajectory.csv", "map.png"):
        assert (tmp_path / name).is_file(), name
