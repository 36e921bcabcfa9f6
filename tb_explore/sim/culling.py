"""Draw only what can reach the scan band: cheaper TinyRenderer renders, identical scans.

TinyRenderer's cost is almost all per shaded pixel (about 0.12 us each, measured here): a
body outside the view costs next to nothing, but every body in view is shaded wherever it
covers the band, even where a nearer body later overwrites it (back faces are culled; the
draw order is the creation order, so overdraw is common). A band render of the 2021
practice world shades several layers per pixel. ``BandCuller`` hides (alpha 0, which
TinyRenderer skips) what cannot change the *published* depth of the band:

- ``floor``: a ground plane the band's rays meet only at or beyond ``max_depth`` (always the
  case for a level camera: rows 235..244 look at most 0.47 deg down and meet the floor
  tens of metres away). Checked at every render from the camera's true attitude, so a
  tilted robot that could see the floor draws it.
- ``robot``: the robot's own visuals, when a render at setup (band plus margin rows, robot
  alone) writes no pixel. The robot moves rigidly with its camera, so once is enough.
- ``far``: static parts whose bounding box lies entirely outside the band, behind the near
  plane, beyond the far plane, or at z-depth >= ``max_depth`` (their pixels and whatever
  they hide read NaN either way).
- ``duplicates``: static parts with exactly the same corners as an earlier one (the same
  triangles give the same fragments: the depth buffer keeps the nearest, unchanged).
- ``occluded``: static parts whose bounding box lies, in every band pixel it could cover,
  behind what is drawn. Chosen from the previous render; after each render every hidden
  part is checked against the new depth and, if it might show, drawn and the band
  rendered again. The scan is therefore bit-identical to a render of everything.

Why identical: a hidden part's every fragment would sit in its projected rectangle at a
z-depth >= its box's nearest corner (less the renderer's depth error, ``DEPTH_REL``), which
is behind the drawn depth there, so it would lose every depth test (or be overwritten by
the same nearer fragment).
Parts straddling the camera plane, meshes and dynamic bodies are never culled.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from tb_explore.sim.bodies import BuiltWorld
from tb_explore.sim.camera import DepthCamera, projection_matrix, view_matrix
from tb_explore.sim.quiet import pybullet

log = logging.getLogger(__name__)


def _distinct_axes(planes: tuple[int, ...]) -> bool:
    """True when no two of the box faces among ``planes`` (0-5, axis = index % 3) are parallel."""
    faces = [x for x in planes if x < 6]
    return len({x % 3 for x in faces}) == len(faces)


_TRIPLES = np.array(
    [
        (i, j, k)
        for i in range(9)
        for j in range(i + 1, 9)
        for k in range(j + 1, 9)
        if _distinct_axes((i, j, k)) and (i, j, k) != (6, 7, 8)
    ]
)  # the triples of a clipped box's 9 planes (faces 0-5, near/left/right 6-8) that can meet


def _range_max_table(values: np.ndarray) -> np.ndarray:
    """Sparse table: row k holds the max of ``values[i : i + 2**k]`` (padded with -inf)."""
    n = values.shape[0]
    rows = [values]
    span = 1
    while 2 * span <= n:
        prev = rows[-1]
        row = np.full(n, -np.inf)
        row[: n - 2 * span + 1] = np.maximum(prev[: n - 2 * span + 1], prev[span : n - span + 1])
        rows.append(row)
        span *= 2
    return np.stack(rows)


def _range_max(table: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """max(values[lo : hi + 1]) for each pair of inclusive bounds (lo <= hi)."""
    length = hi - lo + 1
    k = np.floor(np.log2(length)).astype(np.int64)
    return np.maximum(table[k, lo], table[k, hi - (1 << k) + 1])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross products along the last axis (faster than np.cross on small arrays)."""
    out = np.empty_like(a)
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


