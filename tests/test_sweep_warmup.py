"""Sweeps compile numba's kernels in their own process before any worker starts."""

from __future__ import annotations

from pathlib import Path

import pytest

import tb_explore.sweep.runner as runner
from tb_explore.sweep.spec import load_sweep
from tb_explore.sweep.warmup import kernels_cached, warm_up_kernels


def _sweep(tmp_path: Path, worlds: str = "[maze]", seeds: str = "[0, 1]"):
    path = tmp_path / "sweep.yaml"
    path.write_text(f"worlds: {worlds}\nseeds: {seeds}\ntime_limit: 5\n")
    return load_sweep(path, tmp_path / "out")


def test_warm_up_precedes_the_pool(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """With two workers and a cold cache the warm-up runs before the pool starts, with the
    runs the pool gets; one worker, or a warm cache, starts the pool without it."""
    calls: list[tuple[str, list[str]]] = []
    monkeypatch.setattr(
        runner, "warm_up_kernels", lambda todo: calls.append(("warm", [r.run_id for r in todo]))
    )
    monkeypatch.setattr(
        runner,
        "_run_pool",
        lambda todo, runs_dir, workers, on_done: calls.append(("pool", [r.run_id for r in todo])),
    )
    sweep = _sweep(tmp_path)
    ids = [r.run_id for r in sweep.runs]
    monkeypatch.setattr(runner, "kernels_cached", lambda: False)
    runner.run_sweep(sweep, tmp_path / "out", workers=2, progress=False)
    assert calls == [("warm", ids), ("pool", ids)]
    calls.clear()
    runner.run_sweep(sweep, tmp_path / "out", workers=1, progress=False)
    assert calls == [("pool", ids)]
    calls.clear()
    monkeypatch.setattr(runner, "kernels_cached", lambda: True)
    runner.run_sweep(sweep, tmp_path / "out", workers=2, progress=False)
    assert calls == [("pool", ids)]


def test_warm_up_on_ray_only_for_a_local_instance() -> None:
    """A cluster's machines have caches of their own: no warm-up for --address."""
    todo = [object(), object()]
    assert runner.needs_warm_up(todo, 2, "ray", None) == (not kernels_cached())
    assert runner.needs_warm_up(todo, 2, "ray", "10.0.0.1:6379") is False
    assert runner.needs_warm_up(todo[:1], 2, "local", None) is False


def test_warm_up_skips_a_run_that_cannot_start(tmp_path: Path) -> None:
    """The warm-up simulates the first run that starts (a missing world is skipped)."""
    sweep = _sweep(tmp_path, worlds="[no_such_world, maze]", seeds="[0]")
    assert warm_up_kernels(sweep.runs) == sweep.runs[1].run_id


MARKER = """
from pathlib import Path

from tb_explore import Twist


class Marker:
    def __init__(self, ctx):
        Path(__file__).with_name("built").write_text("in this process")

    def step(self, obs):
        return Twist.from_vw(0.0, 0.0)
"""


def test_warm_up_never_runs_the_sweeps_own_strategy(tmp_path: Path) -> None:
    """The warm-up drives the built-in frontier strategy on the first run's world: a user's
    strategy (which may crash its process) is never built in the sweep's process; and once it
    has run, numba's cache holds every core kernel (else every sweep would warm up again)."""
    (tmp_path / "marker.py").write_text(MARKER)
    path = tmp_path / "sweep.yaml"
    path.write_text("worlds: [maze]\nstrategies: [marker.py:Marker]\ntime_limit: 5\n")
    sweep = load_sweep(path, tmp_path / "out")
    assert warm_up_kernels(sweep.runs) == sweep.runs[0].run_id
    assert not (tmp_path / "built").exists()
    assert kernels_cached()
