"""Compiled (numba) loops of the wavefront and of component labelling.

Both reproduce the numpy formulations they replace bit for bit:

- :func:`relax_lines` is one family of a wavefront round of
  :class:`tb_explore.core.planning._Sweeps`: along each line a running minimum of
  ``d - off`` plus ``off`` (forward), then a running minimum of that plus ``off_r``, less
  ``off_r`` (backward). The same IEEE operations on the same operands give the same
  values on every passable cell; the sentinel index (outside the grid) reads as inf and
  is never written.
- :func:`label_rowmajor` numbers the components of a mask in row-major order of their
  first cell, the numbering :func:`tb_explore.core.frontier.label_components` documents.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def relax_lines(  # type: ignore[no-untyped-def]
    d: np.ndarray, idx: np.ndarray, off: np.ndarray, off_r: np.ndarray, sentinel: int
) -> None:
    """Relax every line ``idx[line, :]`` (flat indices into ``d``) both ways, in place."""
    nlines, npos = idx.shape
    inf = np.inf
    fwd = np.empty(npos)
    for li in range(nlines):
        m = inf
        for p in range(npos):
            k = idx[li, p]
            v = inf if k == sentinel else d[k]
            x = v - off[li, p]
            if x < m:
                m = x
            fwd[p] = m + off[li, p]
        m = inf
        for p in range(npos - 1, -1, -1):
            x = fwd[p] + off_r[li, p]
            if x < m:
                m = x
            k = idx[li, p]
            if k != sentinel:
                d[k] = m - off_r[li, p]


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