# TinyRenderer's depth reads up to 0.07 % nearer than the true surface (float32 arithmetic;
# worst of 426 part renders in test_culling): every depth comparison keeps this safe margin.
DEPTH_REL = 0.01  # relative depth margin
DEPTH_MARGIN = 1e-3  # [m] absolute depth margin on top of it
PIXEL_MARGIN = 2  # [px] added around a part's projected rectangle
GUESS_PIXELS = 40  # [px] a part is guessed hidden next time only this far from any gap
GUESS_DEPTH = 0.05  # [m] ... and this far behind the drawn depth
ROBOT_MARGIN_ROWS = 8  # [rows] above and below the band that the robot must not reach
BACKGROUND = 1.0 - 1e-6  # depth-buffer values at or above this are background


@dataclass(frozen=True)
class Shortcuts:
    """Which shortcuts are on (each render shortcut leaves the scan bit-identical)."""

    floor: bool = True  # skip a ground plane the band cannot see within max_depth
    robot: bool = True  # skip the robot's own visuals when they never reach the band
    far: bool = True  # skip static parts outside the band, behind, or beyond max_depth
    occluded: bool = True  # skip static parts hidden behind nearer ones
    duplicates: bool = True  # skip static parts identical to an earlier one
    # physics, not rendering: drop the robot's collision shapes that the base always shields
    # (``robot_model.lean_robot``; used only where ``lean_is_safe`` holds for the world)
    lean_robot: bool = True

    @classmethod
    def none(cls) -> Shortcuts:
        """All shortcuts off (the plain scene)."""
        return cls(False, False, False, False, False, False)

    @property
    def any(self) -> bool:
        """True when at least one render shortcut is on."""
        return self.floor or self.robot or self.far or self.occluded or self.duplicates


@dataclass
class CullStats:
    """Counters of one culler (for the benchmark)."""

    renders: int = 0  # band renders asked for
    rerenders: int = 0  # extra renders because a hidden part might have shown
    drawn_parts: int = 0  # sum over renders of the parts drawn
    toggles: int = 0  # visibility changes sent to PyBullet
    raw_render: float = 0.0  # [s] wall time inside getCameraImage (the rest is culling)


