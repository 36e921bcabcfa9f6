"""Compiled (numba) body of one scan-matcher update (see ``tb_explore.core.scanmatch``).

One pass over the beams picks the returns usable for matching and their points and normals,
a second fits them to the per-cell reference, a third adds them to it. Plain loops, not
a hundred small array calls per scan; ``tests/test_scanmatch.py`` keeps the numpy
formulation and checks the two agree.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

FLAT_TOLERANCE = 0.002  # [m] two range differences this close count as one surface


@njit(cache=True)
def match_and_remember(  # type: ignore[no-untyped-def]
    ranges,
    angle_min,
    angle_increment,
    range_min,
    sensor,
    sums,
    count,
    grid,
    params,
    step_out,
):
    """Match one scan and add it to the reference; returns whether the offset moves.

    ``sensor``: (x, y, theta) of the camera in the map frame (odometry plus the current
    offset) [m, rad]. ``sums`` (4, cells): per cell the sums of the returns' x, y [m] and
    unit normals; ``count`` (cells,) their number (both updated in place). ``grid``:
    (origin x, origin y, resolution, rows, cols). ``params``: (span, max_range,
    tan(max_incidence), min_count, min_agreement, max_residual, min_returns, gain,
    max_step, settle_residual, max_count, search_cells, huber_residual). ``step_out`` (2,)
    receives the step [m].
    """
    span = int(params[0])
    max_range, tan_max, min_count = params[1], params[2], params[3]
    min_agree, max_res, min_returns = params[4], params[5], params[6]
    gain, max_step, settle, max_count = params[7], params[8], params[9], params[10]
    search, huber = int(params[11]), params[12]
    ox, oy, res = grid[0], grid[1], grid[2]
    rows, cols = int(grid[3]), int(grid[4])
    n = ranges.size
    px = np.empty(n)
    py = np.empty(n)
    nx = np.empty(n)
    ny = np.empty(n)
    m = 0
    # 1. returns on a smooth surface, in range, not too oblique
    for i in range(span, n - span):
        r = ranges[i]
        back = r - ranges[i - span]
        ahead = ranges[i + span] - r
        if not (math.isfinite(back) and math.isfinite(ahead)):
            continue
        if abs(ahead - back) > 0.5 * max(abs(back), abs(ahead)) + FLAT_TOLERANCE:
            continue
        if not (range_min <= r <= max_range):
            continue
        dr = (back + ahead) / (2.0 * span) / angle_increment  # [m/rad]
        if abs(dr) > r * tan_max:
            continue
        a = sensor[2] + angle_min + angle_increment * i
        ux, uy = math.cos(a), math.sin(a)
        # the tangent is dr u + r u_perp; the normal towards the sensor -r u + dr u_perp
        vx, vy = -r * ux - dr * uy, -r * uy + dr * ux
        norm = math.hypot(vx, vy)
        px[m] = sensor[0] + r * ux
        py[m] = sensor[1] + r * uy
        nx[m] = vx / norm
        ny[m] = vy / norm
        m += 1
    # 2. point-to-plane residuals against established, single-face cells: the return's own
    # cell or one up to ``search`` cells along its normal (after a drift the face's cells
    # lie there), whichever fits best; Huber weights beyond ``huber``
    a00 = a01 = a11 = b0 = b1 = 0.0
    fn_x = np.empty(m)
    fn_y = np.empty(m)
    fe = np.empty(m)
    k = 0
    for j in range(m):
        best_e = math.inf
        bx = by = 0.0
        for t in range(2 * search + 1):
            shift = res * ((t + 1) // 2) * (1.0 if t % 2 else -1.0)  # 0, +1, -1, +2, -2 ...
            c = _cell(px[j] + shift * nx[j], py[j] + shift * ny[j], ox, oy, res, rows, cols)
            if c < 0 or count[c] < min_count:
                continue
            inv = 1.0 / count[c]
            rx, ry = sums[2, c] * inv, sums[3, c] * inv
            length = math.hypot(rx, ry)
            if length < min_agree or rx * nx[j] + ry * ny[j] < min_agree * length:
                continue
            rx, ry = rx / length, ry / length
            e = rx * (px[j] - sums[0, c] * inv) + ry * (py[j] - sums[1, c] * inv)
            if abs(e) < abs(best_e):
                best_e, bx, by = e, rx, ry
        if abs(best_e) > max_res:
            continue
        wgt = 1.0 if abs(best_e) <= huber else huber / abs(best_e)
        a00 += wgt * bx * bx
        a01 += wgt * bx * by
        a11 += wgt * by * by
        b0 -= wgt * bx * best_e
        b1 -= wgt * by * best_e
        fn_x[k], fn_y[k], fe[k] = bx, by, best_e
        k += 1
    step_out[0] = 0.0
    step_out[1] = 0.0
    moved = False
    settled = True
    if k >= min_returns:
        # eigen-decomposition of [[a00, a01], [a01, a11]]; only well-constrained axes move
        if a01 == 0.0:  # the axes themselves
            if a00 >= min_returns:
                step_out[0] = b0 / a00
            if a11 >= min_returns:
                step_out[1] = b1 / a11
        else:
            half_tr = 0.5 * (a00 + a11)
            disc = math.sqrt(0.25 * (a00 - a11) ** 2 + a01 * a01)
            for lam in (half_tr - disc, half_tr + disc):
                if lam < min_returns:
                    continue
                vx, vy = lam - a11, a01  # (A - lam I) v = 0
                vn = math.hypot(vx, vy)
                vx, vy = vx / vn, vy / vn
                along = (vx * b0 + vy * b1) / lam
                step_out[0] += along * vx
                step_out[1] += along * vy
        if step_out[0] != 0.0 or step_out[1] != 0.0:
            step_out[0] *= gain
            step_out[1] *= gain
            size = math.hypot(step_out[0], step_out[1])
            if size > max_step:
                step_out[0] *= max_step / size
                step_out[1] *= max_step / size
            moved = True
            sq = 0.0
            for j in range(k):
                after = fe[j] + fn_x[j] * step_out[0] + fn_y[j] * step_out[1]
                sq += after * after
            settled = math.sqrt(sq / k) <= settle
    # 3. a settled scan joins the reference, in cells not yet full
    if settled:
        for j in range(m):
            x, y = px[j] + step_out[0], py[j] + step_out[1]
            c = _cell(x, y, ox, oy, res, rows, cols)
            if c < 0 or count[c] >= max_count:
                continue
            sums[0, c] += x
            sums[1, c] += y
            sums[2, c] += nx[j]
            sums[3, c] += ny[j]
            count[c] += 1.0
    return moved


@njit(cache=True)
def _cell(x, y, ox, oy, res, rows, cols):  # type: ignore[no-untyped-def]
    """Flat grid index of the point (x, y) [m], -1 outside the grid."""
    col = int(math.floor((x - ox) / res))
    row = int(math.floor((y - oy) / res))
    if col < 0 or col >= cols or row < 0 or row >= rows:
        return -1
    return row * cols + col
