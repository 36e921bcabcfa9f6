"""Compiled (numba) per-beam endpoint rules of the occupancy mapper.

- Incidence: on a plane the range slope is dr/dalpha = r tan(phi) (phi = 0: head-on). The
  slope is the central difference over ``span`` beams each side where both sides agree
  (same sign, within a factor 2: a *smooth* surface), else the flatter one-sided difference
  (the other side may step onto another surface); no finite neighbour: unknown (inf).
- Push: a beam meeting a flat face at incidence phi is only ``hit_push * cos(phi)`` deep in
  the obstacle after ``hit_push`` along the beam, so an oblique return would land in the
  cell in front of the face: faces seen at an angle got drawn a cell thick. The endpoint is
  pushed ``hit_push * sqrt(1 + tan(phi)^2)`` along the beam (``hit_push`` along the normal);
  unknown incidence or past ``push_max_incidence`` (an edge, a grazing hit) keeps the plain
  ``hit_push``.
- Weight: returns on a smooth surface met past ``grazing_from`` add ``l_occ x cos(phi) /
  cos(grazing_from)``, at least ``grazing_weight``: a grazing beam ends a few mm before or
  behind the face depending on the pose error, and at full weight one stray beam per scan
  keeps the free cell in front of the face occupied. Edges, isolated returns and unknown
  incidence count in full.

Plain loops in one pass; ``tests/test_grid.py`` keeps the whole-array numpy formulation
(``surface_incidence``, ``endpoint_push``, ``endpoint_weight``) and checks these give the
same bits. :func:`cell_max_weights` is ``np.maximum.at`` and a gather.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def push_and_weight(  # type: ignore[no-untyped-def]
    r,
    span,
    scale,
    hit_push,
    push_on,
    tan_push,
    weight_on,
    tan_from,
    cos_from,
    minimum,
    push,
    weight,
):
    """Fill ``push`` [m] and ``weight`` (both shaped like the ranges ``r`` [m]).

    ``scale`` is ``span * |angle_increment|``; ``push_on`` / ``weight_on`` switch the two
    rules (off: plain ``hit_push``, weight 1); ``tan_push`` and ``tan_from`` are the tangents
    of ``push_max_incidence`` and ``grazing_from``, ``cos_from`` the latter's cosine.
    """
    n = r.size
    k = span
    inf = np.inf
    for i in range(n):
        push[i] = hit_push
        weight[i] = 1.0
        if k < 1 or n <= k:
            continue
        back = inf
        if i >= k:
            back = r[i] - r[i - k]
            if not math.isfinite(back):
                back = inf
        ahead = inf
        if i < n - k:
            ahead = r[i + k] - r[i]
            if not math.isfinite(ahead):
                ahead = inf
        slope = min(abs(back), abs(ahead))
        smooth = back * ahead > 0 and max(abs(back), abs(ahead)) <= 2 * slope
        if smooth:
            slope = abs(back + ahead) / 2
        t = slope / (scale * r[i])
        if math.isnan(t):
            t = inf
        if push_on and t <= tan_push:
            push[i] = hit_push * math.sqrt(1.0 + t * t)
        if weight_on and smooth and math.isfinite(t) and t > tan_from:
            cos_phi = 1.0 / math.sqrt(1.0 + t * t)
            weight[i] = max(minimum, cos_phi / cos_from)


@njit(cache=True)
def cell_max_weights(hits, weight, best):  # type: ignore[no-untyped-def]
    """Per endpoint, the largest weight of the endpoints in its cell (float32); ``best`` is
    an all-zero scratch array over the grid's cells and is left all zero."""
    for j in range(hits.size):
        if weight[j] > best[hits[j]]:
            best[hits[j]] = weight[j]
    out = np.empty(hits.size, np.float32)
    for j in range(hits.size):
        out[j] = np.float32(best[hits[j]])
    for j in range(hits.size):
        best[hits[j]] = 0.0
    return out
