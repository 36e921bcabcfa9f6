"""Progress bars through tqdm: shown when enabled and watched, silent otherwise."""

from __future__ import annotations

import pytest

from tb_explore import progress
from tb_explore.progress import RunProgress, SweepProgress


@pytest.fixture
def watched(monkeypatch: pytest.MonkeyPatch) -> None:
    """Pretend stderr is a terminal."""
    monkeypatch.setattr(progress, "_watched", lambda: True)


def test_run_bar_shows_time_coverage_and_state(watched: None, capsys) -> None:
    """The run bar reaches the simulated time given, with coverage and state in its postfix."""
    bar = RunProgress(900.0, "maze/frontier", enabled=True)
    assert bar.enabled
    bar(450.0, 0.5, "navigate")
    bar.close()
    bar.close()
    err = capsys.readouterr().err
    assert "maze/frontier" in err
    assert "450/900 s" in err
    assert "coverage  50.0% navigate" in err


def test_run_bar_clamps_past_the_total(watched: None, capsys) -> None:
    """A stamp past the total fills the bar and goes no further."""
    bar = RunProgress(10.0, "x", enabled=True)
    bar(12.0, 1.0, "done")
    assert bar._bar.n == 10.0
    bar.close()
    assert "10/10 s" in capsys.readouterr().err


def test_sweep_bar_counts_runs_and_failures(watched: None, capsys) -> None:
    """The sweep bar counts finished runs and failures, starting from runs already done."""
    bar = SweepProgress(3, enabled=True, done=1)
    bar.update(True)
    bar.update(False)
    assert (bar.done, bar.failed) == (3, 1)
    bar.close()
    err = capsys.readouterr().err
    assert "3/3" in err
    assert "1 failed" in err


@pytest.mark.parametrize(
    "make", [lambda: RunProgress(5.0, "r", False), lambda: SweepProgress(2, False)]
)
def test_disabled_bars_are_silent(watched: None, capsys, make) -> None:
    """enabled=False (--quiet) prints nothing."""
    bar = make()
    assert not bar.enabled
    if isinstance(bar, RunProgress):
        bar(1.0, 0.1, "spin")
    else:
        bar.update(True)
    bar.close()
    assert capsys.readouterr().err == ""


def test_unwatched_stderr_is_silent(capsys) -> None:
    """In a pipe (pytest's captured stderr is no terminal) an enabled bar stays silent."""
    bar = RunProgress(5.0, "r", True)
    bar(1.0, 0.1, "spin")
    bar.close()
    assert not bar.enabled
    assert capsys.readouterr().err == ""
