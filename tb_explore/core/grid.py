"""Log-odds occupancy grid in the world frame, fed by laser scans and bumper hits.

Layout: ``log_odds[row, col]`` with ``row = iy`` (row 0 = lowest y) and ``col = ix``;
cell ``[0, 0]``'s lower-left corner is at ``origin`` (x0, y0) [m]; cell (r, c) covers
``x0 + c*res .. x0 + (c+1)*res`` and ``y0 + r*res .. y0 + (r+1)*res``.

Beam rules (gmapping as the course ran it):
- NaN beams add nothing (no free space, no endpoint).
- Beams shorter than ``range_min`` are ignored.
- Finite beams up to ``usable_range`` clear the cells they cross and mark their endpoint
  cell occupied; the endpoint cell is never cleared by the same scan. The endpoint cell is
  the first one along the beam whose centre lies behind the face (``center_rule``, the
  normal from the range slope), else the cell ``hit_push`` (half a cell) inside the obstacle
  along the normal, or along the beam at edges (``_endpoint_kernel``); grazing returns on
  smooth surfaces add less than ``l_occ``.
- Finite beams longer than ``usable_range`` and ``+inf`` beams (depthimage_to_laserscan's
  "no return within range") are cut at ``usable_range``: free space up to there, no
  endpoint.
Each cell receives at most one update per scan (free or occupied).

Bumper hits (``mark_bump``) add ``l_bump``; with ``bump_sticky`` such cells are never
cleared again by beams, because the obstacles only the bumpers find (the low brick wall)
lie under the scan plane and every later scan would otherwise erase them.

Depth marks (``update_depth``, the depth obstacle layer): points of the depth image's lower
rows between the floor margin and the robot's height raise their cell to ``l_mark`` and
flag it in ``depth``, unless the same image saw through the cell's centre; scans never
clear such cells (they pass over what is under them). A depth mark is cleared, and its
cell set back to unknown for the scans to decide, when a later depth image's rays pass
through the cell's centre (at the floor margin and at the lowest point that marked it)
and end beyond. The same images free floor: a ray that met the floor frees the cells of
its ground track where it ran below the floor margin (``free_floor``), one ``l_free`` each.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from tb_explore.config import DepthLayerConfig, MapperConfig
from tb_explore.core import announce_kernel_compile
from tb_explore.core._endpoint_kernel import cell_max_weights, center_push, push_and_weight
from tb_explore.core._grid_kernels import track_cells
from tb_explore.core.depth_points import project_depth, scan_explains, scan_return, seen_through
from tb_explore.core.geometry import to_world_array
from tb_explore.msgs import DepthImage, Header, LaserScan, MapMetaData, OccupancyGrid, Pose2D

log = logging.getLogger(__name__)

# Bumper direction [rad] relative to the heading, used when a hit has no contact point.
BUMPER_DIRECTIONS = {0: math.radians(60.0), 1: 0.0, 2: math.radians(-60.0)}


def bump_point(
    contact: tuple[float, float] | None, bumper: int, robot_radius: float
) -> tuple[float, float]:
    """Base-frame point [m] of a bumper hit: the contact point when the simulator gave one,
    else the robot's edge in the direction of the bumper that fired."""
    if contact is not None:
        return float(contact[0]), float(contact[1])
    d = BUMPER_DIRECTIONS.get(int(bumper), 0.0)
    return robot_radius * math.cos(d), robot_radius * math.sin(d)


def bump_patch(
    pose: Pose2D, point_base: tuple[float, float], halfwidth: float, depth: float, res: float
) -> np.ndarray:
    """World points (N, 2) [m] covering a bumper hit at ``point_base`` (base frame).

    The contact is pushed half a cell outwards so it lands in the obstacle; the patch spans
    ``halfwidth`` either side along the robot's edge and ``depth`` further out, sampled at
    half a cell. Empty when the point is at the robot's centre.
    """
    bx, by = float(point_base[0]), float(point_base[1])
    rad = math.hypot(bx, by)
    if rad < 1e-9:
        return np.zeros((0, 2))
    ux, uy = bx / rad, by / rad
    step = 0.5 * res
    n_side = int(math.ceil(halfwidth / step))
    offsets = np.linspace(-halfwidth, halfwidth, 2 * n_side + 1) if n_side > 0 else np.zeros(1)
    depths = np.arange(0.0, depth + 1e-9, step) + (rad + step)
    o, d = np.meshgrid(offsets, depths)
    local = np.column_stack([(ux * d - uy * o).ravel(), (uy * d + ux * o).ravel()])
    return to_world_array(pose, local)


