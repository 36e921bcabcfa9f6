"""The package's one gateway to PyBullet: its import, with its C-level chatter kept off the
terminal and what matters turned into log warnings.

PyBullet writes straight to file descriptors 1 and 2 (its "pybullet build time" line at
import, ``b3Warning``/``b3Printf`` lines while loading and stepping), bypassing Python's
``sys.stdout``. ``captured()`` points both descriptors at a temporary file for the length of
a ``with`` block, then reads what was written and logs the lines that report a problem
(missing files, bad inertia, errors) as warnings. With ``verbose`` nothing is captured.

Import pybullet only from here: ``from tb_explore.sim.pybullet_gateway import pybullet``.
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import logging
import os
import re
import sys
import tempfile
import threading
from collections.abc import Callable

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
_tmp = None  # one capture file per process, reused (only its descriptor is used)
_flush: Callable[[], None] | None = None  # flushes C stdio's stdout and stderr


def _capture_fd() -> int:
    """The descriptor of the capture file (empty, at offset 0, between captures)."""
    global _tmp
    if _tmp is None:
        _tmp = tempfile.TemporaryFile()  # noqa: SIM115  (kept open for the process, reused)
        atexit.register(_tmp.close)
    return _tmp.fileno()


def _make_flush() -> Callable[[], None]:
    """A function flushing C stdio's stdout and stderr (all streams where they have no name).

    ``fflush(NULL)`` walks and locks every open stream; flushing the two streams that write
    to descriptors 1 and 2 is all a capture needs.
    """
    try:
        libc = ctypes.CDLL(None)
    except OSError:  # pragma: no cover - exotic platforms
        return lambda: None
    fflush = libc.fflush
    fflush.argtypes = [ctypes.c_void_p]
    for names in (("stdout", "stderr"), ("__stdoutp", "__stderrp")):  # glibc/musl, BSD/macOS
        try:
            out, err = (ctypes.c_void_p.in_dll(libc, name).value for name in names)
        except ValueError:
            continue
        if out and err:

            def flush_two(out: int = out, err: int = err) -> None:
                fflush(out)
                fflush(err)

            return flush_two
    return lambda: fflush(None)  # pragma: no cover - no stream symbols


def _flush_c_stdio() -> None:
    """Flush C stdio buffers so nothing buffered escapes after the descriptors are restored."""
    global _flush
    if _flush is None:
        _flush = _make_flush()
    _flush()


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


class captured:  # noqa: N801  (named like a function: it is used as ``with captured():``)
    """Capture fds 1 and 2 for the block (no-op when verbose, nested or off the main thread).

    A class rather than a generator context manager: it is entered once per ``advance``
    (10 times per simulated second), so its cost counts; nothing is read back unless
    something was written.
    """

    __slots__ = ("_on", "_saved")

    def __init__(self, verbose: bool = False) -> None:
        self._on = not verbose and threading.current_thread() is threading.main_thread()
        self._saved: tuple[int, int] | None = None

    def __enter__(self) -> None:
        global _depth
        if not self._on:
            return
        with _lock:
            nested = _depth > 0
            _depth += 1
        if nested:
            return
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(Exception):
                stream.flush()
        _flush_c_stdio()
        fd = _capture_fd()
        saved = (os.dup(1), os.dup(2))
        self._saved = saved
        try:
            os.dup2(fd, 1)
            os.dup2(fd, 2)
        except BaseException:
            self._restore()
            raise

    def __exit__(self, *exc: object) -> None:
        if self._on:
            self._restore()

    def _restore(self) -> None:
        global _depth
        saved = self._saved
        self._saved = None
        if saved is None:  # nested (or entered off): only the depth to undo
            with _lock:
                _depth -= 1
            return
        try:
            _flush_c_stdio()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
        finally:
            os.close(saved[0])
            os.close(saved[1])
            with _lock:
                _depth -= 1
            fd = _capture_fd()
            size = os.lseek(fd, 0, os.SEEK_CUR)  # fds 1 and 2 shared this offset
            if size > 0:
                os.lseek(fd, 0, os.SEEK_SET)
                chunks = []
                while len(got := os.read(fd, 1 << 16)) > 0:
                    chunks.append(got)
                os.lseek(fd, 0, os.SEEK_SET)
                os.ftruncate(fd, 0)
                text = b"".join(chunks).decode("utf-8", errors="replace")
                if text:
                    report(text)


with captured():
    import pybullet  # noqa: E402  (the only import of pybullet in the package)

__all__ = ["captured", "pybullet", "report"]
