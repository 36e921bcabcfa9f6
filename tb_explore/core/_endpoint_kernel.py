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

- Centre rule (:func:`center_push`): a map cell is occupied when its centre lies inside the
  obstacle (how the ground truth is drawn). From the surface point and its normal (the signed
  range slope), the endpoint walks along the beam, cell by cell, to the first cell whose
  centre lies behind the face; the cells it crosses first have their centres in front of the
  face and are left to the free samples. On an axis-aligned face this is the half-cell push
  along the normal; on an oblique face (a diagonal wall, a box turned on the grid) the
  half-cell push lands in a cell whose centre is up to 0.2 cell in front of the face,
  drawing the rim a cell thick; and a grazing return, pushed a plain ``hit_push``, stays in
  the cell in front. Near a cylinder's limb the range slope curves too fast for the smooth
  test, so those returns keep the push.

Plain loops in one pass; ``tests/test_grid.py`` keeps the whole-array numpy formulation
(``surface_incidence``, ``endpoint_push``, ``endpoint_weight``, and ``center_rule_push`` as
slab intersections) and checks these give the same bits. :func:`cell_max_weights` is
``np.maximum.at`` and a gather.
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
    tan_signed,
):
    """Fill ``push`` [m] and ``weight`` (both shaped like the ranges ``r`` [m]).

    ``scale`` is ``span * |angle_increment|``; ``push_on`` / ``weight_on`` switch the two
    rules (off: plain ``hit_push``, weight 1); ``tan_push`` and ``tan_from`` are the tangents
    of ``push_max_incidence`` and ``grazing_from``, ``cos_from`` the latter's cosine.
    ``tan_signed`` receives tan(incidence) with the sign of the range slope per beam index
    where the centre rule may use it (smooth, or one-sided up to ``push_max_incidence``),
    NaN elsewhere.
    """
    n = r.size
    k = span
    inf = np.inf
    for i in range(n):
        push[i] = hit_push
        weight[i] = 1.0
        tan_signed[i] = np.nan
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
        signed = back if abs(back) <= abs(ahead) else ahead
        smooth = back * ahead > 0 and max(abs(back), abs(ahead)) <= 2 * slope
        if smooth:
            slope = abs(back + ahead) / 2
            signed = (back + ahead) / 2
        t = slope / (scale * r[i])
        if math.isnan(t):
            t = inf
        if push_on and t <= tan_push:
            push[i] = hit_push * math.sqrt(1.0 + t * t)
        if math.isfinite(t) and (smooth or t <= tan_push):
            tan_signed[i] = signed / (scale * r[i])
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


@njit(cache=True)
def center_push(r, tan_signed, dx, dy, sign, sx, sy, res, max_walk, push):  # type: ignore[no-untyped-def]
    """Replace ``push`` [m] by the centre rule's where a beam's surface normal is known.

    ``r`` ranges [m]; ``tan_signed`` from :func:`push_and_weight` (NaN: keep ``push``);
    ``dx``, ``dy`` the beams' unit directions in the map frame; ``sign`` +1 when the beam
    angle grows with the beam index, else -1; ``sx``, ``sy`` [cells] the sensor from the map
    origin; ``res`` [m/cell]; ``max_walk`` [cells] how far beyond the surface point the walk
    may go (past it ``push`` stays).
    """
    for i in range(r.size):
        ts = tan_signed[i]
        if math.isnan(ts):
            continue
        ux, uy = dx[i], dy[i]
        # Normal away from the sensor: u - tan * u_perp (u_perp = u turned +90 deg).
        ts *= sign
        nx, ny = ux + ts * uy, uy - ts * ux
        rc = r[i] / res
        px, py = sx + rc * ux, sy + rc * uy
        cx, cy = float(math.floor(px)), float(math.floor(py))
        step_x = 1 if ux > 0 else -1
        step_y = 1 if uy > 0 else -1
        # Beam parameter (cells beyond the surface point) of the next x and y cell borders.
        inf = np.inf
        next_x = (cx + (1.0 if ux > 0 else 0.0) - px) / ux if ux != 0 else inf
        next_y = (cy + (1.0 if uy > 0 else 0.0) - py) / uy if uy != 0 else inf
        delta_x = abs(1.0 / ux) if ux != 0 else inf
        delta_y = abs(1.0 / uy) if uy != 0 else inf
        entered = 0.0
        while entered <= max_walk:
            depth = (cx + 0.5 - px) * nx + (cy + 0.5 - py) * ny
            left = min(next_x, next_y)
            if depth >= 0.0:  # the middle of the beam's chord through this cell
                push[i] = 0.5 * (entered + left) * res
                break
            entered = left
            if next_x < next_y:
                cx += step_x
                next_x += delta_x
            else:
                cy += step_y
                next_y += delta_y
