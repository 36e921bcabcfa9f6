"""The floor footprint of a triangle mesh's part inside a horizontal band, on a grid.

A cell is occupied when the band part of the mesh's surface projects onto it, or when its
centre lies inside the solid the mesh closes at some height of the band:

- every triangle is clipped to the band and projected on the floor: the cells its outline
  crosses are marked (sampled every half cell, so a wall made of single faces is a closed
  line of cells) and, when it is wide enough to hold cell centres, the cells whose centre it
  holds;
- the closed pieces of the mesh (along each edge as many faces run one way as the other)
  are sliced at heights through the band (the band's ends and every
  ``SLICE_STEP`` between); each slice is filled by scanline over cell centres where the
  winding number of its loops, oriented by the faces' normals (the solid on their left), is
  positive. So a solid's inside is filled, a hole in it or a closed box whose faces point
  inwards (a room seen from inside) is not, and open pieces (single faces used as walls,
  shells without a top or bottom) are their outline only.

Pure numpy; vertices are in the world frame [m], z up. The grid is ``[row, col] = [iy, ix]``,
row 0 at the lowest y, cell centres at ``origin + (index + 0.5) * res``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

SLICE_STEP = 0.025  # [m] spacing of the slices through the band
Z_TOL = 1e-6  # [m] a triangle must reach this far into the band to count (unit round-off)
END_INSET = 1e-4  # [m] the end slices lie this far inside the band
WELD = 1e-6  # [m] vertices closer than this (on a grid of this step) are one vertex
NUDGE = 1e-6  # [m] outline samples move this far against their face's normal and towards
# its centre: a face lying on a cell boundary marks the cell on its solid side only
_EDGES = ((0, 1), (1, 2), (2, 0))


@dataclass(frozen=True, eq=False)
class MeshBand:
    """A mesh's part inside a band, projected on the floor (grid independent)."""

    bottom_z: float  # [m] lowest vertex of the whole mesh
    top_z: float  # [m] highest vertex of the whole mesh
    outline: np.ndarray  # (E, 2, 2) [m] floor projections of the clipped triangles' edges
    inward: np.ndarray  # (E, 2) unit floor direction against the face's normal (0: level face)
    center: np.ndarray  # (E, 2) [m] centre of the edge's clipped triangle, projected
    areas: np.ndarray  # (A, 3, 2) [m] fan triangles of the clipped triangles, projected
    loops: tuple[np.ndarray, ...]  # per slice: (K, 2, 2) [m] oriented segments, solid on left

    @property
    def empty(self) -> bool:
        """True when no part of the mesh lies in the band."""
        return len(self.outline) == 0

    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) [m] of the band part's floor projection."""
        pts = self.outline.reshape(-1, 2)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


