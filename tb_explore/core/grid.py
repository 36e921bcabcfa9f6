"""Log-odds occupancy grid in the world frame, fed by laser scans and bumper hits.

Layout: ``log_odds[row, col]`` with ``row = iy`` (row 0 = lowest y) and ``col = ix``;
cell ``[0, 0]``'s lower-left corner is at ``origin`` (x0, y0) [m]; cell (r, c) covers
``x0 + c*res .. x0 + (c+1)*res`` and ``y0 + r*res .. y0 + (r+1)*res``.

Beam rules (gmapping as the course ran it):
- NaN beams add nothing (no free space, no endpoint).
- Beams shorter than ``range_min`` are ignored.
- Finite beams up to ``usable_range`` clear the cells they cross and mark their endpoint
  cell occupied; the endpoint cell is never cleared by the same scan. The endpoint is
  taken ``hit_push`` (half a cell) beyond the measured range, inside the obstacle.
- Finite beams longer than ``usable_range`` and ``+inf`` beams (depthimage_to_laserscan's
  "no return within range") are cut at ``usable_range``: free space up to there, no
  endpoint.
Each cell receives at most one update per scan (free or occupied).

Bumper hits (``mark_bump``) add ``l_bump``; with ``bump_sticky`` such cells are never
cleared again by beams, because the obstacles only the bumpers find (the low brick wall)
lie under the scan plane and every later scan would otherwise erase them.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from tb_explore.config import MapperConfig
from tb_explore.core.geometry import to_world_array
from tb_explore.msgs import Header, LaserScan, MapMetaData, OccupancyGrid, Pose2D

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


def _logit(p: float) -> float:
    return math.log(p / (1.0 - p))


class OccupancyMapper:
    """A square log-odds occupancy grid of ``cfg.size`` metres centred on ``center``."""

    def __init__(self, cfg: MapperConfig, center: tuple[float, float] = (0.0, 0.0)) -> None:
        self.cfg = cfg
        self.resolution = float(cfg.resolution)  # [m/cell]
        n = int(round(cfg.size / cfg.resolution))
        self.shape = (n, n)  # (H, W) [cells]
        half = n * self.resolution / 2.0
        # The lower-left corner [m] snapped to whole cells of the world frame, so map cells
        # line up with world-aligned grids (ground truth, other runs' maps) whatever the
        # start pose: an unsnapped map is offset by a fraction of a cell, which moves every
        # wall face by one cell on one side of the arena.
        self.origin = (
            math.floor((float(center[0]) - half) / self.resolution) * self.resolution,
            math.floor((float(center[1]) - half) / self.resolution) * self.resolution,
        )
        self.log_odds = np.zeros(self.shape, np.float32)
        self.observed = np.zeros(self.shape, bool)  # touched by any beam or bump
        self.bumped = np.zeros(self.shape, bool)  # marked by a bumper hit
        self._l_occ_thr = _logit(cfg.occupied_threshold)
        self._l_free_thr = _logit(cfg.free_threshold)
        self._touched = np.zeros(n * n + 1, bool)  # scratch, last slot = "dropped"
        self._hit = np.zeros(n * n + 1, bool)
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
        """
        cfg = self.cfg
        ranges = np.asarray(scan.ranges, dtype=np.float64)
        nb = ranges.size
        if nb == 0:
            return
        res = self.resolution
        h, w = self.shape
        angles = scan.angle_min + scan.angle_increment * np.arange(nb)
        with np.errstate(invalid="ignore"):
            usable = ~np.isnan(ranges) & (ranges >= scan.range_min)
            hit = usable & np.isfinite(ranges) & (ranges <= cfg.usable_range)
        if not usable.any():
            return
        theta = sensor_pose.theta + angles  # [rad] world beam directions
        dx, dy = np.cos(theta), np.sin(theta)
        # Cell units from here on: sensor at (sx, sy), lengths in cells.
        sx = (sensor_pose.x - self.origin[0]) / res
        sy = (sensor_pose.y - self.origin[1]) / res
        # A return lies on the obstacle's surface; pushed ``hit_push`` deeper along the beam
        # it lands in the cell whose centre is inside the obstacle, not in the free cell
        # in front of it (which would thicken every wall by half a cell on average).
        lc = np.where(usable, np.where(hit, ranges + cfg.hit_push, cfg.usable_range), 0.0) / res
        t0, t1 = self._clip(sx, sy, dx, dy, lc)
        dump = h * w  # flat index of the scratch slot that swallows dropped samples
        touched, hit_mask = self._touched, self._hit
        touched[:] = False
        hit_mask[:] = False
        end_inside = hit & (t1 >= lc)  # the endpoint lies inside the map
        if end_inside.any():
            ex = np.floor(sx + dx[end_inside] * lc[end_inside]).astype(np.int64)
            ey = np.floor(sy + dy[end_inside] * lc[end_inside]).astype(np.int64)
            ok = (ex >= 0) & (ex < w) & (ey >= 0) & (ey < h)
            hit_mask[np.where(ok, ey * w + ex, dump)] = True
        end = np.where(usable & (t1 > t0), t1, 0.0)  # [cells] free up to here
        if 0.0 <= sx < w and 0.0 <= sy < h:
            va, vb, vth = self._virtual_beams(end, theta, abs(scan.angle_increment))
        else:  # sensor outside the map: plain beams entering the map at t0
            va, vb, vth = np.maximum(t0, 0.0), end, theta
        counts = np.ceil(np.maximum(vb - va, 0.0) / 0.5).astype(np.int64)
        total = int(counts.sum())
        if total > 0:
            which = np.repeat(np.arange(counts.size), counts)
            first = np.cumsum(counts) - counts  # index of each line's first sample
            t = 0.5 * np.arange(total, dtype=np.float64) + (va - 0.5 * first)[which]
            # Samples lie inside the map by construction (beams were clipped to it);
            # the clip only absorbs rounding at the border.
            ix = (sx + t * np.cos(vth)[which]).astype(np.int32)
            iy = (sy + t * np.sin(vth)[which]).astype(np.int32)
            np.clip(ix, 0, w - 1, out=ix)
            np.clip(iy, 0, h - 1, out=iy)
            iy *= w
            iy += ix
            touched[iy] = True
        touched[dump] = False
        hit_mask[dump] = False
        free = touched[:dump] & ~hit_mask[:dump]
        if cfg.bump_sticky:
            free &= ~self.bumped.ravel()
        lo = self.log_odds.ravel()
        free_idx = np.flatnonzero(free)
        hit_idx = np.flatnonzero(hit_mask[:dump])
        lo[free_idx] = np.maximum(lo[free_idx] + cfg.l_free, cfg.l_min)
        lo[hit_idx] = np.minimum(lo[hit_idx] + cfg.l_occ, cfg.l_max)
        obs = self.observed.ravel()
        obs[free_idx] = True
        obs[hit_idx] = True
        self._refresh(free_idx)
        self._refresh(hit_idx)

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
    def _virtual_beams(
        end: np.ndarray, theta: np.ndarray, inc: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Sample lines (start, stop [cells], direction [rad]) for the grouped beams."""
        nb = end.size
        starts_a, stops_a, th_a = [], [], []
        parent_stop: np.ndarray | None = None  # per beam: where the coarser level stopped
        for s in (16, 8, 4, 2, 1):
            g0 = np.arange(0, nb, s)
            g1 = np.minimum(g0 + s, nb) - 1
            gmin = np.minimum.reduceat(end, g0)
            width = (g1 - g0 + 1) * inc  # [rad] angular width of the group
            reach = 0.5 / width if s > 1 else np.inf  # [cells] group fan < half a cell
            stop = np.minimum(gmin, reach) if s > 1 else end
            start = np.zeros(g0.size) if parent_stop is None else parent_stop[g0]
            stop = np.maximum(stop, start)
            starts_a.append(start)
            stops_a.append(stop)
            th_a.append(0.5 * (theta[g0] + theta[g1]))
            parent_stop = np.repeat(stop, g1 - g0 + 1)
        return np.concatenate(starts_a), np.concatenate(stops_a), np.concatenate(th_a)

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
        self._refresh(idx)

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
    """OccupancyGrid values round(p * 100) (int8) of float32 log-odds, elementwise."""
    return np.rint(_probabilities(log_odds) * 100.0).astype(np.int8)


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