@dataclass(frozen=True)
class _Fan:
    """What every scan with the same beams (count, first angle, increment) shares: the
    beam angles and the layout of the sample lines.

    Lines, in order: the groups of 16 adjacent beams, of 8, 4 and 2 (the coarse lines,
    each level counted as if the beams were padded to a multiple of 16), then the single
    beams. A padded group (no real beam) gets a reach of 0, so it never gets a sample.
    """

    angles: np.ndarray  # [rad] (nb,) beam angles in the sensor frame
    padded: int  # beams rounded up to a multiple of 16
    levels: tuple[tuple[int, int], ...]  # line index range of each coarse level, 16 first
    reach: np.ndarray  # [cells] (coarse,) range where a group's fan is half a cell wide
    ends: np.ndarray  # (2, coarse) first and last beam of each group
    parents: tuple[np.ndarray, ...]  # line index of the parent group, levels 8, 4, 2, 1

    @property
    def coarse(self) -> int:
        """Number of coarse lines."""
        return self.levels[-1][1]

    @staticmethod
    def build(nb: int, angle_min: float, inc: float) -> _Fan:
        """The tables for ``nb`` beams from ``angle_min`` every ``inc`` [rad]."""
        padded = -(-nb // 16) * 16
        levels, reach, ends, parents = [], [], [], []
        offset = 0
        for s in (16, 8, 4, 2):
            g0 = np.arange(0, padded, s)
            g1 = np.minimum(g0 + s, nb) - 1
            real = g0 < nb
            width = (g1 - g0 + 1) * abs(inc)  # [rad] angular width of the group
            with np.errstate(divide="ignore"):
                reach.append(np.where(real, 0.5 / np.where(real, width, 1.0), 0.0))
            ends.append(np.minimum(np.stack([g0, g1]), nb - 1))
            if levels:
                parents.append(levels[-1][0] + np.arange(g0.size) // 2)
            levels.append((offset, offset + g0.size))
            offset += g0.size
        parents.append(levels[-1][0] + np.arange(nb) // 2)
        return _Fan(
            angles=angle_min + inc * np.arange(nb),
            padded=padded,
            levels=tuple(levels),
            reach=np.concatenate(reach),
            ends=np.concatenate(ends, axis=1),
            parents=tuple(parents),
        )


def _logit(p: float) -> float:
    return math.log(p / (1.0 - p))


STANDALONE_SIZE = 16.0  # [m] side of a fitted mapper's square when no world is given


def map_frame(
    cfg: MapperConfig,
    center: tuple[float, float],
    world_extent: tuple[float, float, float, float] | None = None,
) -> tuple[tuple[float, float], tuple[int, int]]:
    """The map's lower-left corner (x, y) [m] and shape (rows, cols) [cells].

    ``cfg.size`` > 0: a square of that side centred on ``center`` (the start). Otherwise the
    map is fitted to ``world_extent`` (xmin, xmax, ymin, ymax) [m] plus ``cfg.fit_margin`` on
    every side, and to ``center``; without an extent, a ``STANDALONE_SIZE`` square around
    ``center``. The corner is snapped to whole cells of the world frame, so map cells line
    up with world-aligned grids (ground truth, other runs' maps) whatever the start pose: an
    unsnapped map is offset by a fraction of a cell, which moves every wall face by one cell
    on one side of the arena.
    """
    res = float(cfg.resolution)
    cx, cy = float(center[0]), float(center[1])
    if cfg.size > 0.0 or world_extent is None:
        n = int(round((cfg.size if cfg.size > 0.0 else STANDALONE_SIZE) / res))
        half = n * res / 2.0
        origin = (math.floor((cx - half) / res) * res, math.floor((cy - half) / res) * res)
        return origin, (n, n)
    m = float(cfg.fit_margin)
    xmin, xmax = min(world_extent[0], cx) - m, max(world_extent[1], cx) + m
    ymin, ymax = min(world_extent[2], cy) - m, max(world_extent[3], cy) + m
    c0, r0 = math.floor(xmin / res), math.floor(ymin / res)
    cols, rows = math.ceil(xmax / res) - c0, math.ceil(ymax / res) - r0
    return (c0 * res, r0 * res), (rows, cols)


class OccupancyMapper:
    """A log-odds occupancy grid in the world frame: fitted to ``world_extent`` (xmin, xmax,
    ymin, ymax) [m], or a square of ``cfg.size`` metres centred on ``center`` (see
    :func:`map_frame`)."""

    def __init__(
        self,
        cfg: MapperConfig,
        center: tuple[float, float] = (0.0, 0.0),
        world_extent: tuple[float, float, float, float] | None = None,
        *,
        frame: tuple[tuple[float, float], tuple[int, int]] | None = None,
    ) -> None:
        """``frame``: the corner [m] and shape [cells] of another mapper (a replay of its
        inputs), instead of :func:`map_frame`'s."""
        announce_kernel_compile()  # a run builds its mapper before any kernel runs
        self.cfg = cfg
        self.resolution = float(cfg.resolution)  # [m/cell]
        if frame is None:
            frame = map_frame(cfg, center, world_extent)
        (ox, oy), (rows, cols) = frame
        self.origin = (float(ox), float(oy))  # [m] the lower-left corner
        self.shape = (int(rows), int(cols))  # (H, W) [cells]
        n_cells = self.shape[0] * self.shape[1]
        self.log_odds = np.zeros(self.shape, np.float32)
        self.observed = np.zeros(self.shape, bool)  # touched by any beam or bump
        self.bumped = np.zeros(self.shape, bool)  # marked by a bumper hit
        self.depth = np.zeros(self.shape, bool)  # marked by the depth obstacle layer
        # [m] height of the lowest depth point that marked each cell (inf: no depth mark)
        self.depth_height = np.full(self.shape, np.inf, np.float32)
        self._depth_cells = np.zeros(0, np.intp)  # flat indices where ``depth``
        self.scan_hit = np.zeros(self.shape, bool)  # a scan's endpoint landed here
        self._l_occ_thr = _logit(cfg.occupied_threshold)
        self._l_free_thr = _logit(cfg.free_threshold)
        # Scratch: sampled-cell marks (all False between scans), half-cell steps [cells].
        self._touched = np.zeros(n_cells, bool)
        self._hit_weight = np.zeros(n_cells)  # scratch: best weight per endpoint cell
        # The endpoint rules' constants (see ``_endpoint_kernel.push_and_weight``).
        self._push_on = cfg.push_max_incidence > 0.0
        self._tan_push = math.tan(math.radians(cfg.push_max_incidence)) if self._push_on else 0.0
        self._tan_from = math.tan(math.radians(cfg.grazing_from))
        self._cos_from = math.cos(math.radians(cfg.grazing_from))
        self._bumped_cells = np.zeros(0, np.intp)  # flat indices where ``bumped``
        self._steps = np.zeros(0)
        self._fans: dict[tuple[int, float, float], _Fan] = {}
        # OccupancyGrid values (-1 never observed, else round(p * 100)), kept up to date at
        # the cells each update touches, so ``to_msg`` is a copy instead of a full pass.
        self._data = np.full(self.shape, -1, np.int8)

    # ----------------------------------------------------------------- geometry
    @property
    def height(self) -> int:
        """Rows [cells] (along y)."""
        return self.shape[0]

    @property
    def width(self) -> int:
        """Columns [cells] (along x)."""
        return self.shape[1]

    def world_to_cell(self, x: np.ndarray | float, y: np.ndarray | float) -> tuple:
        """World (x, y) [m] -> (row, col) integer cell indices (vectorised, unchecked)."""
        r = np.floor((np.asarray(y, float) - self.origin[1]) / self.resolution).astype(np.int64)
        c = np.floor((np.asarray(x, float) - self.origin[0]) / self.resolution).astype(np.int64)
        return r, c

    def cell_to_world(self, r: np.ndarray | float, c: np.ndarray | float) -> tuple:
        """(row, col) -> world (x, y) [m] of the cell centre (vectorised)."""
        x = self.origin[0] + (np.asarray(c, float) + 0.5) * self.resolution
        y = self.origin[1] + (np.asarray(r, float) + 0.5) * self.resolution
        return x, y

    def in_bounds(self, r: np.ndarray | int, c: np.ndarray | int) -> np.ndarray:
        """True where (row, col) lies inside the map."""
        r, c = np.asarray(r), np.asarray(c)
        return (r >= 0) & (r < self.height) & (c >= 0) & (c < self.width)

    # ----------------------------------------------------------------- updates
    def update(self, scan: LaserScan, sensor_pose: Pose2D) -> None:
        """Integrate one scan taken from ``sensor_pose`` (the camera's world pose).

        Free space is sampled at half-cell spacing. Near the sensor neighbouring beams are
        far closer than a cell, so groups of ``s`` adjacent beams (s = 16, 8, 4, 2) share
        one central sample line while the group's angular width at that range stays below
        half a cell, and only up to the group's shortest beam; finer groups and finally
        the single beams take over beyond. The lines stay at most half a cell apart, so
        every cell inside the beam fan still gets a sample, at a third of the cost.

        Only the cells the scan touches are visited (no pass over the whole grid).
        """
        cfg = self.cfg
        ranges = np.asarray(scan.ranges, dtype=np.float64)
        nb = ranges.size
        if nb == 0:
            return
        res = self.resolution
        h, w = self.shape
        fan = self._fan(nb, float(scan.angle_min), float(scan.angle_increment))
        nc, nl = fan.coarse, fan.coarse + nb
        # Directions [rad] of the lines: a group's runs along the mean of its first and
        # last beams' directions, a single beam's along the beam.
        direction = np.empty(nl)
        theta = direction[nc:]  # world beam directions
        np.add(fan.angles, sensor_pose.theta, out=theta)
        mean = theta.take(fan.ends)
        np.add(mean[0], mean[1], out=direction[:nc])
        direction[:nc] *= 0.5
        # Per line: [0] its samples' offset (filled in ``_sample``), [1], [2] cos and sin
        # of its direction.
        lines = np.empty((3, nl))
        np.cos(direction, out=lines[1])
        np.sin(direction, out=lines[2])
        dx, dy = lines[1, nc:], lines[2, nc:]
        # NaN compares False: usable excludes NaN, hit excludes NaN and +inf.
        usable = ranges >= scan.range_min
        hit = usable & (ranges <= cfg.usable_range)
        # Cell units from here on: sensor at (sx, sy), lengths in cells.
        sx = (sensor_pose.x - self.origin[0]) / res
        sy = (sensor_pose.y - self.origin[1]) / res
        sxy = np.array([[sx], [sy]])
        # A return lies on the obstacle's surface; its endpoint must land in a cell whose
        # centre is inside the obstacle, not in the free cell in front of it (which would
        # thicken every wall): pushed ``hit_push`` deeper along the surface normal, or,
        # with the centre rule, in the first cell along the beam whose centre is behind it.
        push, weight, tan_signed = self._push_and_weight(ranges, float(scan.angle_increment))
        if cfg.center_rule:
            sign = 1.0 if scan.angle_increment > 0 else -1.0
            walk = cfg.center_walk / res  # [cells]
            center_push(ranges, tan_signed, dx, dy, sign, sx, sy, res, walk, push)
        lc = np.where(usable, np.where(hit, ranges + push, cfg.usable_range), 0.0) / res
        # Sensor farther than every beam from each border: no beam leaves the map and
        # clipping would be the identity (the margin covers rounding).
        interior = min(sx, sy, w - sx, h - sy) > float(lc.max()) + 2.0
        cell = lines[1:, nc:] * lc
        cell += sxy
        if not interior:  # (inside the map the cast alone floors: coordinates are > 0)
            np.floor(cell, out=cell)
        cell = cell.astype(np.intp)
        if not interior:
            ok = (cell[0] >= 0) & (cell[0] < w) & (cell[1] >= 0) & (cell[1] < h)
        flat = cell[1]
        flat *= w
        flat += cell[0]
        if interior:
            hits = flat[hit]  # flat cells of the endpoints (may repeat)
            hit_weight = weight[hit]
            # [cells] free up to here: lc itself when no usable beam can be negative
            nonneg = scan.range_min >= 0.0 and cfg.hit_push >= 0.0
            end = lc if nonneg else np.where(lc > 0.0, lc, 0.0)
            t0 = None
        else:
            t0, t1 = self._clip(sx, sy, dx, dy, lc)
            end_inside = hit & (t1 >= lc)  # the endpoint lies inside the map
            hits = flat[end_inside & ok]
            hit_weight = weight[end_inside & ok]
            end = np.where(usable & (t1 > t0), t1, 0.0)
        if 0.0 <= sx < w and 0.0 <= sy < h:
            starts, stops = self._virtual_beams(fan, end)
        else:  # sensor outside the map: plain beams entering the map at t0, no groups
            starts, stops = np.zeros(nl), np.zeros(nl)
            np.maximum(t0, 0.0, out=starts[nc:])
            np.maximum(end, starts[nc:], out=stops[nc:])  # stops never before starts
        # Each touched cell once: endpoints occupied, the others free (bumped cells stay).
        touched = self._touched
        span = self._sample(starts, stops, lines, sxy, clip=not interior)
        if span is None:
            free_idx = np.zeros(0, np.intp)
        else:
            touched[hits] = False
            if cfg.bump_sticky and self._bumped_cells.size:
                touched[self._bumped_cells] = False
            if self._depth_cells.size:  # the scan passes over what the depth layer saw
                touched[self._depth_cells] = False
            first, last = span
            free_idx = np.flatnonzero(touched[first:last])
            touched[first:last] = False
            free_idx += first
        nf = free_idx.size
        cells = np.concatenate([free_idx, hits])
        lo = self.log_odds.ravel()
        value = lo[cells]
        value[:nf] += cfg.l_free
        value[nf:] += np.float32(cfg.l_occ) * self._cell_weights(hits, hit_weight)
        np.maximum(value[:nf], cfg.l_min, out=value[:nf])
        np.minimum(value[nf:], cfg.l_max, out=value[nf:])
        lo[cells] = value  # (a repeated endpoint gets the same value each time)
        self.scan_hit.ravel()[hits] = True
        self.observed.ravel()[cells] = True
        self._data.ravel()[cells] = _grid_values(value)

    def _push_and_weight(
        self, ranges: np.ndarray, inc: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(push [m], weight, signed tan(incidence)) per beam: how far beyond its range each
        endpoint is marked, its share of ``l_occ``, and the surface slope the centre rule
        uses (NaN: none; ``_endpoint_kernel.push_and_weight``)."""
        cfg = self.cfg
        push, weight = np.empty(ranges.size), np.empty(ranges.size)
        tan_signed = np.empty(ranges.size)
        push_and_weight(
            ranges,
            int(cfg.push_slope_span),
            int(cfg.push_slope_span) * abs(inc),
            float(cfg.hit_push),
            self._push_on,
            self._tan_push,
            cfg.grazing_weight < 1.0,
            self._tan_from,
            self._cos_from,
            float(cfg.grazing_weight),
            push,
            weight,
            tan_signed,
        )
        return push, weight, tan_signed

    def _cell_weights(self, hits: np.ndarray, weight: np.ndarray) -> np.ndarray | np.float32:
        """Per endpoint, the largest weight of the returns ending in its cell (float32; a
        scalar 1 when all are 1)."""
        if weight.size == 0 or bool((weight >= 1.0).all()):
            return np.float32(1.0)
        return cell_max_weights(hits, weight, self._hit_weight)

    def _fan(self, nb: int, angle_min: float, inc: float) -> _Fan:
        """The scan-geometry tables for ``nb`` beams (cached: every scan has the same)."""
        key = (nb, angle_min, inc)
        fan = self._fans.get(key)
        if fan is None:
            fan = _Fan.build(nb, angle_min, inc)
            self._fans[key] = fan
        return fan

    def _sample(
        self,
        starts: np.ndarray,
        stops: np.ndarray,
        lines: np.ndarray,
        sxy: np.ndarray,
        clip: bool,
    ) -> tuple[int, int] | None:
        """Mark in ``_touched`` the cells of the samples every half cell from ``starts`` to
        ``stops`` [cells] along each line (directions in ``lines[1:]``) from the sensor
        ``sxy``; the flat index range [first, last) holding them, None without samples."""
        h, w = self.shape
        counts = stops - starts  # >= 0: no line stops before it starts
        counts /= 0.5
        np.ceil(counts, out=counts)
        counts = counts.astype(np.intp)
        total = int(counts.sum())
        if total == 0:
            return None
        if total > self._steps.size:
            self._steps = 0.5 * np.arange(2 * total, dtype=np.float64)
        first = np.cumsum(counts)
        first -= counts  # index of each line's first sample
        # Sample k (counted over all lines) of line j lies 0.5 k + starts[j] - 0.5 first[j]
        # [cells] along it.
        off = lines[0]
        np.multiply(first, 0.5, out=off)
        np.subtract(starts, off, out=off)
        samples = np.repeat(lines, counts, axis=1)
        t = samples[0]
        t += self._steps[:total]
        xy = samples[1:]
        xy *= t
        xy += sxy
        cell = xy.astype(np.intp)  # truncated towards zero (intp: what indexing needs)
        if clip:  # samples lie inside the map by construction; this absorbs rounding
            np.clip(cell, 0, np.array([[w - 1], [h - 1]]), out=cell)
        flat = cell[1]
        flat *= w
        flat += cell[0]
        self._touched[flat] = True
        return int(flat.min()), int(flat.max()) + 1

    def _clip(
        self, sx: float, sy: float, dx: np.ndarray, dy: np.ndarray, lc: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Per beam, the part [t0, t1] [cells] of [0, lc] inside the map (slab method)."""
        h, w = self.shape
        eps = 1e-6
        t0 = np.zeros_like(lc)
        t1 = lc.copy()
        for s, d, hi in ((sx, dx, w), (sy, dy, h)):
            inside = 0.0 <= s < hi
            with np.errstate(divide="ignore", invalid="ignore"):
                ta = (0.0 - s) / d
                tb = (hi - eps - s) / d
            par = d == 0.0
            lo_t = np.where(par, -np.inf if inside else np.inf, np.minimum(ta, tb))
            hi_t = np.where(par, np.inf if inside else -np.inf, np.maximum(ta, tb))
            t0 = np.maximum(t0, lo_t)
            t1 = np.minimum(t1, hi_t)
        return t0, t1

    @staticmethod
    def _virtual_beams(fan: _Fan, end: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(start, stop) [cells] of every line of the grouped beams (the layout of
        ``_Fan``), from the beams' free lengths ``end`` [cells]."""
        nc = fan.coarse
        stops = np.empty(nc + end.size)
        starts = np.empty(nc + end.size)
        # Group minima of the beams' free lengths, level by level (a group's minimum is the
        # minimum of its halves'); the +inf padding leaves partial groups' minima unchanged.
        if fan.padded == end.size:
            cur = end
        else:
            cur = np.full(fan.padded, np.inf)
            cur[: end.size] = end
        for a, b in reversed(fan.levels):
            np.minimum(cur[0::2], cur[1::2], out=stops[a:b])
            cur = stops[a:b]
        # A group stops where its shortest beam ends or its fan gets wider than half a
        # cell, but never before its parent group stopped (where it starts). The coarsest
        # groups start at the sensor (their stops are >= 0 already).
        np.minimum(stops[:nc], fan.reach, out=stops[:nc])
        a, b = fan.levels[0]
        starts[a:b] = 0.0
        for (a, b), parent in zip(fan.levels[1:], fan.parents[:-1], strict=True):
            np.take(stops, parent, out=starts[a:b], mode="clip")  # (unbuffered)
            np.maximum(stops[a:b], starts[a:b], out=stops[a:b])
        np.take(stops, fan.parents[-1], out=starts[nc:], mode="clip")
        np.maximum(end, starts[nc:], out=stops[nc:])
        return starts, stops

    def mark_bump(
        self,
        pose: Pose2D,
        contact_xy_base: tuple[float, float] | None,
        robot_radius: float,
        direction: float = 0.0,
    ) -> None:
        """Mark a bumper hit occupied (``l_bump``).

        ``pose`` is the base pose in the world; ``contact_xy_base`` the contact point [m] in
        the base frame. Without a contact point the hit is placed on the robot's edge
        (``robot_radius`` [m]) at ``direction`` [rad] from the heading (the bumper's sector
        centre, see ``BUMPER_DIRECTIONS``). The point is pushed half a cell outwards so it
        lands in the obstacle, and ``bump_halfwidth`` either side along the edge is marked
        too (what was hit is a surface, not a point).
        """
        if contact_xy_base is None:
            point = (robot_radius * math.cos(direction), robot_radius * math.sin(direction))
        else:
            point = (float(contact_xy_base[0]), float(contact_xy_base[1]))
        pts = bump_patch(pose, point, self.cfg.bump_halfwidth, 0.0, self.resolution)
        if len(pts) == 0:
            return
        xs, ys = pts[:, 0], pts[:, 1]
        r, c = self.world_to_cell(xs, ys)
        ok = self.in_bounds(r, c)
        if not ok.any():
            return
        idx = np.unique(r[ok] * self.width + c[ok])
        lo = self.log_odds.ravel()
        lo[idx] = np.minimum(lo[idx] + self.cfg.l_bump, self.cfg.l_max)
        self.observed.ravel()[idx] = True
        self.bumped.ravel()[idx] = True
        self._bumped_cells = np.flatnonzero(self.bumped)
        self._refresh(idx)

    def update_depth(
        self,
        image: DepthImage,
        position: np.ndarray,
        rotation: np.ndarray,
        layer: DepthLayerConfig,
        scan: LaserScan | None = None,
    ) -> tuple[int, int]:
        """Integrate one depth image seen from the camera's world ``position`` [m] and
        ``rotation`` (columns forward, left, up): clear the depth marks its rays pass
        through, mark the cells of its obstacle points, then (``layer.free_floor``) free
        the floor its rays reached (:meth:`_free_floor`). Returns (cells marked, marks
        cleared).

        With ``scan`` (taken from the same pose), points the scan explains (a return in
        their direction at most ``layer.scan_margin`` beyond them: the foot of a wall) are
        left to it, so the layer marks what the scan passes over.

        A cell's column is tested at its centre, at the floor margin and at the height of
        the lowest point that marked it (``_centre_seen_through``). A mark is cleared when
        the test sees through it; a cell with obstacle points is marked only when the test
        does not (a wall face that crosses a cell in front of the cell's centre leaves the
        cell free, as the scan's centre rule does). A point is taken ``hit_push`` (half a
        cell) further along its ray on the floor plane: a face square to the ray then marks
        exactly the cells whose centres lie behind it.
        """
        cleared = self._clear_depth(image, position, rotation, layer)
        pts = project_depth(
            image, position, rotation, layer.floor_margin, layer.max_height, layer.max_range
        )
        yaw = math.atan2(float(rotation[1][0]), float(rotation[0][0]))
        hit = pts.points[pts.obstacle]
        if scan is not None and hit.shape[0]:
            hit = hit[~scan_explains(hit, pts.origin, yaw, scan, layer.scan_margin)]
        marked = self._mark_depth(hit, pts.origin, image, position, rotation, layer)
        if layer.free_floor:
            floor = pts.points[pts.floor]
            self._free_floor(floor, pts.origin, layer, yaw, scan)
        return int(marked.size), cleared

    def _mark_depth(
        self,
        hit: np.ndarray,
        origin: np.ndarray,
        image: DepthImage,
        position: np.ndarray,
        rotation: np.ndarray,
        layer: DepthLayerConfig,
    ) -> np.ndarray:
        """Mark the cells of the obstacle points ``hit`` (N, 3) [m] that the image does not
        see through (see :meth:`update_depth`); the flat cells marked."""
        none = np.zeros(0, np.intp)
        if hit.shape[0] == 0:
            return none
        d = hit[:, :2] - origin[:2]
        d *= (self.cfg.hit_push / np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-9))[:, None]
        d += hit[:, :2]
        r, c = self.world_to_cell(d[:, 0], d[:, 1])
        ok = self.in_bounds(r, c)
        flat = r[ok] * self.width + c[ok]
        if flat.size == 0:
            return none
        idx, where = np.unique(flat, return_inverse=True)
        lowest = np.full(idx.size, np.inf, np.float32)
        np.minimum.at(lowest, where, hit[ok, 2].astype(np.float32))
        keep = ~self._centre_seen_through(idx, lowest, image, position, rotation, layer)
        idx, lowest = idx[keep], lowest[keep]
        if idx.size == 0:
            return none
        lo = self.log_odds.ravel()
        lo[idx] = np.maximum(lo[idx], np.float32(min(layer.l_mark, self.cfg.l_max)))
        heights = self.depth_height.ravel()
        heights[idx] = np.minimum(heights[idx], lowest)
        self.observed.ravel()[idx] = True
        self.depth.ravel()[idx] = True
        self._depth_cells = np.union1d(self._depth_cells, idx)  # (sorted, as flatnonzero)
        self._refresh(idx)
        return idx

    def _free_floor(
        self,
        floor: np.ndarray,
        origin: np.ndarray,
        layer: DepthLayerConfig,
        yaw: float,
        scan: LaserScan | None,
    ) -> None:
        """Free the floor the image's rays reached (``floor``: (N, 3) world points [m] seen
        from the camera at ``origin``), one ``l_free`` per cell, as a scan beam crossing a
        cell does. A ray that met the floor passed over every cell of its ground track,
        and over the track's last stretch it ran below the floor margin, so anything
        standing there would have stopped it: the cells of that stretch (up to half a cell
        before the floor point) are free. Left out: cells where the scan (if given) has a
        return nearer than the cell (something at the scan's height stands in front of or
        over it), cells a bump or a depth mark holds (this image's marks included: they
        are made first), and cells that lean occupied. Depth beyond the sensor's range is NaN, so
        down a long corridor the centre line is freed only this way."""
        if floor.shape[0] == 0:
            return
        drop = origin[2] - floor[:, 2]  # [m] the ray's fall from the camera to the floor
        below = np.clip((origin[2] - layer.floor_margin) / np.maximum(drop, 1e-9), 0.0, 1.0)
        ground = floor[:, :2] - origin[:2]
        reach = np.hypot(ground[:, 0], ground[:, 1])  # [m] along the floor
        far = reach - self.cfg.hit_push
        if scan is not None:  # (the track is radial: the floor point's bearing throughout)
            np.minimum(far, scan_return(floor, origin, yaw, scan), out=far)
        unit = ground / np.maximum(reach, 1e-9)[:, None]
        h, w = self.shape
        idx = track_cells(
            float(origin[0]), float(origin[1]), unit, below * reach, far,
            self.origin[0], self.origin[1], self.resolution, h, w, self._touched,
        )  # fmt: skip
        lo = self.log_odds.ravel()
        idx = idx[(lo[idx] <= 0.0) & ~self.depth.ravel()[idx] & ~self.bumped.ravel()[idx]]
        if idx.size == 0:
            return
        lo[idx] = np.maximum(lo[idx] + np.float32(self.cfg.l_free), np.float32(self.cfg.l_min))
        self.observed.ravel()[idx] = True
        self._refresh(idx)

    def _centre_seen_through(
        self,
        cells: np.ndarray,
        heights: np.ndarray,
        image: DepthImage,
        position: np.ndarray,
        rotation: np.ndarray,
        layer: DepthLayerConfig,
    ) -> np.ndarray:
        """Per flat cell, whether ``image`` saw through its column: the test points at its
        centre, at the floor margin and at ``heights`` [m] (the lowest point seen there),
        were each passed by their pixel's ray or out of view, and one was in view."""
        x, y = self.cell_to_world(cells // self.width, cells % self.width)
        low = np.full(cells.size, float(layer.floor_margin))
        top = np.maximum(np.asarray(heights, np.float64), low)
        test = np.concatenate([np.column_stack([x, y, low]), np.column_stack([x, y, top])])
        visible, through = seen_through(image, position, rotation, test)
        n = cells.size
        seen = visible[:n] | visible[n:]
        blocked = (visible[:n] & ~through[:n]) | (visible[n:] & ~through[n:])
        return seen & ~blocked

    def _clear_depth(
        self,
        image: DepthImage,
        position: np.ndarray,
        rotation: np.ndarray,
        layer: DepthLayerConfig,
    ) -> int:
        """Clear the depth marks within ``max_range`` that ``image`` sees through; how many.
        A cleared cell goes back to unknown (log-odds at most 0) for the scans to decide."""
        cells = self._depth_cells
        if cells.size == 0:
            return 0
        x, y = self.cell_to_world(cells // self.width, cells % self.width)
        near = np.hypot(x - position[0], y - position[1]) <= layer.max_range
        cells = cells[near]
        if cells.size == 0:
            return 0
        heights = self.depth_height.ravel()[cells]
        gone = cells[self._centre_seen_through(cells, heights, image, position, rotation, layer)]
        if gone.size == 0:
            return 0
        lo = self.log_odds.ravel()
        lo[gone] = np.minimum(lo[gone], np.float32(0.0))
        self.depth.ravel()[gone] = False
        self.depth_height.ravel()[gone] = np.inf
        self._depth_cells = np.setdiff1d(self._depth_cells, gone, assume_unique=True)
        self._refresh(gone)
        return int(gone.size)

    def remap(self, source: np.ndarray) -> None:
        """Redraw the map from itself: cell ``i`` takes what flat cell ``source[i]`` held
        (``-1``: unknown), a loop closure moving the map with its corrected keyframes."""
        src = np.asarray(source, np.intp).ravel()
        ok = src >= 0
        take = np.where(ok, src, 0)
        for name in ("log_odds", "observed", "bumped", "depth", "depth_height", "scan_hit"):
            old = getattr(self, name).ravel()
            blank = np.inf if name == "depth_height" else 0
            new = np.where(ok, old[take], blank).astype(old.dtype)
            getattr(self, name).ravel()[:] = new
        self._depth_cells = np.flatnonzero(self.depth)
        self._bumped_cells = np.flatnonzero(self.bumped)
        self._data[:] = np.where(self.observed, _grid_values(self.log_odds), -1)

    def _refresh(self, idx: np.ndarray) -> None:
        """Recompute the OccupancyGrid values of the (observed) flat cells ``idx``."""
        if idx.size:
            self._data.ravel()[idx] = _grid_values(self.log_odds.ravel()[idx])

    # ----------------------------------------------------------------- queries
    def probabilities(self) -> np.ndarray:
        """Occupancy probability per cell (0.5 where unobserved), float32."""
        return _probabilities(self.log_odds)

    def occupied_mask(self) -> np.ndarray:
        """True where p > occupied_threshold."""
        return self.log_odds > self._l_occ_thr

    def marked_by(self, idx: np.ndarray) -> str | None:
        """What marks the flat cells ``idx`` occupied: ``"depth"`` when one of the occupied
        ones is depth-marked, else ``"bumper"`` when one is bumped, else ``"scan"``; None
        when none is occupied."""
        occupied = idx[self.log_odds.ravel()[idx] > self._l_occ_thr]
        if occupied.size == 0:
            return None
        if self.depth.ravel()[occupied].any():
            return "depth"
        return "bumper" if self.bumped.ravel()[occupied].any() else "scan"

    def free_mask(self) -> np.ndarray:
        """True where p < free_threshold."""
        return self.log_odds < self._l_free_thr

    def unknown_mask(self) -> np.ndarray:
        """True where a cell is neither free nor occupied (never observed or undecided)."""
        return ~(self.occupied_mask() | self.free_mask())

    def to_msg(self, stamp: float, frame_id: str = "map") -> OccupancyGrid:
        """The map as a ROS OccupancyGrid: -1 never observed, else round(p * 100).

        The values are maintained cell by cell as scans and bumps arrive; the message gets
        its own copy (later updates never change a message already handed out).
        """
        data = self._data.copy()
        info = MapMetaData(
            resolution=self.resolution,
            width=self.width,
            height=self.height,
            origin=Pose2D(self.origin[0], self.origin[1], 0.0),
        )
        return OccupancyGrid(Header(stamp=float(stamp), frame_id=frame_id), info, data)


def _probabilities(log_odds: np.ndarray) -> np.ndarray:
    """Occupancy probabilities (float32) of float32 log-odds, elementwise."""
    return (1.0 / (1.0 + np.exp(-log_odds))).astype(np.float32)


def _grid_values(log_odds: np.ndarray) -> np.ndarray:
    """OccupancyGrid values round(p * 100) (int8) of float32 log-odds, elementwise: the
    float32 operations of ``_probabilities`` done in place, then scaled and rounded."""
    p = np.negative(log_odds)
    np.exp(p, out=p)
    p += 1.0
    np.divide(1.0, p, out=p)
    p *= 100.0
    np.rint(p, out=p)
    return p.astype(np.int8)


def map_value(probability: float) -> int:
    """The least OccupancyGrid value (0..100) at or above which a cell's probability is at
    or above ``probability`` (0..1): map values are integers, so ``value >= 100 p`` holds
    exactly when ``value >= ceil(100 p)``."""
    return int(math.ceil(100.0 * probability - 1e-9))


def grid_masks(
    grid: OccupancyGrid, occupied_threshold: float = 65.0, free_threshold: float = 19.6
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(free, occupied, unknown) bool masks of an OccupancyGrid message.

    Occupied where value >= occupied_threshold, free where 0 <= value < free_threshold
    (the map_saver / map_server rules with thresholds 0.65 / 0.196), unknown otherwise
    (-1 and undecided values).
    """
    data = np.asarray(grid.data)
    occupied = data >= occupied_threshold
    free = (data >= 0) & (data < free_threshold)
    unknown = ~(occupied | free)
    return free, occupied, unknown