def weld(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(vertices, faces) with vertices on the same ``WELD`` grid point merged; faces that lose
    a corner to the merge are dropped."""
    keys = np.round(vertices / WELD).astype(np.int64)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    faces = inverse.reshape(-1)[faces]
    ok = (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])
    return vertices[first], faces[ok]


def mesh_band(vertices: np.ndarray, faces: np.ndarray, lo: float, hi: float) -> MeshBand:
    """What of the mesh (world-frame ``vertices`` (N, 3) [m], ``faces`` (M, 3)) lies in the
    band ``lo`` .. ``hi`` [m], ready to rasterise with :func:`rasterise`."""
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    z_all = vertices[faces.ravel(), 2] if len(faces) else np.zeros(1)
    bottom, top = float(z_all.min()), float(z_all.max())
    vertices, faces = weld(vertices, faces)
    closed = closed_faces(faces, len(vertices))
    tri = vertices[faces]  # (M, 3, 3)
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.linalg.norm(normal, axis=1)
    z = tri[:, :, 2]
    keep = (z.max(axis=1) > lo + Z_TOL) & (z.min(axis=1) < hi - Z_TOL) & (length > 0.0)
    tri, normal, faces = tri[keep], normal[keep] / length[keep, None], faces[keep]
    outline, inward, center, areas = _clipped_projection(tri, normal, lo, hi)
    # Only closed pieces are sliced and filled: an open one (a single wall face, a shell
    # without top or bottom) is its outline.
    faces, normal = faces[closed[keep]], normal[closed[keep]]
    loops: list[np.ndarray] = []
    vertical = np.abs(normal[:, 2]) < 1e-9
    last = None
    for h in slice_heights(lo, hi) if len(faces) else ():
        fa = vertices[faces, 2] >= h  # (M, 3): a vertex on the plane counts as above
        mixed = fa.any(axis=1) & ~fa.all(axis=1)
        # The same edges crossed, all on vertical faces: the same loops as the slice before
        # (a wall's slices are equal at every height), filled once.
        if last is not None and np.array_equal(fa, last) and bool(vertical[mixed].all()):
            continue
        last = fa
        seg = _slice(vertices, faces, normal, h, fa, mixed)
        if len(seg):
            loops.append(seg)
    return MeshBand(bottom, top, outline, inward, center, areas, tuple(loops))


def slice_heights(lo: float, hi: float) -> np.ndarray:
    """Heights [m] of the slices: the band's ends (``END_INSET`` inside) and every
    ``SLICE_STEP`` between."""
    a, b = lo + END_INSET, hi - END_INSET
    if b <= a:
        return np.array([0.5 * (lo + hi)])
    n = max(1, int(math.ceil((b - a) / SLICE_STEP)))
    return a + (b - a) * np.arange(n + 1) / n


# --------------------------------------------------------------------------- clipping


def _clipped_projection(
    tri: np.ndarray, normal: np.ndarray, lo: float, hi: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(outline edges (E, 2, 2), their ``inward`` and ``center`` (E, 2), fan triangles
    (A, 3, 2)) of the triangles (T, 3, 3) clipped to lo <= z <= hi, projected on the floor."""
    if len(tri) == 0:
        return np.zeros((0, 2, 2)), np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 3, 2))
    # Candidate corners of the clipped polygon: the vertices inside the band and the points
    # where the edges cross its two planes (at most 5 are valid, the polygon is convex).
    pts = [tri[:, k] for k in range(3)]
    valid = [(tri[:, k, 2] >= lo) & (tri[:, k, 2] <= hi) for k in range(3)]
    for i, j in _EDGES:
        a, b = tri[:, i], tri[:, j]
        for z0 in (lo, hi):
            da, db = a[:, 2] - z0, b[:, 2] - z0
            cross = da * db < 0.0
            with np.errstate(divide="ignore", invalid="ignore"):
                s = np.where(cross, da / np.where(cross, da - db, 1.0), 0.0)
            pts.append(a + s[:, None] * (b - a))
            valid.append(cross)
    P = np.stack(pts, axis=1)  # (T, 9, 3)
    V = np.stack(valid, axis=1)  # (T, 9)
    count = V.sum(axis=1)
    # Order the corners around their mean, in the triangle's own plane.
    center = (P * V[:, :, None]).sum(axis=1) / count[:, None]
    u = tri[:, 1] - tri[:, 0]
    u /= np.linalg.norm(u, axis=1)[:, None]
    w = np.cross(normal, u)
    rel = P - center[:, None, :]
    ang = np.arctan2(np.einsum("tkc,tc->tk", rel, w), np.einsum("tkc,tc->tk", rel, u))
    order = np.argsort(np.where(V, ang, np.inf), axis=1, kind="stable")[:, :5]
    poly = np.take_along_axis(P, order[:, :, None], axis=1)[:, :, :2]  # (T, 5, 2)
    idx = np.arange(5)
    # Outline edges i -> i + 1 (wrapping at the polygon's corner count).
    nxt = np.where(idx[None, :] + 1 < count[:, None], idx[None, :] + 1, 0)
    edge_ok = idx[None, :] < count[:, None]
    b2 = np.take_along_axis(poly, nxt[:, :, None], axis=1)
    edges = np.stack([poly, b2], axis=2)  # (T, 5, 2, 2)
    # A vertical triangle projects on a segment: its one edge, between the extreme corners.
    vertical = np.abs(normal[:, 2]) < 1e-9
    if np.any(vertical):
        along = np.stack([-normal[vertical, 1], normal[vertical, 0]], axis=1)
        t = np.einsum("tkc,tc->tk", poly[vertical], along)
        ok = edge_ok[vertical]
        first = np.argmin(np.where(ok, t, np.inf), axis=1)
        last = np.argmax(np.where(ok, t, -np.inf), axis=1)
        rows = np.arange(len(first))
        seg = edges[vertical]
        seg[:, 0, 0] = poly[vertical][rows, first]
        seg[:, 0, 1] = poly[vertical][rows, last]
        edges[vertical] = seg
        edge_ok[vertical] = idx[None, :] == 0
    outline = edges[edge_ok]
    n2 = normal[:, :2]
    n2_len = np.linalg.norm(n2, axis=1)
    inward = np.where(n2_len[:, None] > 1e-9, -n2 / np.maximum(n2_len, 1e-300)[:, None], 0.0)
    inward = np.broadcast_to(inward[:, None, :], (len(tri), 5, 2))[edge_ok]
    center2 = np.broadcast_to(center[:, None, :2], (len(tri), 5, 2))[edge_ok]
    # Fan triangles (0, i, i + 1) of every clipped polygon (``_area_cells`` keeps those wide
    # enough to hold a centre their outline does not already mark).
    fans = []
    for i in range(1, 4):
        ok = i + 1 < count
        if np.any(ok):
            fans.append(np.stack([poly[ok, 0], poly[ok, i], poly[ok, i + 1]], axis=1))
    areas = np.concatenate(fans, axis=0) if fans else np.zeros((0, 3, 2))
    return outline, inward, center2, areas


