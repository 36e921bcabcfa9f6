"""Ctrl-C during a run: the first one stops the run, none loses it.

While :func:`guarded` is active (the CLI's and the API's run, from the first tick until the
outputs are written), the first SIGINT raises ``KeyboardInterrupt`` as usual, unless the run
has already ended (:func:`hold`): from then on, and after the first, a SIGINT is only noted,
so the run ends, its bag closes and every output is written whatever the user presses.
Outside the main thread, or where SIGINT is not Python's default, nothing changes.
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

_state: dict[str, Any] = {"active": False, "held": False, "count": 0}


def _handler(signum: int, frame: Any) -> None:
    _state["count"] += 1
    if _state["count"] == 1 and not _state["held"]:
        _state["held"] = True
        raise KeyboardInterrupt
    sys.stderr.write("\ntb-explore: finishing the run's outputs, please wait\n")


def hold() -> None:
    """From now on a SIGINT no longer interrupts (the run is over: its outputs come next)."""
    _state["held"] = True


def interrupted() -> bool:
    """Whether a SIGINT arrived while guarded."""
    return bool(_state["count"])


@contextmanager
def guarded() -> Iterator[None]:
    """Install the handler for the duration (main thread only; nested calls share it)."""
    if _state["active"] or threading.current_thread() is not threading.main_thread():
        yield
        return
    if signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        yield  # someone chose otherwise (a sweep worker ignores SIGINT): leave it so
        return
    previous = signal.signal(signal.SIGINT, _handler)
    _state.update(active=True, held=False, count=0)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        _state.update(active=False, held=False)
