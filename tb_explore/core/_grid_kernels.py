"""Compiled (numba) grid loops: the wavefront, component labels, distances, segments.

Each gives the same values, bit for bit, as the numpy formulation its docstring states:

- :func:`grid_dijkstra` is the search of :func:`tb_explore.core.planning.wavefront_distance`
  (8-connected shortest path lengths, Dijkstra with a bucket queue).
- :func:`label_rowmajor` numbers the components of a mask in row-major order of their
  first cell, the numbering :func:`tb_explore.core.frontier.label_components` documents.
- :func:`squared_distances` is the distance transform of
  :func:`tb_explore.core.planning.distance_transform` (exact integers in float64).
- :func:`segment_clear` is the line-of-sight test of :func:`tb_explore.core.planning.line_of_sight`.
- :func:`run_clearances` and :func:`probe_clearances` are the nearest-obstacle distances of
  :func:`tb_explore.core.footprint.point_clearance` (``sqrt`` of the least ``dr*dr + dc*dc``)
  and of the footprint's probes (the least ``hypot(dr, dc)``, libm's, as numpy's).
- :func:`probe_moves` moves points to their clearest probe as
  :func:`tb_explore.core.footprint.refine_path` and the passage centring do (rounding a
  point to its cell half to even, as Python's ``round``; the first largest clearance).
- :func:`flood_behind` is the level-by-level 4-connected growth (and the ring around it) of
  :func:`tb_explore.core.interior.unknown_behind`.
- :func:`track_cells` is the cells of the floor rays' ground tracks of
  :meth:`tb_explore.core.grid.OccupancyMapper.update_depth` (half-cell samples).
- :func:`any_within` is the occupied-cell test of
  :meth:`tb_explore.control.nav.costmap.Costmap.path_blocked` (the cells as ``cell()``
  finds them, integer offsets).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def _append(buckets, sizes, b, node):  # type: ignore[no-untyped-def]
    """Append ``node`` to bucket ``b`` (rows of ``buckets``, lengths ``sizes``); returns
    the bucket array, grown when full."""
    cap = buckets.shape[1]
    if sizes[b] == cap:
        grown = np.empty((buckets.shape[0], 2 * cap), np.int64)
        grown[:, :cap] = buckets
        buckets = grown
    buckets[b, sizes[b]] = node
    sizes[b] += 1
    return buckets


@njit(cache=True)
def grid_dijkstra(passable, wp, starts, corner_cutting):  # type: ignore[no-untyped-def]
    """Shortest 8-connected path lengths [cells] from the ``starts`` (flat indices, distance
    0) over ``passable``, a flat bool grid of row length ``wp`` whose border cells are all
    False (so no move leaves it); inf where unreachable.

    Straight moves cost 1, diagonal ones sqrt 2 and need both orthogonal neighbours
    passable unless ``corner_cutting``. Dijkstra's search with buckets of width 1 (Dial's
    queue): no move is shorter than 1, so every cell of the bucket [k, k + 1) is final
    when the bucket's turn comes, and a move lands in bucket k + 1 or k + 2 (moves are
    shorter than 2), so three buckets in a ring hold the whole queue. Every reachable
    cell is settled once: the work grows with the cells reached.
    """
    n = passable.shape[0]
    dist = np.full(n, np.inf)
    done = np.zeros(n, np.bool_)
    diag = math.sqrt(2.0)
    offs = np.array([1, -1, wp, -wp, wp + 1, wp - 1, -wp + 1, -wp - 1], np.int64)
    side_a = np.array([0, 0, 0, 0, wp, wp, -wp, -wp], np.int64)  # a diagonal's corners
    side_b = np.array([0, 0, 0, 0, 1, -1, 1, -1], np.int64)
    buckets = np.empty((3, 1024), np.int64)
    sizes = np.zeros(3, np.int64)
    for s in starts:
        if passable[s] and dist[s] != 0.0:
            dist[s] = 0.0
            buckets = _append(buckets, sizes, 0, s)
    k = 0  # the bucket being settled
    while sizes[0] + sizes[1] + sizes[2] > 0:
        cur = k % 3
        i = 0
        while i < sizes[cur]:
            node = buckets[cur, i]
            i += 1
            if done[node]:
                continue  # queued twice: settled at its first turn
            done[node] = True
            d = dist[node]
            for j in range(8):
                nb = node + offs[j]
                if done[nb] or not passable[nb]:
                    continue
                if j >= 4:
                    if not corner_cutting and not (
                        passable[node + side_a[j]] and passable[node + side_b[j]]
                    ):
                        continue
                    nd = d + diag
                else:
                    nd = d + 1.0
                if nd < dist[nb]:
                    dist[nb] = nd
                    buckets = _append(buckets, sizes, int(nd) % 3, nb)
        sizes[cur] = 0
        k += 1
    return dist


@njit(cache=True)
def label_rowmajor(mask: np.ndarray, eight: bool) -> tuple[np.ndarray, int]:  # type: ignore[no-untyped-def]
    """Labels (int32, -1 outside the mask) and count of the mask's components."""
    h, w = mask.shape
    labels = np.full((h, w), -1, np.int32)
    stack = np.empty(h * w, np.int64)
    n = 0
    for r0 in range(h):
        for c0 in range(w):
            if not mask[r0, c0] or labels[r0, c0] >= 0:
                continue
            labels[r0, c0] = n
            top = 0
            stack[top] = r0 * w + c0
            top += 1
            while top > 0:
                top -= 1
                cell = stack[top]
                r = cell // w
                c = cell - r * w
                for dr in range(-1, 2):
                    for dc in range(-1, 2):
                        if dr == 0 and dc == 0:
                            continue
                        if not eight and dr != 0 and dc != 0:
                            continue
                        rr = r + dr
                        cc = c + dc
                        if 0 <= rr < h and 0 <= cc < w and mask[rr, cc] and labels[rr, cc] < 0:
                            labels[rr, cc] = n
                            stack[top] = rr * w + cc
                            top += 1
            n += 1
    return labels, n


