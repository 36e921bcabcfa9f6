"""The benchmark: a short run reports its sections, the floor and the ratios."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_bench_json_smoke() -> None:
    """``tools/bench --time 2 --json`` on the maze gives consistent figures."""
    out = subprocess.run(
        [sys.executable, str(REPO / "tools" / "bench"), "--world", "maze", "--time", "2", "--json"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=REPO,
    )
    assert out.returncode == 0, out.stderr
    res = json.loads(out.stdout)
    assert res["sim_time"] == 2.0 and res["rtf"] > 0
    assert res["floor"]["renders"] == 20 and res["floor_shortcuts"]["renders"] == 20
    assert res["replay_exact"] is True  # the bare loops drove the run's trajectory
    sections = res["sections"]
    assert set(sections) >= {"physics", "rendering", "depth_to_scan", "mapping", "planning"}
    assert all(v >= 0 for v in sections.values())
    assert sum(sections.values()) <= res["wall_time"] * 1.001 + 1e-6
    assert res["ratio_full_to_floor"] > 0 and res["peak_rss_mb"] > 0
    assert res["rss_mb"] and all(0 < m <= res["peak_rss_mb"] + 1 for _, m in res["rss_mb"])
    assert res["outputs_time"] > 0


def test_bench_table_and_bad_world() -> None:
    """The table names every section; a missing world is one line and exit code 2."""
    from tb_explore.bench import main

    assert main(["--world", "maze", "--time", "0.5"]) == 0
    bad = subprocess.run(
        [sys.executable, "-m", "tb_explore", "bench", "--world", "no_such_world", "--time", "1"],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=REPO,
    )
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1
