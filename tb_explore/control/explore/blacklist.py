"""The goal blacklist: points not to go to, revived when the map around them changes.

An entry remembers the map's signature around its point (free / occupied / unknown cell
counts, :meth:`~tb_explore.control.nav.Costmap.signature`); once enough cells changed class
there, the entry is lifted: something new can be seen or reached. Points are world x, y [m].
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

Signature = tuple[int, int, int]


@dataclass
class BlacklistEntry:
    """One blacklisted point."""

    x: float  # [m]
    y: float  # [m]
    stamp: float  # [s] when it was blacklisted
    signature: Signature = field(default=(0, 0, 0))  # the map around it then
    exhausted: bool = False  # reached and looked at repeatedly: only a map change revives it


class Blacklist:
    """Blacklisted points: ``radius`` [m] around each is avoided; ``change_cells`` map cells
    changing class around one lift it."""

    def __init__(self, radius: float, change_cells: int) -> None:
        self.radius = float(radius)  # [m]
        self.change_cells = int(change_cells)
        self.entries: list[BlacklistEntry] = []

    def __len__(self) -> int:
        return len(self.entries)

    def __iter__(self) -> Iterator[BlacklistEntry]:
        return iter(self.entries)

    def add(
        self, x: float, y: float, stamp: float, signature: Signature, exhausted: bool = False
    ) -> None:
        """Blacklist world point x, y [m] at ``stamp`` [s] with the map's signature there."""
        self.entries.append(BlacklistEntry(x, y, stamp, signature, exhausted))

    def contains(self, x: float, y: float) -> bool:
        """Whether world point x, y [m] lies within ``radius`` of an entry."""
        r = self.radius
        return any(math.hypot(b.x - x, b.y - y) <= r for b in self.entries)

    def refresh(self, signature_of: Callable[[float, float], Signature]) -> list[BlacklistEntry]:
        """Lift the entries whose surroundings changed (``signature_of(x, y)`` gives the map's
        signature now); returns the lifted ones."""
        keep, lifted = [], []
        for b in self.entries:
            sig = signature_of(b.x, b.y)
            change = sum(abs(p - q) for p, q in zip(sig, b.signature, strict=True)) // 2
            (keep if change < self.change_cells else lifted).append(b)
        self.entries = keep
        return lifted

    def retry_oldest(self) -> BlacklistEntry | None:
        """Remove and return the oldest entry that is not exhausted (None if there is none)."""
        retry = [b for b in self.entries if not b.exhausted]
        if not retry:
            return None
        oldest = min(retry, key=lambda b: b.stamp)
        self.entries.remove(oldest)
        return oldest
