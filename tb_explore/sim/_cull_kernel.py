"""The compiled per-render loops of :class:`tb_explore.sim.culling.BandCuller`.

Two numba kernels, one before and one after each band render (as numpy these would be some
hundred small calls per render, whose overhead would dominate):

- ``classify``: per part, whether it can never reach the band (wholly outside one plane of
  the band's view, empty once clipped to the view of the band's columns, or beyond the
  depth limit), the columns it may cover and its nearest z-depth there; per ground plane,
  whether the band can see it within ``max_depth``; and which parts to draw.
- ``occlusion``: after a render, which hidden parts might show (they are drawn and the band
  rendered again) and which parts to guess hidden next time.

The clipped bounds are computed in 2D. The three planes of the columns' view (near, left,
right) all contain the camera's up axis, so a box clipped to that view projects, along up,
onto the box's shadow (a convex polygon in the camera's forward/left plane) cut by a 2D
wedge. Columns depend only on left/forward and z-depth is forward, so their extremes over
the clipped box are their extremes over the vertices of that cut polygon: the box corners
inside the wedge, and the ends of the shadow's chords along the wedge's three boundary
lines (found from the crossings of the twelve projected box edges with each line, which
span the chord since the shadow's outline is made of projected box edges). In exact
arithmetic this is the same as enumerating the vertices of the clipped 3D polytope.

Only which parts are drawn depends on these numbers, never a depth value: every bound is
conservative (tolerances accept rather than reject), so the scan stays bit-identical.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# indices into the constants array ``k`` (see ``BandCuller._kernel_constants``)
K_CX = 0  # [px] principal point, column
K_FX = 1  # [px] focal length, columns
K_NEAR_IN = 2  # [m] near clip less its margin
K_LEFT = 3  # left/forward of column -margin
K_RIGHT = 4  # left/forward of column width-1+margin (negative)
K_UP = 5  # up/forward of the first band row - margin
K_DOWN = 6  # up/forward of the last band row + margin
K_U_LEFT = 7  # [px] column of the left boundary (-margin)
K_U_RIGHT = 8  # [px] column of the right boundary (width-1+margin)
K_MARGIN = 9  # [px] added around a part's columns
K_TOP = 10  # last column index
K_DEPTH_LIMIT = 11  # [m] min(max_depth, far): nearer than this or never published
K_DEPTH_REL = 12  # relative depth margin
K_DEPTH_MARGIN = 13  # [m] absolute depth margin
K_NEAR = 14  # [m] near clip (default nearest depth of a part)
K_FAR_ON = 15  # 1.0: hide parts that can never show
K_OCCLUDED_ON = 16  # 1.0: parts may count as hidden behind the drawn depth
K_MAX_DEPTH = 17  # [m] published depth limit (floor test)
K_TOL = 18  # [m] tolerance of the inside tests (accepts points this far outside)
K_CLIP_NEAR = 19  # [m] near clip plane (depth buffer conversion)
K_CLIP_FAR = 20  # [m] far clip plane
K_BACKGROUND = 21  # depth-buffer values at or above this are background
K_GUESS_PIXELS = 22  # [px] guess hidden only this far from any gap
K_GUESS_DEPTH = 23  # [m] ... and this far behind the drawn depth
N_CONSTANTS = 24

# the twelve edges of a box whose corner c has signs (c >> 2 & 1, c >> 1 & 1, c & 1)
EDGES = np.array([(a, a | b) for a in range(8) for b in (4, 2, 1) if not a & b], dtype=np.int64)


@njit(cache=True, error_model="numpy")
def _nearest(z: float, k: np.ndarray) -> float:
    """The nearest depth [m] the renderer may report for a surface at true z-depth ``z``."""
    return z * (1.0 - k[K_DEPTH_REL]) - k[K_DEPTH_MARGIN]


@njit(cache=True, error_model="numpy")
def classify(
    corners: np.ndarray,  # (n, 8, 3) [m] world corners of each part's box
    pos: np.ndarray,  # (3,) [m] camera position
    rot: np.ndarray,  # (3, 3) camera axes (forward, left, up) as columns
    k: np.ndarray,  # (N_CONSTANTS,)
    edges: np.ndarray,  # (12, 2) EDGES
    planes: np.ndarray,  # (m, 2, 3) ground planes: point [m], unit normal
    rays: np.ndarray,  # (3, 4) the band's corner rays (forward = 1)
    guess: np.ndarray,  # (n,) bool: guessed hidden behind the drawn depth
    duplicate: np.ndarray,  # (n,) bool: same box as an earlier part
    shown: np.ndarray,  # (n,) bool: drawn now
    never: np.ndarray,  # out (n,) bool: cannot reach the band
    c0: np.ndarray,  # out (n,) int64: first column the part may cover
    c1: np.ndarray,  # out (n,) int64: last column
    zmin: np.ndarray,  # out (n,) [m] nearest z-depth in the band's view
    raw: np.ndarray,  # out (n, 3): cmin, cmax [px], zc [m] before margins (inf: empty)
    want: np.ndarray,  # out (n,) bool: draw it in this render
    floor_hidden: np.ndarray,  # out (m,) bool: the plane cannot show within max_depth
) -> int:
    """Classify every part and ground plane for a band render; return how many parts toggle."""
    inf = math.inf
    cx, fx = k[K_CX], k[K_FX]
    near_in, left, right = k[K_NEAR_IN], k[K_LEFT], k[K_RIGHT]
    up, down = k[K_UP], k[K_DOWN]
    tol = k[K_TOL]
    m = k[K_MARGIN]
    top = k[K_TOP]
    far_on = k[K_FAR_ON] > 0.5
    occluded_on = k[K_OCCLUDED_ON] > 0.5
    a_l = near_in * left  # the wedge's two vertices on the near line (left coordinate)
    b_l = near_in * right
    px, py, pz = pos[0], pos[1], pos[2]
    r00, r01, r02 = rot[0, 0], rot[0, 1], rot[0, 2]
    r10, r11, r12 = rot[1, 0], rot[1, 1], rot[1, 2]
    r20, r21, r22 = rot[2, 0], rot[2, 1], rot[2, 2]
    f = np.empty(8)
    lft = np.empty(8)
    s = np.empty((3, 8))  # near, left, right plane values (<= 0 inside)
    n = corners.shape[0]
    changes = 0
    for i in range(n):
        out3 = True  # wholly outside the near plane, so far
        out4 = True  # left, right, above, below
        out5 = True
        out6 = True
        out7 = True
        for c in range(8):
            dx = corners[i, c, 0] - px
            dy = corners[i, c, 1] - py
            dz = corners[i, c, 2] - pz
            fc = dx * r00 + dy * r10 + dz * r20
            lc = dx * r01 + dy * r11 + dz * r21
            uc = dx * r02 + dy * r12 + dz * r22
            f[c] = fc
            lft[c] = lc
            s0 = near_in - fc
            s1 = lc - left * fc
            s2 = right * fc - lc
            s[0, c] = s0
            s[1, c] = s1
            s[2, c] = s2
            out3 = out3 and s0 > 0.0
            out4 = out4 and s1 > 0.0
            out5 = out5 and s2 > 0.0
            out6 = out6 and uc - up * fc > 0.0
            out7 = out7 and down * fc - uc > 0.0
        cmin = inf
        cmax = -inf
        zc = inf
        outside = out3 or out4 or out5 or out6 or out7
        if not outside:
            for c in range(8):  # corners inside the wedge
                if s[0, c] <= tol and s[1, c] <= tol and s[2, c] <= tol:
                    u = cx - fx * lft[c] / f[c]
                    cmin = min(cmin, u)
                    cmax = max(cmax, u)
                    zc = min(zc, f[c])
            lo0, hi0 = inf, -inf  # chord on the near line (left coordinate)
            lo1, hi1 = inf, -inf  # chord on the left line (forward coordinate)
            lo2, hi2 = inf, -inf  # chord on the right line (forward coordinate)
            for e in range(12):
                a = edges[e, 0]
                b = edges[e, 1]
                sa, sb = s[0, a], s[0, b]
                if (sa <= 0.0) != (sb <= 0.0):
                    x = lft[a] + sa / (sa - sb) * (lft[b] - lft[a])
                    lo0 = min(lo0, x)
                    hi0 = max(hi0, x)
                sa, sb = s[1, a], s[1, b]
                if (sa <= 0.0) != (sb <= 0.0):
                    x = f[a] + sa / (sa - sb) * (f[b] - f[a])
                    lo1 = min(lo1, x)
                    hi1 = max(hi1, x)
                sa, sb = s[2, a], s[2, b]
                if (sa <= 0.0) != (sb <= 0.0):
                    x = f[a] + sa / (sa - sb) * (f[b] - f[a])
                    lo2 = min(lo2, x)
                    hi2 = max(hi2, x)
            lo0 = max(lo0, b_l)  # the near line's chord within the wedge
            hi0 = min(hi0, a_l)
            if lo0 <= hi0 + tol:
                zc = min(zc, near_in)
                cmin = min(cmin, cx - fx * hi0 / near_in)
                cmax = max(cmax, cx - fx * lo0 / near_in)
            lo1 = max(lo1, near_in)  # the side rays start on the near line
            if lo1 <= hi1 + tol:
                zc = min(zc, lo1)
                cmin = min(cmin, k[K_U_LEFT])
                cmax = max(cmax, k[K_U_LEFT])
            lo2 = max(lo2, near_in)
            if lo2 <= hi2 + tol:
                zc = min(zc, lo2)
                cmin = min(cmin, k[K_U_RIGHT])
                cmax = max(cmax, k[K_U_RIGHT])
        raw[i, 0] = cmin
        raw[i, 1] = cmax
        raw[i, 2] = zc
        hide = outside or zc == inf or _nearest(zc, k) >= k[K_DEPTH_LIMIT]
        if hide and far_on:
            never[i] = True
            c0[i] = 0
            c1[i] = int(top)
            zmin[i] = zc if zc < inf else k[K_NEAR]
        else:
            never[i] = False
            if zc == inf:  # outside the view: the defaults (drawn with far off)
                c0[i] = 0
                c1[i] = int(top)
                zmin[i] = k[K_NEAR]
            else:
                c0[i] = int(min(max(math.floor(cmin - m), 0.0), top))
                c1[i] = int(min(max(math.ceil(cmax + m), 0.0), top))
                zmin[i] = zc
        if not occluded_on:
            zmin[i] = -inf  # nothing ever counts as hidden behind the drawn depth
        w = not never[i] and not guess[i] and not duplicate[i]
        want[i] = w
        if w != shown[i]:
            changes += 1
    for j in range(planes.shape[0]):
        floor_hidden[j] = _plane_hidden(planes[j], pos, rot, rays, k)
    return changes


@njit(cache=True, error_model="numpy")
def _plane_hidden(
    plane: np.ndarray, pos: np.ndarray, rot: np.ndarray, rays: np.ndarray, k: np.ndarray
) -> bool:
    """True when every band ray meets the plane at z-depth >= max_depth, or never."""
    nx, ny, nz = plane[1, 0], plane[1, 1], plane[1, 2]
    height = nx * (pos[0] - plane[0, 0]) + ny * (pos[1] - plane[0, 1]) + nz * (pos[2] - plane[0, 2])
    if height <= 0.0:
        return False
    g0 = -(nx * rot[0, 0] + ny * rot[1, 0] + nz * rot[2, 0])  # downward slope per unit ray
    g1 = -(nx * rot[0, 1] + ny * rot[1, 1] + nz * rot[2, 1])
    g2 = -(nx * rot[0, 2] + ny * rot[1, 2] + nz * rot[2, 2])
    worst = -math.inf
    for r in range(rays.shape[1]):
        worst = max(worst, g0 * rays[0, r] + g1 * rays[1, r] + g2 * rays[2, r])
    if worst <= 0.0:
        return True
    return _nearest(height / worst, k) >= k[K_MAX_DEPTH]


@njit(cache=True, error_model="numpy")
def occlusion(
    buf: np.ndarray,  # (rows, w) raw depth buffer of the band (0..1)
    c0: np.ndarray,  # (n,) int64 first column of each part
    c1: np.ndarray,  # (n,) int64 last column
    zmin: np.ndarray,  # (n,) [m] nearest z-depth
    never: np.ndarray,  # (n,) bool
    duplicate: np.ndarray,  # (n,) bool
    shown: np.ndarray,  # (n,) bool: drawn in this render
    k: np.ndarray,  # (N_CONSTANTS,)
    col: np.ndarray,  # scratch (w,) [m]: farthest drawn depth per column
    reveal: np.ndarray,  # out (n,) int64: hidden parts that might show, first ``return``
    guess: np.ndarray,  # out (n,) bool: guess hidden next time
) -> int:
    """Check a band render against every part's bounds; return how many parts to reveal."""
    rows, w = buf.shape
    near, far = k[K_CLIP_NEAR], k[K_CLIP_FAR]
    background = k[K_BACKGROUND]
    for j in range(w):
        d = buf[0, j]
        for r in range(1, rows):
            d = max(d, buf[r, j])
        if d >= background:
            col[j] = math.inf
        else:
            col[j] = far * near / (far - (far - near) * d)
    gp = int(k[K_GUESS_PIXELS])
    gd = k[K_GUESS_DEPTH]
    top = w - 1
    count = 0
    for i in range(c0.shape[0]):
        guess[i] = False
        if never[i] or duplicate[i]:
            continue
        limit = _nearest(zmin[i], k)
        lo, hi = c0[i], c1[i]
        mx = -math.inf
        for j in range(lo, hi + 1):
            mx = max(mx, col[j])
        if mx < limit:
            g = mx
            for j in range(max(lo - gp, 0), lo):
                g = max(g, col[j])
            for j in range(hi + 1, min(hi + gp, top) + 1):
                g = max(g, col[j])
            guess[i] = g < limit - gd
        elif not shown[i]:
            reveal[count] = i
            count += 1
    return count


@njit(cache=True, error_model="numpy")
def floors(
    planes: np.ndarray,
    pos: np.ndarray,
    rot: np.ndarray,
    rays: np.ndarray,
    k: np.ndarray,
    hidden: np.ndarray,
) -> None:
    """Per ground plane (m, 2, 3): True in ``hidden`` when the band cannot see it."""
    for j in range(planes.shape[0]):
        hidden[j] = _plane_hidden(planes[j], pos, rot, rays, k)