# --------------------------------------------------------------------------- slices


def _slice(
    vertices: np.ndarray,
    faces: np.ndarray,
    normal: np.ndarray,
    h: float,
    fa: np.ndarray,
    mixed: np.ndarray,
) -> np.ndarray:
    """(K, 2, 2) [m] the segments where the plane z = ``h`` cuts ``faces`` (closed pieces),
    oriented with the solid on their left; ``fa`` (M, 3): which corners are at or above
    ``h``, ``mixed`` (M,): the faces it crosses."""
    if not np.any(mixed):
        return np.zeros((0, 2, 2))
    f = faces[mixed]
    fa = fa[mixed]
    ends = []
    crossed = []
    for i, j in _EDGES:
        crosses = fa[:, i] != fa[:, j]
        a = np.minimum(f[:, i], f[:, j])  # canonical order: the same point on both faces
        b = np.maximum(f[:, i], f[:, j])
        va, vb = vertices[a], vertices[b]
        s = (h - va[:, 2]) / np.where(crosses, vb[:, 2] - va[:, 2], 1.0)
        ends.append((va + s[:, None] * (vb - va))[:, :2])
        crossed.append(crosses)
    E = np.stack(ends, axis=1)  # (K, 3, 2)
    pick = np.argsort(~np.stack(crossed, axis=1), axis=1, kind="stable")[:, :2]
    p = np.take_along_axis(E, pick[:, :, None], axis=1)  # (K, 2, 2): the two crossed edges
    # Orient each segment along z x n: a solid with outward normals lies on its left.
    d = p[:, 1] - p[:, 0]
    n = normal[mixed]
    flip = (-n[:, 1] * d[:, 0] + n[:, 0] * d[:, 1]) < 0.0
    p[flip] = p[flip][:, ::-1]
    return p