@njit(cache=True)
def squared_distances(obs: np.ndarray, reach: int) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Squared distance [cells^2] to the nearest obstacle within ``reach`` columns.

    The vertical distance in each column (capped by a large sentinel where a column has
    no obstacle on one side) squared, then the minimum over columns ``c +- dc``,
    ``dc <= reach`` of ``g2 + dc^2``: exact integers in float64, so the same values as
    the numpy version whatever the order. A cell stops looking further once ``dc^2``
    alone exceeds its best.
    """
    h, w = obs.shape
    big = float(h + w) * 4.0
    g2 = np.empty((h, w))
    for c in range(w):
        last = -big
        for r in range(h):
            if obs[r, c]:
                last = float(r)
            g2[r, c] = r - last
        nxt = 2.0 * big
        for r in range(h - 1, -1, -1):
            if obs[r, c]:
                nxt = float(r)
            down = nxt - r
            if down < g2[r, c]:
                g2[r, c] = down
            g2[r, c] = g2[r, c] * g2[r, c]
    d2 = np.empty((h, w))
    for r in range(h):
        for c in range(w):
            best = g2[r, c]
            for dc in range(1, reach + 1):
                add = float(dc * dc)
                if add >= best:
                    break
                if c - dc >= 0:
                    v = g2[r, c - dc] + add
                    if v < best:
                        best = v
                if c + dc < w:
                    v = g2[r, c + dc] + add
                    if v < best:
                        best = v
            d2[r, c] = best
    return d2


@njit(cache=True)
def segment_clear(cost: np.ndarray, r0: int, c0: int, r1: int, c1: int, max_cost: float) -> bool:  # type: ignore[no-untyped-def]
    """True if every cell sampled along the segment is inside and costs <= ``max_cost``.

    Samples as ``np.linspace(0, 1, n)`` with ``n = ceil(3 * max(|dr|, |dc|)) + 1``; the
    cell of a sample is ``floor(start + 0.5 + t * delta)`` per axis.
    """
    h, w = cost.shape
    span = max(abs(r1 - r0), abs(c1 - c0))
    n = int(np.ceil(span * 3)) + 1
    step = 1.0 / (n - 1) if n > 1 else 0.0
    br = r0 + 0.5
    bc = c0 + 0.5
    dr = float(r1 - r0)
    dc = float(c1 - c0)
    for i in range(n):
        t = 1.0 if (i == n - 1 and n > 1) else i * step
        r = int(np.floor(br + t * dr))
        c = int(np.floor(bc + t * dc))
        if r < 0 or c < 0 or r >= h or c >= w:
            return False
        if not cost[r, c] <= max_cost:
            return False
    return True


@njit(cache=True)
def run_clearances(obs: np.ndarray, pts: np.ndarray, cap: float, run: int) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Distance [cells] from each point (N, 2) to the nearest obstacle cell centre, taking
    the points in runs of ``run``, each against the obstacle cells of its bounding box
    grown by ``ceil(cap) + 1``; ``cap`` where there is none (or farther)."""
    h, w = obs.shape
    n = pts.shape[0]
    out = np.full(n, cap)
    k = int(np.ceil(cap)) + 1
    for i in range(0, n, run):
        j = min(i + run, n)
        pr_lo = pts[i, 0]
        pr_hi = pts[i, 0]
        pc_lo = pts[i, 1]
        pc_hi = pts[i, 1]
        for q in range(i + 1, j):
            pr_lo = min(pr_lo, pts[q, 0])
            pr_hi = max(pr_hi, pts[q, 0])
            pc_lo = min(pc_lo, pts[q, 1])
            pc_hi = max(pc_hi, pts[q, 1])
        r0 = max(int(np.floor(pr_lo)) - k, 0)
        r1 = min(int(np.ceil(pr_hi)) + k + 1, h)
        c0 = max(int(np.floor(pc_lo)) - k, 0)
        c1 = min(int(np.ceil(pc_hi)) + k + 1, w)
        if r0 >= r1 or c0 >= c1:
            continue
        best = np.full(j - i, np.inf)
        found = False
        for r in range(r0, r1):
            for c in range(c0, c1):
                if not obs[r, c]:
                    continue
                found = True
                fr = float(r)
                fc = float(c)
                for q in range(i, j):
                    dr = pts[q, 0] - fr
                    dc = pts[q, 1] - fc
                    d2 = dr * dr + dc * dc
                    if d2 < best[q - i]:
                        best[q - i] = d2
        if found:
            for q in range(i, j):
                out[q] = min(np.sqrt(best[q - i]), cap)
    return out


