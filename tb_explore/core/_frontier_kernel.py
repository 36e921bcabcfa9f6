"""The compiled frontier grouping of :func:`tb_explore.core.frontier.frontier_search`.

:func:`frontier_groups` takes the wavefront's distances and gives, bit for bit, what the
numpy formulation below computes (the same IEEE operations on the same operands):

- the free region: the 8-connected components of ``free`` holding a reached (finite
  distance) cell; frontier cells: ``unknown`` cells with a 4-neighbour in that region,
  labelled 8-connected in row-major order of each group's first cell;
- each group's cells in row-major order, its size, its centroid ``cells.mean(axis=0)``
  (integer sums, exact in float64, divided by the size);
- the group's *side*: the cells within ``goal_radius`` cells (Euclidean, integer test)
  of a cell of the group that are also at most ``goal_radius`` moves from its cells
  through *open* such cells (of the free region, or unknown): 8-connected moves,
  diagonals only past two open cells (so never across a wall, nor round a wall's end
  from another part of the group);
- the reached cells of its side in row-major order; among them the first of least
  distance (``np.argmin``) and the first of least ``(r - cen_r) ** 2 + (c - cen_c) ** 2``
  in float64.

Kept apart from frontier.py so the compiled code and its numba cache stay small.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from tb_explore.core._grid_kernels import label_rowmajor


@njit(cache=True)
def frontier_groups(  # type: ignore[no-untyped-def]
    free, unknown, dist, min_size, goal_radius
):
    """Frontier groups of the free region reached by ``dist`` (inf: unreached).

    ``free`` and ``unknown`` are disjoint bool (h, w) grids. Returns ``cells`` (M, 2)
    int64, the cells of every kept group one group after the other; ``bounds`` (K + 1)
    int64, group ``k`` being ``cells[bounds[k]:bounds[k + 1]]``; ``centroid`` (K, 2)
    float64; ``goal`` and ``middle`` (K, 2) int64 cells; ``goal_dist`` and
    ``middle_dist`` (K) float64. Groups smaller than ``min_size`` cells or with no
    reached cell on their side (module docstring) are left out; the others keep label
    order.
    """
    h, w = free.shape
    free_labels, n_free = label_rowmajor(free, True)
    has_reached = np.zeros(n_free + 1, np.bool_)
    for r in range(h):
        for c in range(w):
            if dist[r, c] < np.inf and free_labels[r, c] >= 0:
                has_reached[free_labels[r, c]] = True
    region = np.zeros((h, w), np.bool_)  # the free components holding a reached cell
    for r in range(h):
        for c in range(w):
            region[r, c] = free_labels[r, c] >= 0 and has_reached[free_labels[r, c]]
    fmask = np.zeros((h, w), np.bool_)
    for r in range(h):
        for c in range(w):
            if unknown[r, c]:
                fmask[r, c] = (
                    (r + 1 < h and region[r + 1, c])
                    or (r > 0 and region[r - 1, c])
                    or (c + 1 < w and region[r, c + 1])
                    or (c > 0 and region[r, c - 1])
                )
    labels, n = label_rowmajor(fmask, True)
    # the cells of each label in row-major order (a counting sort, stable)
    count = np.zeros(n + 1, np.int64)
    for r in range(h):
        for c in range(w):
            if labels[r, c] >= 0:
                count[labels[r, c] + 1] += 1
    for k in range(n):
        count[k + 1] += count[k]
    fill = count[:n].copy()
    allc = np.empty((count[n], 2), np.int64)
    for r in range(h):
        for c in range(w):
            lab = labels[r, c]
            if lab >= 0:
                allc[fill[lab], 0] = r
                allc[fill[lab], 1] = c
                fill[lab] += 1
    # the disc of offsets within goal_radius
    g = goal_radius
    nd = 0
    for dr in range(-g, g + 1):
        for dc in range(-g, g + 1):
            if dr * dr + dc * dc <= g * g:
                nd += 1
    disc = np.empty((nd, 2), np.int64)
    nd = 0
    for dr in range(-g, g + 1):
        for dc in range(-g, g + 1):
            if dr * dr + dc * dc <= g * g:
                disc[nd, 0] = dr
                disc[nd, 1] = dc
                nd += 1
    open_ = np.empty((h, w), np.bool_)  # what the camera sees through: region or unknown
    for r in range(h):
        for c in range(w):
            open_[r, c] = region[r, c] or unknown[r, c]
    mark = np.zeros((h, w), np.int64)  # the group number + 1 that marked a cell last
    side = np.zeros((h, w), np.int64)  # ... that flooded it from its cells last
    moves = np.zeros((h, w), np.int64)  # moves from the group flooding it to the cell
    queue = np.empty((h * w, 2), np.int64)  # the flood's cells, breadth first
    step = np.array([[1, 0], [-1, 0], [0, 1], [0, -1], [1, 1], [1, -1], [-1, 1], [-1, -1]])
    keep_bounds = np.zeros(n + 1, np.int64)
    centroid = np.empty((n, 2))
    goal = np.empty((n, 2), np.int64)
    middle = np.empty((n, 2), np.int64)
    goal_dist = np.empty(n)
    middle_dist = np.empty(n)
    out = np.empty((count[n], 2), np.int64)
    kept = 0
    used = 0
    for k in range(n):
        a = count[k]
        b = count[k + 1]
        size = b - a
        if size < min_size:
            continue
        rmin = allc[a, 0]
        rmax = allc[a, 0]
        cmin = allc[a, 1]
        cmax = allc[a, 1]
        sr = 0
        sc = 0
        for i in range(a, b):
            ri = allc[i, 0]
            ci = allc[i, 1]
            rmin = min(rmin, ri)
            rmax = max(rmax, ri)
            cmin = min(cmin, ci)
            cmax = max(cmax, ci)
            sr += ri
            sc += ci
        r0 = max(rmin - g, 0)
        r1 = min(rmax + g + 1, h)
        c0 = max(cmin - g, 0)
        c1 = min(cmax + g + 1, w)
        stamp = k + 1
        for i in range(a, b):
            ri = allc[i, 0]
            ci = allc[i, 1]
            for j in range(nd):
                pr = ri + disc[j, 0]
                pc = ci + disc[j, 1]
                if r0 <= pr < r1 and c0 <= pc < c1:
                    mark[pr, pc] = stamp
        # the group's side: marked cells at most goal_radius moves from its cells through
        # open cells (the free region or unknown; 8-connected, diagonals only past two open
        # cells)
        head = 0
        tail = 0
        for i in range(a, b):
            side[allc[i, 0], allc[i, 1]] = stamp
            moves[allc[i, 0], allc[i, 1]] = 0
            queue[tail, 0] = allc[i, 0]
            queue[tail, 1] = allc[i, 1]
            tail += 1
        while head < tail:
            qr = queue[head, 0]
            qc = queue[head, 1]
            head += 1
            if moves[qr, qc] >= g:
                continue
            for q in range(8):
                pr = qr + step[q, 0]
                pc = qc + step[q, 1]
                if not (r0 <= pr < r1 and c0 <= pc < c1):
                    continue
                if mark[pr, pc] != stamp or not open_[pr, pc] or side[pr, pc] == stamp:
                    continue
                if q >= 4 and not (open_[pr, qc] and open_[qr, pc]):
                    continue
                side[pr, pc] = stamp
                moves[pr, pc] = moves[qr, qc] + 1
                queue[tail, 0] = pr
                queue[tail, 1] = pc
                tail += 1
        cen_r = float(sr) / float(size)
        cen_c = float(sc) / float(size)
        best = -1
        best_d = 0.0
        mid_d2 = 0.0
        for r in range(r0, r1):
            for c in range(c0, c1):
                if side[r, c] != stamp or not dist[r, c] < np.inf:
                    continue
                d = dist[r, c]
                er = float(r) - cen_r
                ec = float(c) - cen_c
                e2 = er * er + ec * ec
                if best < 0:
                    best = 0
                    best_d = d
                    goal[kept, 0] = r
                    goal[kept, 1] = c
                    mid_d2 = e2
                    middle[kept, 0] = r
                    middle[kept, 1] = c
                    middle_dist[kept] = d
                    continue
                if d < best_d:
                    best_d = d
                    goal[kept, 0] = r
                    goal[kept, 1] = c
                if e2 < mid_d2:
                    mid_d2 = e2
                    middle[kept, 0] = r
                    middle[kept, 1] = c
                    middle_dist[kept] = d
        if best < 0:
            continue
        goal_dist[kept] = best_d
        centroid[kept, 0] = cen_r
        centroid[kept, 1] = cen_c
        out[used : used + size] = allc[a:b]
        used += size
        kept += 1
        keep_bounds[kept] = used
    return (
        out[:used],
        keep_bounds[: kept + 1],
        centroid[:kept],
        goal[:kept],
        middle[:kept],
        goal_dist[:kept],
        middle_dist[:kept],
    )
