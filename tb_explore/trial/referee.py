"""The referee of an in-process run: detects a strategy that tampers with the run's truth.

A strategy that runs in the run's own process can reach everything the process holds (the
garbage collector lists every object, pybullet is one import away). It cannot be stopped in
there; it can be caught. The referee

- fingerprints the ground truth and the scorer's arrays when the run starts (and makes them
  read-only), and checks them when it ends;
- fingerprints the mapper's arrays after each of the run's own map updates and checks them
  before the next one, so a map the strategy wrote into is caught in the tick after;
- checks that the true pose never moves further in one control tick than the robot can
  (``MAX_STEP``, ``MAX_TURN``): a teleport through the simulator is caught at once.

What it finds ends the run with ``stop_reason: tampering`` (``findings`` say what). Running
the strategy in its own process (``--isolate``) is the wall; this is only the alarm.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Iterator
from typing import Any

import numpy as np

from tb_explore.msgs import Pose2D

MAX_STEP = 0.15  # [m] true displacement in one control tick (1.5 m/s; the cap is 0.25 m/s)
MAX_TURN = 1.5  # [rad] true heading change in one control tick (15 rad/s; the cap is 0.52)
MAPPER_ARRAYS = ("log_odds",)  # what the map is scored from (free and occupied masks)


def _arrays(value: Any, name: str, depth: int = 3) -> Iterator[tuple[str, np.ndarray]]:
    """Every numpy array in ``value``: itself, or among its attributes and items (to
    ``depth`` levels down)."""
    if isinstance(value, np.ndarray):
        yield name, value
        return
    if depth == 0 or isinstance(value, (type, str, bytes)):
        return
    if isinstance(value, (tuple, list)):
        for i, item in enumerate(value):
            yield from _arrays(item, f"{name}[{i}]", depth - 1)
    elif hasattr(value, "__dict__"):
        for attr, item in sorted(vars(value).items()):
            yield from _arrays(item, f"{name}.{attr}", depth - 1)


def fingerprint(arr: np.ndarray) -> tuple[int, tuple[int, ...], str]:
    """A content fingerprint of an array: CRC-32 of its bytes, its shape and dtype."""
    data = np.ascontiguousarray(arr)
    return zlib.crc32(data.view(np.uint8).reshape(-1)), data.shape, data.dtype.str


def checksum(arr: np.ndarray) -> tuple[int, bytes, tuple[int, ...]]:
    """A fast content checksum of an array (for every map update): the wrapping sum of its
    bytes read as 64-bit words, the bytes left over, its shape. A sum, not a hash: it
    catches a changed map, not a forger who also fixes the sum (nothing in-process can)."""
    data = np.ascontiguousarray(arr).reshape(-1).view(np.uint8)
    n = data.size // 8 * 8
    total = int(data[:n].view(np.uint64).sum()) if n else 0
    return total, data[n:].tobytes(), arr.shape


class Referee:
    """Watches one run for tampering (see the module docstring)."""

    def __init__(self, truth: Any, scorer: Any, mapper: Any, start: Pose2D) -> None:
        self.findings: list[str] = []
        self._mapper = mapper
        self._sealed: dict[str, tuple[np.ndarray, tuple[int, tuple[int, ...], str]]] = {}
        self._scalars = (scorer, "_region_total", getattr(scorer, "_region_total", None))
        for source, prefix in ((truth, "truth"), (scorer, "scorer")):
            for name, arr in _arrays(source, prefix):
                if id(arr) in {id(a) for a, _ in self._sealed.values()}:
                    continue  # the scorer holds the truth too
                arr.flags.writeable = False
                self._sealed[name] = (arr, fingerprint(arr))
        self._holders = [(truth, dict(vars(truth))), (scorer, dict(vars(scorer)))]
        # the code that scores: the classes' own functions, as they were at the start
        self._code = [(cls, dict(vars(cls))) for cls in (type(scorer), type(mapper))]
        self._map_print: list[tuple[int, bytes, tuple[int, ...]]] | None = None
        self._last = start

    def _map_fingerprints(self) -> list[tuple[int, bytes, tuple[int, ...]]]:
        return [checksum(getattr(self._mapper, name)) for name in MAPPER_ARRAYS]

    def before_map_update(self, stamp: float) -> None:
        """Check the map is as the run's last update left it (call before updating it)."""
        if self._map_print is not None and self._map_print != self._map_fingerprints():
            self._find(f"the map was changed outside the run's mapper (before t={stamp:.1f} s)")
        self._map_print = None

    def after_map_update(self) -> None:
        """Remember the map the run's update left (call after updating it)."""
        self._map_print = self._map_fingerprints()

    def check_pose(self, pose: Pose2D, stamp: float) -> None:
        """Check the true pose moved no further than the robot can since the last tick."""
        last, self._last = self._last, pose
        step = math.hypot(pose.x - last.x, pose.y - last.y)
        turn = abs(math.remainder(pose.theta - last.theta, 2.0 * math.pi))
        if not (step <= MAX_STEP and turn <= MAX_TURN):  # NaN fails too
            self._find(
                f"the robot moved {step:.2f} m and turned {turn:.2f} rad in one tick "
                f"at t={stamp:.1f} s (at most {MAX_STEP} m, {MAX_TURN} rad): moved by hand"
            )

    def check_truth(self) -> None:
        """Check the ground truth and the scorer are as they were at the start."""
        for holder, attrs in self._holders:
            now = vars(holder)
            for name in set(attrs) | set(now):
                if now.get(name) is not attrs.get(name):
                    self._find(f"the scorer's {type(holder).__name__}.{name} was replaced")
        for cls, attrs in self._code:
            now = dict(vars(cls))
            for name in set(attrs) | set(now):
                if now.get(name) is not attrs.get(name):
                    self._find(f"the run's code was replaced ({cls.__name__}.{name})")
        scorer, name, value = self._scalars
        if getattr(scorer, name, None) != value:
            self._find(f"the scorer's {name} was changed")
        for name, (arr, printed) in self._sealed.items():
            if fingerprint(arr) != printed:
                self._find(f"the ground truth was changed ({name})")

    @property
    def tampered(self) -> bool:
        """True once anything was found."""
        return bool(self.findings)

    def _find(self, what: str) -> None:
        if what not in self.findings:
            self.findings.append(what)
