"""The compiled frontier grouping against its numpy formulation, field for field."""

import numpy as np
import pytest

from tb_explore.core._frontier_kernel import frontier_groups
from tb_explore.core.frontier import Frontier, frontier_search, label_components


def _shift(a: np.ndarray, dr: int, dc: int) -> np.ndarray:
    """out[r, c] = a[r + dr, c + dc] (False outside)."""
    h, w = a.shape
    out = np.zeros_like(a)
    out[max(0, -dr) : h - max(0, dr), max(0, -dc) : w - max(0, dc)] = a[
        max(0, dr) : h - max(0, -dr), max(0, dc) : w - max(0, -dc)
    ]
    return out


def reference_frontiers(
    free: np.ndarray, unknown: np.ndarray, dist: np.ndarray, min_size: int, goal_radius: int
) -> list[Frontier]:
    """The frontiers of :func:`frontier_search` after its wavefront, in plain numpy."""
    h, w = free.shape
    reached = np.isfinite(dist)
    free_labels, _ = label_components(free, 8)
    ids = np.unique(free_labels[reached])
    region = np.isin(free_labels, ids[ids >= 0])
    near = np.zeros_like(region)
    for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        near |= _shift(region, dr, dc)
    fmask = unknown & near
    labels, n = label_components(fmask, 8)
    fr, fc = np.nonzero(fmask)
    lab = labels[fr, fc]
    order = np.argsort(lab, kind="stable")
    bounds = np.searchsorted(lab[order], np.arange(n + 1))
    g = goal_radius
    rr, cc = np.mgrid[-g : g + 1, -g : g + 1]
    keep = rr * rr + cc * cc <= g * g
    disc = np.stack([rr[keep], cc[keep]], axis=1)
    out = []
    for k in range(n):
        sel = order[bounds[k] : bounds[k + 1]]
        if sel.size < min_size:
            continue
        cells = np.stack([fr[sel], fc[sel]], axis=1)
        win = np.zeros((h, w), bool)
        pr = (cells[:, 0][:, None] + disc[None, :, 0]).ravel()
        pc = (cells[:, 1][:, None] + disc[None, :, 1]).ravel()
        ok = (pr >= 0) & (pr < h) & (pc >= 0) & (pc < w)
        win[pr[ok], pc[ok]] = True
        opened = region | unknown
        local = win & opened
        side = np.zeros_like(local)
        side[cells[:, 0], cells[:, 1]] = True
        for _ in range(g):  # one move more each round, corners not cut
            grown = side.copy()
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    step = _shift(side, -dr, -dc)
                    if dr and dc:
                        step &= _shift(opened, 0, -dc) & _shift(opened, -dr, 0)
                    grown |= step
            side = grown & local
        win = side & reached
        if not win.any():
            continue
        cr, ccs = np.nonzero(win)
        cd = dist[cr, ccs]
        cen = cells.mean(axis=0)
        best = int(np.argmin(cd))
        mid = int(np.argmin((cr - cen[0]) ** 2 + (ccs - cen[1]) ** 2))
        out.append(
            Frontier(
                cells=cells,
                size=int(sel.size),
                centroid=(float(cen[0]), float(cen[1])),
                goal_cell=(int(cr[best]), int(ccs[best])),
                distance=float(cd[best]),
                middle_cell=(int(cr[mid]), int(ccs[mid])),
                middle_distance=float(cd[mid]),
            )
        )
    out.sort(key=lambda f: (f.distance, f.goal_cell))
    return out


def random_map(rng: np.random.Generator, h: int, w: int) -> tuple[np.ndarray, ...]:
    """Blobs of free, unknown and occupied cells (smoothed noise), and a passable subset."""
    noise = rng.random((h + 4, w + 4))
    smooth = sum(noise[i : i + h, j : j + w] for i in range(5) for j in range(5)) / 25.0
    free = smooth < np.quantile(smooth, 0.55)
    occupied = ~free & (rng.random((h, w)) < 0.3)
    unknown = ~free & ~occupied
    passable = free & (rng.random((h, w)) < 0.9)
    return free, unknown, passable


def assert_same(got: list[Frontier], want: list[Frontier]) -> None:
    assert len(got) == len(want)
    for a, b in zip(got, want, strict=True):
        assert a.cells.dtype == b.cells.dtype
        assert np.array_equal(a.cells, b.cells)
        assert (a.size, a.goal_cell, a.middle_cell) == (b.size, b.goal_cell, b.middle_cell)
        # the floats bit for bit (== on floats, and their reprs)
        assert repr(a.centroid) == repr(b.centroid)
        assert repr((a.distance, a.middle_distance)) == repr((b.distance, b.middle_distance))
        assert type(a.size) is int and type(a.distance) is float


@pytest.mark.parametrize("seed", range(12))
def test_kernel_matches_numpy_on_random_grids(seed: int) -> None:
    rng = np.random.default_rng(seed)
    h, w = int(rng.integers(20, 90)), int(rng.integers(20, 90))
    free, unknown, passable = random_map(rng, h, w)
    rows, cols = np.nonzero(passable)
    i = int(rng.integers(rows.size))
    min_size = int(rng.integers(1, 4))
    radius = int(rng.integers(1, 8))
    fs = frontier_search(
        free, unknown, (rows[i], cols[i]), min_size, passable=passable, goal_radius=radius
    )
    want = reference_frontiers(free, unknown & ~free, fs.distance, min_size, radius)
    assert len(want) > 0 or seed > 6  # most maps have frontiers: the comparison is not empty
    assert_same(fs.frontiers, want)


def test_kernel_ties_pick_the_first_cell_in_row_major_order() -> None:
    """An open room: many reached cells share a distance and a centroid distance."""
    free = np.zeros((12, 12), bool)
    free[2:10, 2:10] = True
    unknown = ~free
    fs = frontier_search(free, unknown, (5, 5), 1, goal_radius=3)
    want = reference_frontiers(free, unknown, fs.distance, 1, 3)
    assert len(want) == 1
    assert_same(fs.frontiers, want)


def test_kernel_on_grids_without_frontiers() -> None:
    free = np.ones((6, 7), bool)
    unknown = np.zeros((6, 7), bool)
    dist = np.full((6, 7), np.inf)
    dist[3, 3] = 0.0
    cells, bounds, cen, goal, mid, goal_d, mid_d = frontier_groups(free, unknown, dist, 1, 2)
    assert cells.shape == (0, 2) and bounds.tolist() == [0]
    assert cen.shape == (0, 2) and goal_d.shape == (0,)
    unknown[0, :] = True  # next to the free region, but no reached cell within radius 1
    free[0, :] = False
    _, bounds, *_ = frontier_groups(free, unknown, dist, 1, 1)
    assert bounds.tolist() == [0]
    _, bounds, _, goal, *_ = frontier_groups(free, unknown, dist, 1, 3)
    assert bounds.tolist() == [0, 7] and goal.tolist() == [[3, 3]]
