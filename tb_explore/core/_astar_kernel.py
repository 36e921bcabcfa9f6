"""The compiled inner loop of :class:`tb_explore.core.planning.AStarGrid`.

One A* search on a padded, flattened costmap, compiled by numba. It reproduces the
pure-Python search exactly, including its tie-breaks: the open list is a binary heap of
(f, g, cell) triples ordered lexicographically and maintained by the same sift-up and
sift-down steps as Python's ``heapq`` (so equal-cost paths come out the same), and every
cost is summed in the same order with the same IEEE operations (no fast-math). Each
triple is one row of a float64 array (a cell index is exact in float64) and the heap
steps are written out in the search loop.

Kept apart from planning.py so the compiled code is small and its cache (written next to
this file, or in numba's user cache when that is not writable) covers only this module.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

SQRT2 = math.sqrt(2.0)


@njit(cache=True, inline="always")
def _less(fa: float, ga: float, na: float, fb: float, gb: float, nb: float) -> bool:
    """(fa, ga, na) < (fb, gb, nb) as Python compares tuples."""
    if fa != fb:
        return fa < fb
    if ga != gb:
        return ga < gb
    return na < nb


@njit(cache=True, inline="always")
def _sift_down(hk, pos, f, g, n) -> None:  # type: ignore[no-untyped-def]
    """heapq's ``_siftdown(heap, 0, pos)`` for the item (f, g, n) on the heap rows ``hk``:
    parents greater than the item move down into the hole at ``pos``; the item takes the
    place left."""
    while pos > 0:
        par = (pos - 1) >> 1
        if _less(f, g, n, hk[par, 0], hk[par, 1], hk[par, 2]):
            hk[pos, 0] = hk[par, 0]
            hk[pos, 1] = hk[par, 1]
            hk[pos, 2] = hk[par, 2]
            pos = par
            continue
        break
    hk[pos, 0] = f
    hk[pos, 1] = g
    hk[pos, 2] = n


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
    hk = np.empty((cap, 3))  # (f, g, node) of each heap item
    hk[0, 0] = 0.0
    hk[0, 1] = 0.0
    hk[0, 2] = s
    size = 1
    expansions = 0
    found = False
    while size > 0:
        gcost = hk[0, 1]
        node = int(hk[0, 2])
        size -= 1
        if size > 0:
            # heapq.heappop: the last item to the root, then _siftup(0)
            f0 = hk[size, 0]
            g0 = hk[size, 1]
            n0 = hk[size, 2]
            pos = 0
            child = 1
            while child < size:
                right = child + 1
                if right < size:
                    fc, gc, nc_ = hk[child, 0], hk[child, 1], hk[child, 2]
                    if not _less(fc, gc, nc_, hk[right, 0], hk[right, 1], hk[right, 2]):
                        child = right
                hk[pos, 0] = hk[child, 0]
                hk[pos, 1] = hk[child, 1]
                hk[pos, 2] = hk[child, 2]
                pos = child
                child = 2 * pos + 1
            _sift_down(hk, pos, f0, g0, n0)
        if node == g:
            found = True
            break
        if gcost > best[node]:
            continue
        expansions += 1
        if expansions > max_expansions:
            return np.empty(0, np.int64)
        nr = node // wp  # the node's row and column; a neighbour's are nr + dr0, nc + dc0
        nc = node - nr * wp
        for i in range(8):
            if i < 4:
                if i == 0:
                    off, dr0, dc0 = 1, 0, 1
                elif i == 1:
                    off, dr0, dc0 = -1, 0, -1
                elif i == 2:
                    off, dr0, dc0 = wp, 1, 0
                else:
                    off, dr0, dc0 = -wp, -1, 0
                nb = node + off
                cn = cl[nb]
                if cn == inf:
                    continue
                ng = gcost + cn
            else:
                o1 = 1 if (i == 4 or i == 6) else -1
                o2 = wp if i < 6 else -wp
                dc0 = o1
                dr0 = 1 if i < 6 else -1
                nb = node + o1 + o2
                cn = cl[nb]
                if cn == inf or cl[node + o1] == inf or cl[node + o2] == inf:
                    continue
                ng = gcost + SQRT2 * cn
            if ng < best[nb]:
                best[nb] = ng
                parent[nb] = node
                r = nr + dr0
                cc = nc + dc0
                dr = r - goal_r if r > goal_r else goal_r - r
                dc = cc - goal_c if cc > goal_c else goal_c - cc
                m = dr if dr < dc else dc
                if size == cap:
                    cap *= 2
                    hk2 = np.empty((cap, 3))
                    hk2[:size] = hk[:size]
                    hk = hk2
                fn = ng + dr + dc + k * m
                # heapq.heappush: append, then _siftdown(0, size)
                _sift_down(hk, size, fn, ng, float(nb))
                size += 1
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