def closed_faces(faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """Bool (M,): the faces of connected pieces of surface that are closed and consistently
    wound: along every edge of the piece as many faces run one way as the other (two for a
    plain solid, four where two solids share an edge)."""
    m = len(faces)
    a, b = faces.ravel(), faces[:, [1, 2, 0]].ravel()  # directed edges, three per face
    key = np.minimum(a, b) * n_vertices + np.maximum(a, b)
    order = np.argsort(key, kind="stable")
    ks = key[order]
    start = np.r_[True, ks[1:] != ks[:-1]]
    group = np.cumsum(start) - 1
    count = np.bincount(group)
    forward = np.bincount(group, weights=(a < b)[order])
    good = np.empty(len(key), dtype=bool)
    good[order] = (2 * forward == count)[group]
    face_good = good.reshape(-1, 3).all(axis=1)
    face = order // 3  # the face of each sorted edge
    pairs = np.stack([face[:-1][~start[1:]], face[1:][~start[1:]]], axis=1)
    label = _components(pairs, m)
    bad = np.zeros(m, dtype=bool)
    bad[label[~face_good]] = True
    return ~bad[label]


def _components(e: np.ndarray, n: int) -> np.ndarray:
    """Component label (the least node index) of each of ``n`` nodes joined by edges (K, 2):
    min-label hooking with pointer jumping."""
    parent = np.arange(n)
    while True:
        pa, pb = parent[e[:, 0]], parent[e[:, 1]]
        if np.array_equal(pa, pb):
            return parent
        m = np.minimum(pa, pb)
        np.minimum.at(parent, pa, m)
        np.minimum.at(parent, pb, m)
        while True:
            jumped = parent[parent]
            if np.array_equal(jumped, parent):
                break
            parent = jumped


# --------------------------------------------------------------------------- raster


@dataclass(frozen=True, eq=False)
class MeshCells:
    """A mesh's band part on a grid (flat indices ``row * W + col``)."""

    cells: np.ndarray  # (N,) sorted flat indices of the occupied cells
    solid: np.ndarray  # (N,) bool: the cell's centre lies inside the solid or under a face
    # (K, 2) flat (cell, partner): ``cell`` is marked by the outline only (its centre lies
    # outside the mesh) and ``partner`` is its neighbour across the face (either way) that
    # the mesh also occupies
    partners: np.ndarray


def rasterise(
    band: MeshBand, origin: tuple[float, float], res: float, shape: tuple[int, int]
) -> MeshCells:
    """The cells the band part occupies on the grid of ``shape`` (H, W) with lower-left
    corner ``origin`` [m] and ``res`` [m/cell]."""
    none = MeshCells(np.zeros(0, np.int64), np.zeros(0, bool), np.zeros((0, 2), np.int64))
    if band.empty:
        return none
    # scratch windows over the band part's bounding box (cells are marked once there)
    xmin, ymin, xmax, ymax = band.bounds()
    c0 = max(0, int(math.floor((xmin - origin[0]) / res)) - 1)
    r0 = max(0, int(math.floor((ymin - origin[1]) / res)) - 1)
    c1 = min(shape[1], int(math.ceil((xmax - origin[0]) / res)) + 1)
    r1 = min(shape[0], int(math.ceil((ymax - origin[1]) / res)) + 1)
    if c0 >= c1 or r0 >= r1:
        return none
    solid = np.zeros((r1 - r0, c1 - c0), dtype=bool)
    line = np.zeros_like(solid)

    def mark(window: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> None:
        ok = (rows >= r0) & (rows < r1) & (cols >= c0) & (cols < c1)
        window[rows[ok] - r0, cols[ok] - c0] = True

    mark(solid, *_area_cells(band.areas, origin, res, shape))
    for seg in band.loops:
        mark(solid, *_fill_cells(seg, origin, res, shape))
    pts, across = _outline_samples(band, res)
    rows, cols = _cell_of(pts, origin, res)
    mark(line, rows, cols)
    occupied = solid | line
    # Partners of the outline-only cells: the cell one cell across the face from each of its
    # samples, either way, when the mesh occupies it; and every neighbour on the face's
    # inner side whose centre lies inside (a corner's is diagonal).
    inside = (rows >= r0) & (rows < r1) & (cols >= c0) & (cols < c1)
    inside[inside] = (line & ~solid)[rows[inside] - r0, cols[inside] - c0]
    pts, across, rows, cols = pts[inside], across[inside], rows[inside], cols[inside]
    width = shape[1]
    # (cell flat index) * 9 + 3 * (dr + 1) + (dc + 1); neighbouring samples repeat a key
    keys: list[np.ndarray] = []

    def pair(pr: np.ndarray, pc: np.ndarray, window: np.ndarray, ok: np.ndarray) -> None:
        ok &= (pr >= r0) & (pr < r1) & (pc >= c0) & (pc < c1) & ((pr != rows) | (pc != cols))
        ok[ok] = window[pr[ok] - r0, pc[ok] - c0]
        key = (
            (rows[ok] * width + cols[ok]) * 9 + 3 * (pr[ok] - rows[ok] + 1) + pc[ok] - cols[ok] + 1
        )
        keys.append(key[np.r_[True, key[1:] != key[:-1]]] if len(key) else key)

    for sign in (1.0, -1.0):
        pr, pc = _cell_of(pts + sign * res * across, origin, res)
        pair(pr, pc, occupied, np.ones(len(pts), dtype=bool))
    for dr, dc in _NEIGHBOURS:
        pair(rows + dr, cols + dc, solid, (dc * across[:, 0] + dr * across[:, 1]) > 0.0)
    rr, cc = np.nonzero(occupied)
    key = np.unique(np.concatenate(keys))
    cell, d = key // 9, key % 9
    partner = cell + (d // 3 - 1) * width + (d % 3 - 1)
    return MeshCells(
        (rr + r0) * shape[1] + (cc + c0), solid[rr, cc], np.stack([cell, partner], axis=1)
    )


_Cells = tuple[np.ndarray, np.ndarray]  # (rows, cols)
_NEIGHBOURS = tuple((dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if dr or dc)
_NONE: _Cells = (np.zeros(0, np.int64), np.zeros(0, np.int64))


def _cell_of(pts: np.ndarray, origin: tuple[float, float], res: float) -> _Cells:
    """(rows, cols) of the cells holding the points (N, 2) [m] (may lie outside the grid)."""
    cols = np.floor((pts[:, 0] - origin[0]) / res).astype(np.int64)
    rows = np.floor((pts[:, 1] - origin[1]) / res).astype(np.int64)
    return rows, cols


def _outline_samples(band: MeshBand, res: float) -> tuple[np.ndarray, np.ndarray]:
    """(points (S, 2) [m], unit directions across their face (S, 2), 0 on level faces)
    along the outline edges, every half cell (ends included: consecutive samples lie in
    neighbouring cells, so a line of cells is closed)."""
    seg = band.outline
    length = np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1)
    n = np.maximum(2, np.ceil(length / (res / 2.0)).astype(np.int64) + 1)
    which = np.repeat(np.arange(len(seg)), n)
    start = np.cumsum(n) - n
    t = (np.arange(int(n.sum())) - start[which]) / (n[which] - 1)
    pts = seg[which, 0] + t[:, None] * (seg[which, 1] - seg[which, 0])
    to_center = band.center[which] - pts
    dist = np.linalg.norm(to_center, axis=1)
    to_center /= np.where(dist > 0.0, dist, 1.0)[:, None]
    pts += NUDGE * (band.inward[which] + to_center)
    return pts, band.inward[which]


def _area_cells(
    tris: np.ndarray, origin: tuple[float, float], res: float, shape: tuple[int, int]
) -> _Cells:
    """(rows, cols) of the cells whose centre lies inside (or on) one of the triangles
    (A, 3, 2) [m]. Triangles narrower than half a cell are skipped: a centre inside one lies
    within a quarter cell of its outline, whose samples mark that cell already."""
    if len(tris) == 0:
        return _NONE
    a, b, c = tris[:, 0], tris[:, 1], tris[:, 2]
    area2 = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    longest = np.max(np.linalg.norm(tris - np.roll(tris, 1, axis=1), axis=2), axis=1)
    wide = np.abs(area2) / np.maximum(longest, 1e-300) >= res / 2.0  # width [m]
    tris, area2 = tris[wide], area2[wide]
    if len(tris) == 0:
        return _NONE
    lo = (tris.min(axis=1) - np.asarray(origin)) / res - 0.5
    hi = (tris.max(axis=1) - np.asarray(origin)) / res - 0.5
    c0 = np.maximum(np.ceil(lo[:, 0]).astype(np.int64), 0)
    r0 = np.maximum(np.ceil(lo[:, 1]).astype(np.int64), 0)
    c1 = np.minimum(np.floor(hi[:, 0]).astype(np.int64), shape[1] - 1)
    r1 = np.minimum(np.floor(hi[:, 1]).astype(np.int64), shape[0] - 1)
    nc = np.maximum(c1 - c0 + 1, 0)
    nr = np.maximum(r1 - r0 + 1, 0)
    count = nc * nr
    which = np.repeat(np.arange(len(tris)), count)
    if len(which) == 0:
        return _NONE
    k = np.arange(len(which)) - (np.cumsum(count) - count)[which]
    rows = r0[which] + k // np.maximum(nc[which], 1)
    cols = c0[which] + k % np.maximum(nc[which], 1)
    x = origin[0] + (cols + 0.5) * res
    y = origin[1] + (rows + 0.5) * res
    sign = np.sign(area2)[which]
    inside = np.ones(len(which), dtype=bool)
    t = tris[which]
    for i in range(3):
        p, q = t[:, i], t[:, (i + 1) % 3]
        cross = (q[:, 0] - p[:, 0]) * (y - p[:, 1]) - (q[:, 1] - p[:, 1]) * (x - p[:, 0])
        inside &= sign * cross >= -1e-12
    return rows[inside], cols[inside]


def _fill_cells(
    seg: np.ndarray, origin: tuple[float, float], res: float, shape: tuple[int, int]
) -> _Cells:
    """(rows, cols) of the cells whose centre has a positive winding number about the
    oriented closed segments (K, 2, 2) [m]: a scanline along each row of centres (half-open
    in y)."""
    y0, y1 = seg[:, 0, 1], seg[:, 1, 1]
    ylo, yhi = np.minimum(y0, y1), np.maximum(y0, y1)
    # rows whose centre y satisfies ylo <= y < yhi
    r0 = np.maximum(np.ceil((ylo - origin[1]) / res - 0.5).astype(np.int64), 0)
    r1 = np.minimum(np.ceil((yhi - origin[1]) / res - 0.5).astype(np.int64) - 1, shape[0] - 1)
    count = np.maximum(r1 - r0 + 1, 0)
    which = np.repeat(np.arange(len(seg)), count)
    if len(which) == 0:
        return _NONE
    rows = r0[which] + np.arange(len(which)) - (np.cumsum(count) - count)[which]
    yc = origin[1] + (rows + 0.5) * res
    s = seg[which]
    t = (yc - s[:, 0, 1]) / (s[:, 1, 1] - s[:, 0, 1])
    x = s[:, 0, 0] + t * (s[:, 1, 0] - s[:, 0, 0])
    up = np.where(s[:, 1, 1] > s[:, 0, 1], 1, -1)
    order = np.lexsort((x, rows))
    rows, x, up = rows[order], x[order], up[order]
    # winding just right of each crossing: minus the running sum of the signs in its row
    csum = np.cumsum(up)
    first = np.r_[True, rows[1:] != rows[:-1]]
    base = np.maximum.accumulate(np.where(first, np.arange(len(rows)), 0))
    before = np.where(base > 0, csum[np.maximum(base - 1, 0)], 0)
    wind = -(csum - before)
    same = rows[:-1] == rows[1:]
    fill = same & (wind[:-1] > 0)
    xa, xb, rr = x[:-1][fill], x[1:][fill], rows[:-1][fill]
    ca = np.maximum(np.ceil((xa - origin[0]) / res - 0.5).astype(np.int64), 0)
    cb = np.minimum(np.floor((xb - origin[0]) / res - 0.5).astype(np.int64), shape[1] - 1)
    n = np.maximum(cb - ca + 1, 0)
    which = np.repeat(np.arange(len(ca)), n)
    cols = ca[which] + np.arange(len(which)) - (np.cumsum(n) - n)[which]
    return rr[which], cols
