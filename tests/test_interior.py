"""core.interior.unknown_behind: the same answers as the numpy growth it replaces, and known
answers."""

from __future__ import annotations

import numpy as np

from tb_explore.core.interior import unknown_behind
from tb_explore.core.planning import grow4


def _numpy_unknown_behind(space, roomy, obstacles, known_free, cells, window, steps):
    r0, r1, c0, c1 = window
    sp = space[r0:r1, c0:c1]
    ro = roomy[r0:r1, c0:c1]
    reach = np.zeros_like(sp)
    reach[cells[:, 0] - r0, cells[:, 1] - c0] = True
    reach &= sp
    found = bool((reach & ro).any())
    for _ in range(steps):
        if found:
            break
        grow = grow4(reach) & sp
        if np.array_equal(grow, reach):
            break
        reach = grow
        found = bool((reach & ro).any())
    if found:
        return True, 0, 0
    mask = np.zeros(sp.shape, bool)
    mask[cells[:, 0] - r0, cells[:, 1] - c0] = True
    ring = grow4(reach | mask) & ~reach
    n_obst = int((ring & obstacles[r0:r1, c0:c1]).sum())
    n_free = int((ring & known_free[r0:r1, c0:c1]).sum())
    return False, n_obst, n_free


def test_equals_numpy_growth() -> None:
    rng = np.random.default_rng(3)
    answers = set()
    for _ in range(300):
        h, w = (int(v) for v in rng.integers(8, 40, 2))
        obstacles = rng.random((h, w)) < 0.25
        unknown = (rng.random((h, w)) < 0.6) & ~obstacles
        known_free = ~unknown & ~obstacles
        roomy = unknown & (rng.random((h, w)) < rng.choice([0.0, 0.02, 0.1]))
        n = int(rng.integers(1, 8))
        cells = np.stack([rng.integers(0, h, n), rng.integers(0, w, n)], axis=1)
        steps = int(rng.integers(0, 12))
        r0 = max(int(cells[:, 0].min()) - steps - 2, 0)
        r1 = min(int(cells[:, 0].max()) + steps + 3, h)
        c0 = max(int(cells[:, 1].min()) - steps - 2, 0)
        c1 = min(int(cells[:, 1].max()) + steps + 3, w)
        args = (unknown, roomy, obstacles, known_free, cells, (r0, r1, c0, c1), steps)
        got = unknown_behind(*args)
        assert got == _numpy_unknown_behind(*args)
        answers.add(got[0])
    assert answers == {True, False}


def test_box_inside_seen_through_a_gap() -> None:
    """A 3x3 unknown pocket inside a walled box: never roomy; the ring is the walls."""
    obstacles = np.zeros((12, 12), bool)
    obstacles[3:8, 3:8] = True
    obstacles[4:7, 4:7] = False
    unknown = np.zeros((12, 12), bool)
    unknown[4:7, 4:7] = True
    known_free = ~unknown & ~obstacles
    cells = np.array([[5, 5]])
    found, n_obst, n_free = unknown_behind(
        unknown, np.zeros_like(unknown), obstacles, known_free, cells, (0, 12, 0, 12), 5
    )
    assert (found, n_obst, n_free) == (False, 12, 0)  # the 12 wall cells 4-adjacent
    roomy = np.zeros_like(unknown)
    roomy[4, 6] = True
    assert unknown_behind(unknown, roomy, obstacles, known_free, cells, (0, 12, 0, 12), 2)[0]
    assert not unknown_behind(unknown, roomy, obstacles, known_free, cells, (0, 12, 0, 12), 1)[0]