class BandCuller:
    """Keeps the scene's visibility set to what a band render needs (see module doc)."""

    def __init__(
        self, client: int, built: BuiltWorld, robot: int, camera: DepthCamera, shortcuts: Shortcuts
    ) -> None:
        self.client = client
        self.camera = camera
        self.shortcuts = shortcuts
        self.stats = CullStats()
        info = camera.info
        self._w = info.width
        self._fx, self._fy, self._cx, self._cy = info.fx, info.fy, info.cx, info.cy
        self._near, self._far = camera.cfg.clip_near, camera.cfg.clip_far
        self._max_depth = camera.cfg.max_depth
        self._row_lo = camera.band_offset  # full-image rows of the band
        self._row_hi = camera.band_offset + camera.band_rows - 1
        # (body, link, rgba) of every part that can be toggled; corners for static boxes
        parts = [p for p in built.parts if p.corners is not None]
        self._parts = [(p.body, p.link, p.rgba) for p in parts]
        self._corners = (
            np.array([p.corners for p in parts], dtype=np.float64) if parts else np.zeros((0, 8, 3))
        )
        # each part's box: unit axes (rows), axis . centre, half sizes [m]
        k = self._corners
        edges = np.stack([k[:, 4] - k[:, 0], k[:, 2] - k[:, 0], k[:, 1] - k[:, 0]], axis=1)
        length = np.linalg.norm(edges, axis=2) if len(parts) else np.zeros((0, 3))
        self._axes = edges / np.where(length > 0, length, 1.0)[..., None]
        self._half = length / 2.0
        self._axis_c = np.einsum("ijk,ik->ij", self._axes, k.mean(axis=1))
        self._near_in = (1.0 - DEPTH_REL) * self._near - DEPTH_MARGIN  # [m] clip, with margin
        self._frustum_a, self._frustum_b = self._frustum()
        m = PIXEL_MARGIN
        up = (self._cy - (self._row_lo - m)) / self._fy  # up / f at the first row - m
        down = (self._cy - (self._row_hi + m)) / self._fy  # up / f at the last row + m
        rows = np.array([[-up, 0.0, 1.0], [down, 0.0, -1.0]])  # up <= f*up, up >= f*down
        self._corner_rays = np.array(
            [
                [1.0, -(u - self._cx) / self._fx, -(v - self._cy) / self._fy]
                for u in (-m, self._w - 1 + m)
                for v in (self._row_lo - m, self._row_hi + m)
            ]
        ).T  # (3, 4): the band's corner rays (forward, left, up), forward = 1
        self._planes_a = np.vstack([self._frustum_a, rows])
        self._planes_b = np.concatenate([self._frustum_b, [0.0, 0.0]])
        self._shown = np.ones(len(parts), dtype=bool)  # what PyBullet currently draws
        self._per_view = shortcuts.far or shortcuts.occluded  # classify parts at each render
        self._guess_hidden = np.zeros(len(parts), dtype=bool)
        self._duplicate = np.zeros(len(parts), dtype=bool)  # same corners as an earlier part
        if shortcuts.duplicates:
            for i in range(1, len(parts)):
                same = (self._corners[:i] == self._corners[i]).all(axis=(1, 2))
                self._duplicate[i] = bool(same.any())
        self._floors = list(built.planes) if shortcuts.floor else []
        self._floor_shown = [True] * len(self._floors)
        self._robot: tuple[int, list[tuple[int, list[float]]]] | None = None
        self._robot_shown = True
        if shortcuts.robot:
            self._robot = (robot, _link_colours(client, robot))
        self._robot_ok = False  # set by check_robot()

    # ------------------------------------------------------------------ visibility
    def _set(self, body: int, link: int, rgba: tuple[float, ...] | list[float], on: bool) -> None:
        colour = [rgba[0], rgba[1], rgba[2], rgba[3] if on else 0.0]
        pybullet.changeVisualShape(body, link, rgbaColor=colour, physicsClientId=self.client)
        self.stats.toggles += 1

    def _show_part(self, i: int, on: bool) -> None:
        if self._shown[i] != on:
            body, link, rgba = self._parts[i]
            self._set(body, link, rgba, on)
            self._shown[i] = on

    def _show_robot(self, on: bool) -> None:
        if self._robot is not None and self._robot_shown != on:
            body, links = self._robot
            for link, rgba in links:
                self._set(body, link, rgba, on)
            self._robot_shown = on

    def _show_floor(self, k: int, on: bool) -> None:
        if self._floor_shown[k] != on:
            body, _, _ = self._floors[k]
            self._set(body, -1, (1.0, 1.0, 1.0, 1.0), on)
            self._floor_shown[k] = on

    def show_all(self) -> None:
        """Draw everything (before a full-image render)."""
        for i in range(len(self._parts)):
            self._show_part(i, True)
        for k in range(len(self._floors)):
            self._show_floor(k, True)
        self._show_robot(True)

    # ------------------------------------------------------------------ robot check
    def check_robot(self, position: np.ndarray, rotation: np.ndarray) -> bool:
        """Render the band (with margin rows) with the robot alone; hide it if it is absent."""
        if self._robot is None:
            return False
        everything = [(b, -1) for b in _all_bodies(self.client) if b != self._robot[0]]
        colours = {b: _link_colours(self.client, b) for b, _ in everything}
        for b, _ in everything:
            for link, rgba in colours[b] or [(-1, [1.0, 1.0, 1.0, 1.0])]:
                self._set(b, link, rgba, False)
        rows = self.camera.band_rows + 2 * ROBOT_MARGIN_ROWS
        offset = self.camera.band_offset - ROBOT_MARGIN_ROWS
        proj = projection_matrix(self.camera.info, self._near, self._far, offset, rows)
        img = pybullet.getCameraImage(
            self._w,
            rows,
            viewMatrix=view_matrix(position, rotation),
            projectionMatrix=proj,
            shadow=0,
            renderer=pybullet.ER_TINY_RENDERER,
            flags=pybullet.ER_NO_SEGMENTATION_MASK,
            physicsClientId=self.client,
        )
        buf = np.asarray(img[3], dtype=np.float64)
        for b, _ in everything:
            for link, rgba in colours[b] or [(-1, [1.0, 1.0, 1.0, 1.0])]:
                self._set(b, link, rgba, True)
        self._robot_ok = bool((buf >= BACKGROUND).all())
        if not self._robot_ok:
            log.info("robot visuals reach the scan band: drawn in every render")
        return self._robot_ok

    # ------------------------------------------------------------------ per render
    def before(self, position: np.ndarray, rotation: np.ndarray) -> None:
        """Set visibility for a band render from this camera pose."""
        self.stats.renders += 1
        self._show_robot(not self._robot_ok)
        for k, (_, point, normal) in enumerate(self._floors):
            self._show_floor(k, not self._floor_hidden(position, rotation, point, normal))
        if not self._parts:
            return
        if not self._per_view:  # only duplicates: the same every time
            want = ~self._duplicate
        else:
            self._geo = self._classify(position, rotation)
            never, _, _, _ = self._geo
            want = ~never & ~self._guess_hidden & ~self._duplicate
        for i in np.flatnonzero(want != self._shown):
            self._show_part(int(i), bool(want[i]))

    def after(self, buf: np.ndarray) -> bool:
        """Check a band render's raw buffer; True when it must be rendered again.

        Shows every hidden part that might reach a pixel of the band, and updates the guess
        of which parts to hide next time.
        """
        if not self._parts or not self._per_view:
            return False
        never, c0, c1, zmin = self._geo
        d = np.asarray(buf, dtype=np.float64).reshape(-1, self._w).max(axis=0)
        near, far = self._near, self._far
        col_far = far * near / (far - (far - near) * d)  # [m] farthest drawn depth per column
        col_far[d >= BACKGROUND] = np.inf
        table = _range_max_table(col_far)
        todo = np.flatnonzero(~never & ~self._duplicate)
        lo, hi = c0[todo], c1[todo]
        limit = _nearest(zmin[todo])
        hidden = _range_max(table, lo, hi) < limit
        reveal = todo[~hidden & ~self._shown[todo]]
        for i in reveal:
            self._show_part(int(i), True)
        again = reveal.size > 0
        guess = np.zeros_like(self._guess_hidden)
        g0 = np.maximum(lo - GUESS_PIXELS, 0)
        g1 = np.minimum(hi + GUESS_PIXELS, self._w - 1)
        guess[todo] = hidden & (_range_max(table, g0, g1) < limit - GUESS_DEPTH)
        if again:
            self.stats.rerenders += 1
            self._guess_hidden &= False
        else:
            self._guess_hidden = guess
            self.stats.drawn_parts += int(self._shown.sum())
        return again

    # ------------------------------------------------------------------ geometry
    def _classify(self, position: np.ndarray, rotation: np.ndarray) -> tuple[np.ndarray, ...]:
        """Per part: never visible; first/last column it may cover; nearest z-depth [m].

        Boxes wholly outside one plane of the band's view (near, sides, rows) are never
        drawn. Every other box is clipped to the view of the band's columns (near plane and
        side planes, with margins) by enumerating the vertices of the clipped polytope: it
        can only be drawn inside the columns those vertices span, no nearer than their
        nearest.
        """
        n = len(self._parts)
        top = self._w - 1
        q = (self._corners - position) @ rotation  # (n, 8, 3) forward, left, up [m]
        never = ((q @ self._planes_a.T - self._planes_b) > 0.0).all(axis=1).any(axis=1)
        c0 = np.zeros(n)
        c1 = np.full(n, float(top))
        zmin = np.full(n, self._near)
        idx = np.flatnonzero(~never)
        if idx.size:
            empty, cmin, cmax, zc = self._clipped(idx, position, rotation)
            never[idx[empty]] = True
            keep = idx[~empty]
            m = PIXEL_MARGIN
            c0[keep], c1[keep], zmin[keep] = cmin[~empty] - m, cmax[~empty] + m, zc[~empty]
        never |= _nearest(zmin) >= min(self._max_depth, self._far)  # NaN or clipped
        if not self.shortcuts.far:
            never[:] = False
        c0 = np.where(never, 0, np.clip(np.floor(c0), 0, top)).astype(np.int64)
        c1 = np.where(never, top, np.clip(np.ceil(c1), 0, top)).astype(np.int64)
        if not self.shortcuts.occluded:
            zmin = np.full(n, -np.inf)  # nothing ever counts as hidden behind the drawn depth
        return never, c0, c1, zmin

    def _clipped(
        self, idx: np.ndarray, position: np.ndarray, rotation: np.ndarray
    ) -> tuple[np.ndarray, ...]:
        """Parts ``idx`` clipped to the view: (empty, first column, last column, nearest z)."""
        k = len(idx)
        axes = self._axes[idx] @ rotation  # (k, 3, 3): rows = box axes in the camera frame
        c = self._axis_c[idx] - self._axes[idx] @ position  # axis . (centre - camera)
        half = self._half[idx]
        a = np.empty((k, 9, 3))
        b = np.empty((k, 9))
        a[:, 0:3], b[:, 0:3] = axes, c + half
        a[:, 3:6], b[:, 3:6] = -axes, half - c
        a[:, 6:], b[:, 6:] = self._frustum_a, self._frustum_b
        t = _TRIPLES
        n1, n2, n3 = a[:, t[:, 0]], a[:, t[:, 1]], a[:, t[:, 2]]  # (k, 84, 3)
        c23, c31, c12 = _cross(n2, n3), _cross(n3, n1), _cross(n1, n2)
        det = (n1 * c23).sum(axis=2)
        ok = np.abs(det) > 1e-12
        det = np.where(ok, det, 1.0)
        x = b[:, t[:, 0], None] * c23 + b[:, t[:, 1], None] * c31 + b[:, t[:, 2], None] * c12
        x /= det[..., None]
        slack = np.matmul(x, a.transpose(0, 2, 1)) - b[:, None, :]  # (k, 84, 9)
        ok &= (slack <= 1e-7 * (1.0 + np.abs(b[:, None, :]))).all(axis=2)
        empty = ~ok.any(axis=1)
        fx = np.where(ok, x[..., 0], 1.0)
        u = self._cx - self._fx * x[..., 1] / fx
        cmin = np.where(ok, u, np.inf).min(axis=1)
        cmax = np.where(ok, u, -np.inf).max(axis=1)
        zc = np.where(ok, x[..., 0], np.inf).min(axis=1)
        return empty, cmin, cmax, zc

    def _frustum(self) -> tuple[np.ndarray, np.ndarray]:
        """The view of the band's columns as 3 planes a.q <= b in camera coordinates."""
        m = PIXEL_MARGIN
        left = (self._cx + m) / self._fx  # l / f at column -m
        right = (self._cx - (self._w - 1 + m)) / self._fx  # l / f at the last column + m
        a = np.array(
            [
                [-1.0, 0.0, 0.0],  # f >= near
                [-left, 1.0, 0.0],  # l <= f * left
                [right, -1.0, 0.0],  # l >= f * right
            ]
        )
        return a, np.array([-self._near_in, 0.0, 0.0])

    def _floor_hidden(
        self, position: np.ndarray, rotation: np.ndarray, point: np.ndarray, normal: np.ndarray
    ) -> bool:
        """True when every band ray meets the plane at z-depth >= max_depth, or never."""
        height = float(normal @ (position - point))  # [m] camera above the plane
        if height <= 0.0:
            return False
        worst = float((-(normal @ rotation) @ self._corner_rays).max())  # steepest slope down
        if worst <= 0.0:
            return True
        return _nearest(height / worst) >= self._max_depth


def _nearest(z: np.ndarray | float) -> np.ndarray | float:
    """The nearest depth [m] the renderer may report for a surface at true z-depth ``z``."""
    return z * (1.0 - DEPTH_REL) - DEPTH_MARGIN


def _all_bodies(client: int) -> list[int]:
    return [
        pybullet.getBodyUniqueId(i, physicsClientId=client)
        for i in range(pybullet.getNumBodies(physicsClientId=client))
    ]


def _link_colours(client: int, body: int) -> list[tuple[int, list[float]]]:
    """(link index, rgba) of each visual shape of a body."""
    seen: dict[int, list[float]] = {}
    for shape in pybullet.getVisualShapeData(body, physicsClientId=client):
        seen.setdefault(int(shape[1]), list(shape[7]))
    return sorted(seen.items())
