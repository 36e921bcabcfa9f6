"""Progress bars for runs and sweeps, through ``tqdm.auto`` (a widget in notebooks).

A bar shows only when enabled and where someone watches: a terminal on stderr or a Jupyter
kernel; in a pipe or a log file it stays silent. ``--quiet`` passes ``enabled=False``.
Bars report on the simulated clock the run already has; they never drive the run.
"""

from __future__ import annotations

import sys
from typing import Any


def _watched() -> bool:
    """True on a terminal (stderr) or in a notebook kernel, where a bar can be seen."""
    if sys.stderr is not None and getattr(sys.stderr, "isatty", lambda: False)():
        return True
    try:
        from IPython import get_ipython  # type: ignore[import-not-found]
    except ImportError:
        return False
    shell = get_ipython()
    return shell is not None and "IPKernelApp" in getattr(shell, "config", {})


def _bar(enabled: bool, **kwargs: Any) -> Any:
    """A tqdm.auto bar, or None when disabled or unwatched."""
    if not (enabled and _watched()):
        return None
    from tqdm.auto import tqdm

    return tqdm(file=sys.stderr, dynamic_ncols=True, **kwargs)


class RunProgress:
    """A run's bar over simulated seconds: ``progress(t, coverage, state)`` moves it.

    The rate shown (sim s per wall s) is the real-time factor; the postfix shows the
    coverage so far and the strategy's state.
    """

    def __init__(self, total_s: float, label: str = "run", enabled: bool = True) -> None:
        self.total_s = float(total_s)
        self._bar = _bar(
            enabled,
            total=self.total_s,
            desc=label,
            unit="sim s",
            bar_format="{desc} {percentage:3.0f}%|{bar}| {n:.0f}/{total:.0f} s "
            "[{elapsed}<{remaining}, {rate_fmt}] {postfix}",
        )

    @property
    def enabled(self) -> bool:
        """True when the bar is shown."""
        return self._bar is not None

    def __call__(self, t: float, coverage: float, state: str) -> None:
        """Move the bar to simulated time ``t`` [s] with ``coverage`` (0..1) and ``state``."""
        if self._bar is None:
            return
        t = min(float(t), self.total_s)
        self._bar.set_postfix_str(f"coverage {100.0 * coverage:5.1f}% {state}", refresh=False)
        self._bar.update(t - self._bar.n)

    def close(self) -> None:
        """Close the bar (safe to call twice)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None


class SweepProgress:
    """A sweep's bar over finished runs: ``update(ok)`` counts one, failures shown."""

    def __init__(self, total_runs: int, enabled: bool = True, done: int = 0) -> None:
        self.total = int(total_runs)
        self.done = int(done)
        self.failed = 0
        self._bar = _bar(enabled, total=self.total, initial=self.done, desc="sweep", unit="run")
        if self._bar is not None:
            self._bar.set_postfix_str("0 failed", refresh=False)

    @property
    def enabled(self) -> bool:
        """True when the bar is shown."""
        return self._bar is not None

    def update(self, ok: bool) -> None:
        """Count one finished run (``ok`` False: it failed)."""
        self.done += 1
        self.failed += 0 if ok else 1
        if self._bar is not None:
            self._bar.set_postfix_str(f"{self.failed} failed", refresh=False)
            self._bar.update(1)

    def close(self) -> None:
        """Close the bar (safe to call twice)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None
