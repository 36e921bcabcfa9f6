"""Keep PyBullet's C-level chatter off the terminal, and turn what matters into log warnings.

PyBullet writes straight to file descriptors 1 and 2 (its "pybullet build time" line at
import, ``b3Warning``/``b3Printf`` lines while loading and stepping), bypassing Python's
``sys.stdout``. ``captured()`` points both descriptors at a temporary file for the length of
a ``with`` block, then reads what was written and logs the lines that report a problem
(missing files, bad inertia, errors) as warnings. With ``verbose`` nothing is captured.

Import pybullet only from here: ``from tb_explore.sim.quiet import pybullet``.
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import os
import re
import sys
import tempfile
import threading
from collections.abc import Iterator

log = logging.getLogger("tb_explore.sim.pybullet")

# Lines that say something went wrong (everything else is noise: build time, thread starts).
_PROBLEM = re.compile(
    r"(b3Warning|b3Error|error|warning|cannot|can't|could not|couldn't|failed|not found|"
    r"missing|invalid|inertia|no such file|unsupported)",
    re.IGNORECASE,
)
# Known harmless lines even though they contain a problem word.
_HARMLESS = re.compile(r"(pybullet build time|startThreads|argv\[0\]|numActiveThreads)")
# b3Warning prints a "file:line" location line before the message: fold it into the next one.
_LOCATION = re.compile(r"^(b3Warning|b3Error)\[.*\]:?\s*$")

_lock = threading.Lock()
_depth = 0
_libc: ctypes.CDLL | None = None
_tmp = None  # one capture file per process, reused


def _capture_file():
    """The (emptied) capture file."""
    global _tmp
    if _tmp is None:
        _tmp = tempfile.TemporaryFile()  # noqa: SIM115  (kept open for the process, reused)
    _tmp.seek(0)
    _tmp.truncate()
    return _tmp


def _flush_c_stdio() -> None:
    """Flush C stdio buffers so nothing buffered escapes after the descriptors are restored."""
    global _libc
    try:
        if _libc is None:
            _libc = ctypes.CDLL(None)
        _libc.fflush(None)
    except (OSError, AttributeError):  # pragma: no cover - exotic platforms
        pass


def report(text: str) -> list[str]:
    """Log the problem lines of captured PyBullet output as warnings; return them."""
    problems: list[str] = []
    pending = ""
    for raw in text.splitlines():
        line = raw.strip()
        if not line:
            continue
        if _LOCATION.match(line):
            pending = line
            continue
        if (pending or _PROBLEM.search(line)) and not _HARMLESS.search(line):
            msg = f"{pending} {line}".strip() if pending else line
            problems.append(msg)
            log.warning("pybullet: %s", msg)
        pending = ""
    return problems


@contextlib.contextmanager
def captured(verbose: bool = False) -> Iterator[None]:
    """Capture fds 1 and 2 for the block (no-op when verbose, nested or off the main thread)."""
    global _depth
    if verbose or threading.current_thread() is not threading.main_thread():
        yield
        return
    with _lock:
        nested = _depth > 0
        _depth += 1
    if nested:
        try:
            yield
        finally:
            with _lock:
                _depth -= 1
        return
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    _flush_c_stdio()
    tmp = _capture_file()
    saved = (os.dup(1), os.dup(2))
    try:
        os.dup2(tmp.fileno(), 1)
        os.dup2(tmp.fileno(), 2)
        try:
            yield
        finally:
            _flush_c_stdio()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
    finally:
        os.close(saved[0])
        os.close(saved[1])
        with _lock:
            _depth -= 1
        tmp.seek(0)
        text = tmp.read().decode("utf-8", errors="replace")
        if text:
            report(text)


with captured():
    import pybullet  # noqa: E402  (the only import of pybullet in the package)

__all__ = ["captured", "pybullet", "report"]
