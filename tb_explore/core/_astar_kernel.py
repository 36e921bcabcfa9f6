"""The compiled inner loop of :class:`tb_explore.core.planning.AStarGrid`.

One A* search on a padded, flattened costmap, compiled by numba. It reproduces the
pure-Python search exactly, including its tie-breaks: the open list is a binary heap of
(f, g, cell) triples ordered lexicographically and maintained by the same sift-up and
sift-down steps as Python's ``heapq`` (so equal-cost paths come out the same), and every
cost is summed in the same order with the same IEEE operations (no fast-math).

Kept apart from planning.py so the compiled code is small and its cache (written next to
this file, or in numba's user cache when that is not writable) covers only this module.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

SQRT2 = math.sqrt(2.0)


@njit(cache=True)
def _less(fa: float, ga: float, na: int, fb: float, gb: float, nb: int) -> bool:
    """(fa, ga, na) < (fb, gb, nb) as Python compares tuples."""
    if fa != fb:
        return fa < fb
    if ga != gb:
        return ga < gb
    return na < nb


@njit(cache=True)
def _sift_down(hf, hg, hn, start, pos):  # type: ignore[no-untyped-def]
    """heapq._siftdown: move the item at ``pos`` up towards ``start`` while smaller."""
    f, g, n = hf[pos], hg[pos], hn[pos]
    while pos > start:
        parent = (pos - 1) >> 1
        if _less(f, g, n, hf[parent], hg[parent], hn[parent]):
            hf[pos], hg[pos], hn[pos] = hf[parent], hg[parent], hn[parent]
            pos = parent
            continue
        break
    hf[pos], hg[pos], hn[pos] = f, g, n


@njit(cache=True)
def _sift_up(hf, hg, hn, pos, end):  # type: ignore[no-untyped-def]
    """heapq._siftup: bubble the smaller child up to a leaf, then sift the item down."""
    start = pos
    f, g, n = hf[pos], hg[pos], hn[pos]
    child = 2 * pos + 1
    while child < end:
        right = child + 1
        if right < end and not _less(
            hf[child], hg[child], hn[child], hf[right], hg[right], hn[right]
        ):
            child = right
        hf[pos], hg[pos], hn[pos] = hf[child], hg[child], hn[child]
        pos = child
        child = 2 * pos + 1
    hf[pos], hg[pos], hn[pos] = f, g, n
    _sift_down(hf, hg, hn, start, pos)


@njit(cache=True)
def astar_search(  # type: ignore[no-untyped-def]
    cl: np.ndarray, wp: int, s: int, g: int, max_expansions: int
) -> np.ndarray:
    """Cells (flat padded indices) from ``s`` to ``g`` inclusive; empty if none found.

    ``cl`` is the padded flat cost (inf = blocked, the border is inf), ``wp`` the padded
    row length. Moves: 4 straight (cost of the entered cell) and 4 diagonal (sqrt 2 times
    it, both orthogonal neighbours passable); octile heuristic towards ``g``.
    """
    n = cl.shape[0]
    inf = np.inf
    best = np.full(n, inf)
    parent = np.full(n, -1, np.int64)
    best[s] = 0.0
    goal_r = g // wp
    goal_c = g - goal_r * wp
    k = SQRT2 - 2.0
    cap = 1024
    hf = np.empty(cap)
    hg = np.empty(cap)
    hn = np.empty(cap, np.int64)
    hf[0], hg[0], hn[0] = 0.0, 0.0, s
    size = 1
    expansions = 0
    found = False
    while size > 0:
        # pop
        gcost, node = hg[0], hn[0]
        size -= 1
        if size > 0:
            hf[0], hg[0], hn[0] = hf[size], hg[size], hn[size]
            _sift_up(hf, hg, hn, 0, size)
        if node == g:
            found = True
            break
        if gcost > best[node]:
            continue
        expansions += 1
        if expansions > max_expansions:
            return np.empty(0, np.int64)
        for i in range(8):
            if i < 4:
                off = 1 if i == 0 else (-1 if i == 1 else (wp if i == 2 else -wp))
                nb = node + off
                cn = cl[nb]
                if cn == inf:
                    continue
                ng = gcost + cn
            else:
                o1 = 1 if (i == 4 or i == 6) else -1
                o2 = wp if i < 6 else -wp
                nb = node + o1 + o2
                cn = cl[nb]
                if cn == inf or cl[node + o1] == inf or cl[node + o2] == inf:
                    continue
                ng = gcost + SQRT2 * cn
            if ng < best[nb]:
                best[nb] = ng
                parent[nb] = node
                r = nb // wp
                cc = nb - r * wp
                dr = r - goal_r if r > goal_r else goal_r - r
                dc = cc - goal_c if cc > goal_c else goal_c - cc
                m = dr if dr < dc else dc
                if size == cap:
                    cap *= 2
                    hf2 = np.empty(cap)
                    hg2 = np.empty(cap)
                    hn2 = np.empty(cap, np.int64)
                    hf2[:size] = hf[:size]
                    hg2[:size] = hg[:size]
                    hn2[:size] = hn[:size]
                    hf, hg, hn = hf2, hg2, hn2
                hf[size] = ng + dr + dc + k * m
                hg[size] = ng
                hn[size] = nb
                size += 1
                _sift_down(hf, hg, hn, 0, size - 1)
    if not found or parent[g] < 0:
        return np.empty(0, np.int64)
    count = 1
    node = g
    while node != s:
        node = parent[node]
        count += 1
    out = np.empty(count, np.int64)
    node = g
    for i in range(count - 1, -1, -1):
        out[i] = node
        node = parent[node]
    return out
