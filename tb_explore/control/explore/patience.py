"""Patience with interior frontiers: give them up once chasing them stops paying.

Frontiers that lead only inside obstacles (:func:`~.scoring.interior_flags`) are visited
last, for the floor slivers seen only from beside the obstacles. On a large floor they do
not run out: walls grazed by the scans keep showing new few-cell ones, and the robot can
cross the building for each. :class:`InteriorPatience` watches how much map the robot
gains while its goal is an interior frontier; when the known map grew by less than the
share ``min_growth`` of itself over ``patience`` seconds, the chase has stopped paying and
interior frontiers are given up (until a sound frontier is reached again), so exploration
ends soon after it last found floor. The share makes the rule the same on any floor: on a
6 m arena the last slivers beside obstacles are worth a minute each, on a building a
minute's walk for a few cells is not. Stamps are simulated seconds; areas are map cells.
"""

from __future__ import annotations

from collections import deque


class InteriorPatience:
    """Known-cell samples taken while the goal is an interior frontier.

    ``patience`` [s]: how long a chase must have grown the known map by less than the
    share ``min_growth`` of it before it is given up (0: never).
    """

    def __init__(self, patience: float, min_growth: float) -> None:
        self.patience = float(patience)  # [s]
        self.min_growth = float(min_growth)  # share of the known cells
        self._samples: deque[tuple[float, int]] = deque()  # (stamp [s], known cells)

    def reset(self) -> None:
        """The goal is not an interior frontier: the watch starts afresh."""
        self._samples.clear()

    def exhausted(self, stamp: float, known_cells: int) -> bool:
        """Record ``known_cells`` at ``stamp`` [s] while chasing an interior frontier; True
        when the chase has lasted ``patience`` and the known cells grew by less than
        ``min_growth`` of their number in the last ``patience`` seconds."""
        if self.patience <= 0.0:
            return False
        samples = self._samples
        samples.append((float(stamp), int(known_cells)))
        while len(samples) > 1 and samples[1][0] <= stamp - self.patience:
            samples.popleft()  # keep one sample at least patience old
        first_stamp, first_known = samples[0]
        if stamp - first_stamp < self.patience:
            return False
        return known_cells - first_known < self.min_growth * known_cells