@njit(cache=True)
def probe_clearances(obs: np.ndarray, r: int, c: int, cand: np.ndarray, k: int) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Distance [cells] from each point of ``cand`` (M, 2) to the nearest obstacle cell
    centre within ``k`` rows and columns of cell (r, c); ``k`` where there is none."""
    h, w = obs.shape
    m = cand.shape[0]
    out = np.full(m, float(k))
    r0, r1, c0, c1 = max(r - k, 0), min(r + k + 1, h), max(c - k, 0), min(c + k + 1, w)
    if r0 >= r1 or c0 >= c1:
        return out
    best = np.full(m, np.inf)
    found = False
    for rr in range(r0, r1):
        for cc in range(c0, c1):
            if not obs[rr, cc]:
                continue
            found = True
            for q in range(m):
                d = math.hypot(cand[q, 0] - float(rr), cand[q, 1] - float(cc))
                if d < best[q]:
                    best[q] = d
    if found:
        for q in range(m):
            out[q] = min(best[q], float(k))
    return out


@njit(cache=True)
def probe_moves(  # type: ignore[no-untyped-def]
    obs, pts, rows, normals, s, k, clear, only_better
) -> None:
    """For each point ``pts[rows[i]]`` in turn: probe ``pts[rows[i]] + s[q] * normals[i]``
    (:func:`probe_clearances` around the point's cell, reach ``k``) and move the point to
    the first probe of the largest clearance. With ``only_better`` the point moves only if
    that clearance exceeds ``clear[rows[i]]`` by more than 1e-9 (and ``clear`` takes it)."""
    m = s.shape[0]
    cand = np.empty((m, 2))
    offsets = np.empty((m, 2))
    for i in range(rows.shape[0]):
        p = rows[i]
        for q in range(m):
            offsets[q, 0] = s[q] * normals[i, 0]
            offsets[q, 1] = s[q] * normals[i, 1]
            cand[q, 0] = pts[p, 0] + offsets[q, 0]
            cand[q, 1] = pts[p, 1] + offsets[q, 1]
        d = probe_clearances(obs, int(np.rint(pts[p, 0])), int(np.rint(pts[p, 1])), cand, k)
        j = 0
        for q in range(1, m):
            if d[q] > d[j]:
                j = q
        if only_better and not d[j] > clear[p] + 1e-9:
            continue
        pts[p, 0] = pts[p, 0] + offsets[j, 0]
        pts[p, 1] = pts[p, 1] + offsets[j, 1]
        if only_better:
            clear[p] = d[j]


@njit(cache=True)
def any_within(  # type: ignore[no-untyped-def]
    data, threshold, pts, ox, oy, res, k, rad2
) -> bool:
    """True if a ``data`` cell of value >= ``threshold`` lies within ``k`` rows and columns
    of the cell of one of the world points (N, 2) [m] and at a squared distance [cells^2]
    below ``rad2`` from it; a point's cell is ``(floor((y - oy) / res), floor((x - ox) /
    res))``."""
    h, w = data.shape
    for i in range(pts.shape[0]):
        r = int(math.floor((pts[i, 1] - oy) / res))
        c = int(math.floor((pts[i, 0] - ox) / res))
        r0, r1, c0, c1 = max(r - k, 0), min(r + k + 1, h), max(c - k, 0), min(c + k + 1, w)
        for rr in range(r0, r1):
            for cc in range(c0, c1):
                if data[rr, cc] >= threshold and float((rr - r) ** 2 + (cc - c) ** 2) < rad2:
                    return True
    return False


_N4R = (1, -1, 0, 0)
_N4C = (0, 0, 1, -1)


@njit(cache=True)
def flood_behind(  # type: ignore[no-untyped-def]
    space, roomy, obstacles, known_free, cells, r0, r1, c0, c1, steps
) -> tuple[bool, int, int]:
    """Grow the ``space`` cells among ``cells`` (K, 2) by 4-neighbours within the window
    rows r0..r1, cols c0..c1, one level per step, for at most ``steps`` levels, stopping
    once a ``roomy`` cell is reached or nothing grows. Returns (a roomy cell was reached,
    then 0, 0; else the ``obstacles`` and ``known_free`` cells counted on the ring: the
    grown cells and ``cells`` grown by one 4-neighbour, less the grown cells)."""
    hh = r1 - r0
    ww = c1 - c0
    grown = np.zeros((hh, ww), np.bool_)
    seed = np.zeros((hh, ww), np.bool_)
    cur = np.empty(hh * ww, np.int64)
    nxt = np.empty(hh * ww, np.int64)
    n = 0
    found = False
    for i in range(cells.shape[0]):
        r = cells[i, 0] - r0
        c = cells[i, 1] - c0
        seed[r, c] = True
        if space[r + r0, c + c0] and not grown[r, c]:
            grown[r, c] = True
            cur[n] = r * ww + c
            n += 1
            if roomy[r + r0, c + c0]:
                found = True
    for _ in range(steps):
        if found:
            break
        m = 0
        for i in range(n):
            r = cur[i] // ww
            c = cur[i] - r * ww
            for d in range(4):
                rr = r + _N4R[d]
                cc = c + _N4C[d]
                inside = 0 <= rr < hh and 0 <= cc < ww
                if inside and not grown[rr, cc] and space[rr + r0, cc + c0]:
                    grown[rr, cc] = True
                    nxt[m] = rr * ww + cc
                    m += 1
                    if roomy[rr + r0, cc + c0]:
                        found = True
        if m == 0:
            break
        cur, nxt = nxt, cur
        n = m
    if found:
        return True, 0, 0
    ring = np.zeros((hh, ww), np.bool_)
    n_obst = 0
    n_free = 0
    for r in range(hh):
        for c in range(ww):
            if not (grown[r, c] or seed[r, c]):
                continue
            for d in range(5):
                rr = r + (_N4R[d] if d < 4 else 0)
                cc = c + (_N4C[d] if d < 4 else 0)
                if 0 <= rr < hh and 0 <= cc < ww and not grown[rr, cc] and not ring[rr, cc]:
                    ring[rr, cc] = True
                    if obstacles[rr + r0, cc + c0]:
                        n_obst += 1
                    if known_free[rr + r0, cc + c0]:
                        n_free += 1
    return False, n_obst, n_free


@njit(cache=True)
def track_cells(  # type: ignore[no-untyped-def]
    sx, sy, unit, near, far, ox, oy, res, h, w, seen
) -> np.ndarray:
    """The flat cells (each once, in the order first met) of the ground tracks from ``sx,
    sy`` [m] along the unit directions ``unit`` (N, 2), from ``near`` to ``far`` [m] (N,)
    each, sampled every half cell with both ends included; a track with ``far < near`` has
    none. A cell's index is ``floor((y - oy) / res) * w + floor((x - ox) / res)`` in an
    ``h`` x ``w`` grid; ``seen`` (h * w bool, all False) is the scratch that dedupes, left
    all False again."""
    step = 0.5 * res
    total = 0
    for i in range(near.shape[0]):
        if far[i] >= near[i]:
            total += int(math.ceil((far[i] - near[i]) / step)) + 1
    out = np.empty(total, np.int64)
    n = 0
    for i in range(near.shape[0]):
        if far[i] < near[i]:
            continue
        k = int(math.ceil((far[i] - near[i]) / step))
        span = (far[i] - near[i]) / k if k > 0 else 0.0
        for j in range(k + 1):
            d = near[i] + j * span
            r = int(math.floor((sy + unit[i, 1] * d - oy) / res))
            c = int(math.floor((sx + unit[i, 0] * d - ox) / res))
            if r < 0 or r >= h or c < 0 or c >= w:
                continue
            flat = r * w + c
            if not seen[flat]:
                seen[flat] = True
                out[n] = flat
                n += 1
    for j in range(n):
        seen[out[j]] = False
    return out[:n]
