"""Log-odds occupancy grid: beam rules, bumps, masks and the OccupancyGrid message."""

import dataclasses
import math

import numpy as np
import pytest

from tb_explore.config import MapperConfig
from tb_explore.core.grid import (
    BUMPER_DIRECTIONS,
    OccupancyMapper,
    bump_patch,
    grid_masks,
)
from tb_explore.msgs import Header, LaserScan, Pose2D

N_BEAMS = 640
INC = 0.00163668  # [rad]
A_MIN = -0.521567  # [rad]


def make_scan(ranges: np.ndarray | float, n: int = N_BEAMS) -> LaserScan:
    """A Kinect-like scan with the given ranges [m]."""
    r = np.broadcast_to(np.asarray(ranges, np.float32), (n,)).copy()
    return LaserScan(Header(), A_MIN, A_MIN + INC * (n - 1), INC, 0.0, 0.1, 0.45, 10.0, r)


def cell_of(m: OccupancyMapper, x: float, y: float) -> tuple[int, int]:
    r, c = m.world_to_cell(x, y)
    return int(r), int(c)


@pytest.fixture
def mapper() -> OccupancyMapper:
    return OccupancyMapper(MapperConfig())


def test_layout_and_cell_round_trip(mapper: OccupancyMapper) -> None:
    """A 16 m map at 5 cm is 320x320 with its lower-left corner at (-8, -8)."""
    assert mapper.shape == (320, 320)
    assert mapper.origin == pytest.approx((-8.0, -8.0))
    assert cell_of(mapper, -8.0 + 1e-9, -8.0 + 1e-9) == (0, 0)
    assert cell_of(mapper, 0.01, 1.02) == (180, 160)  # row = y index
    x, y = mapper.cell_to_world(180, 160)
    assert (float(x), float(y)) == pytest.approx((0.025, 1.025))
    off = OccupancyMapper(MapperConfig(size=4.0), center=(1.0, 2.0))
    assert off.origin == pytest.approx((-1.0, 0.0))


def test_wall_ahead_free_then_occupied(mapper: OccupancyMapper) -> None:
    """Beams hitting a wall 2 m ahead clear the way and mark the wall cells."""
    scan = make_scan(2.01)
    for _ in range(4):
        mapper.update(scan, Pose2D(0.0, 0.0, 0.0))
    free, occ = mapper.free_mask(), mapper.occupied_mask()
    for x in (0.1, 0.5, 1.0, 1.5, 1.9):
        assert free[cell_of(mapper, x, 0.0)], x
    assert occ[cell_of(mapper, 2.0 + 1e-6, 0.0)]
    assert mapper.unknown_mask()[cell_of(mapper, 2.3, 0.0)]
    assert not mapper.observed[cell_of(mapper, 2.3, 0.0)]
    # outside the 60 deg cone nothing is seen
    assert not mapper.observed[cell_of(mapper, 0.5, 1.0)]


def test_one_scan_updates_each_cell_once(mapper: OccupancyMapper) -> None:
    """Many beams through one cell still add l_free once; an endpoint l_occ once."""
    cfg = mapper.cfg
    mapper.update(make_scan(2.01), Pose2D(0.0, 0.0, 0.0))
    assert mapper.log_odds[cell_of(mapper, 0.6, 0.0)] == pytest.approx(cfg.l_free)
    assert mapper.log_odds[cell_of(mapper, 2.0 + 1e-6, 0.0)] == pytest.approx(cfg.l_occ)


def test_endpoint_not_erased_by_same_scan(mapper: OccupancyMapper) -> None:
    """A short beam's endpoint stays occupied although longer neighbours pass it."""
    r = np.full(N_BEAMS, 3.0)
    r[320] = 1.5
    mapper.update(make_scan(r), Pose2D(0.0, 0.0, 0.0))
    ang = A_MIN + INC * 320
    d = 1.5 + mapper.cfg.hit_push
    cell = cell_of(mapper, d * math.cos(ang), d * math.sin(ang))
    assert mapper.log_odds[cell] == pytest.approx(mapper.cfg.l_occ)


@pytest.mark.parametrize(
    ("surface", "occupied_x", "free_x"),
    [(1.99, 2.025, 1.975), (2.03, 2.075, 2.025), (2.01, 2.025, 1.975)],
)
def test_endpoint_lands_in_the_cell_whose_center_is_behind_the_surface(
    surface: float, occupied_x: float, free_x: float
) -> None:
    """hit_push (half a cell) marks the first cell whose centre lies behind the surface and
    leaves the cell in front of it (centre outside the obstacle) free: walls are not thickened."""
    m = OccupancyMapper(MapperConfig())
    for _ in range(4):
        m.update(make_scan(surface, n=1), Pose2D(0.0, 0.0, -A_MIN))  # beam along +x
    assert m.occupied_mask()[cell_of(m, occupied_x, 0.0)]
    assert m.free_mask()[cell_of(m, free_x, 0.0)]


@pytest.mark.parametrize("value", [math.inf, 7.5])
def test_long_and_inf_beams_cut_without_endpoint(mapper: OccupancyMapper, value: float) -> None:
    """+inf and beyond-usable beams clear up to 6 m and mark nothing occupied."""
    for _ in range(4):
        mapper.update(make_scan(value), Pose2D(0.0, 0.0, 0.0))
    assert mapper.free_mask()[cell_of(mapper, 5.9, 0.0)]
    assert not mapper.observed[cell_of(mapper, 6.1, 0.0)]
    assert not mapper.occupied_mask().any()


def test_nan_and_too_short_beams_add_nothing(mapper: OccupancyMapper) -> None:
    """NaN beams and beams below range_min leave the map untouched."""
    mapper.update(make_scan(np.nan), Pose2D(0.0, 0.0, 0.0))
    mapper.update(make_scan(0.3), Pose2D(0.0, 0.0, 0.0))
    assert not mapper.observed.any()
    assert not mapper.log_odds.any()


def test_nan_gap_stays_unknown(mapper: OccupancyMapper) -> None:
    """A block of NaN beams (something too close) leaves its sector unknown."""
    r = np.full(N_BEAMS, 3.0)
    r[200:440] = np.nan
    mapper.update(make_scan(r), Pose2D(0.0, 0.0, 0.0))
    assert not mapper.observed[cell_of(mapper, 2.0, 0.0)]  # straight ahead, in the gap
    ang = A_MIN + INC * 100
    assert mapper.observed[cell_of(mapper, 2.0 * math.cos(ang), 2.0 * math.sin(ang))]


def test_clamped(mapper: OccupancyMapper) -> None:
    """Log-odds stay within [l_min, l_max]."""
    for _ in range(30):
        mapper.update(make_scan(2.01), Pose2D(0.0, 0.0, 0.0))
    assert mapper.log_odds.min() == pytest.approx(mapper.cfg.l_min)
    assert mapper.log_odds.max() == pytest.approx(mapper.cfg.l_max)


def test_rotated_sensor_pose(mapper: OccupancyMapper) -> None:
    """A sensor facing +y at (1, -1) sees a wall at y = 0.5."""
    for _ in range(4):
        mapper.update(make_scan(1.51), Pose2D(1.0, -1.0, math.pi / 2))
    assert mapper.occupied_mask()[cell_of(mapper, 1.0, 0.5 + 1e-6)]
    assert mapper.free_mask()[cell_of(mapper, 1.0, 0.0)]


def dense_reference(m: OccupancyMapper, scan: LaserScan, pose: Pose2D) -> np.ndarray:
    """Cells crossed by every beam, sampled every 1/20 cell (brute force)."""
    r = np.asarray(scan.ranges, float)
    ok = ~np.isnan(r) & (r >= scan.range_min)
    length = np.where(np.isfinite(r) & (r <= m.cfg.usable_range), r, m.cfg.usable_range)[ok]
    th = pose.theta + scan.angles[ok]
    t = np.arange(0.0, 1.0, 0.0025)[:, None] * length[None, :]
    xs = pose.x + t * np.cos(th)
    ys = pose.y + t * np.sin(th)
    rr, cc = m.world_to_cell(xs, ys)
    inside = m.in_bounds(rr, cc)
    mask = np.zeros(m.shape, bool)
    mask[rr[inside], cc[inside]] = True
    return mask


def test_grouped_sampling_matches_dense_reference() -> None:
    """The fast grouped sampling finds (almost) exactly the cells every beam crosses."""
    rng = np.random.default_rng(3)
    r = rng.uniform(0.5, 7.0, N_BEAMS)
    r[rng.random(N_BEAMS) < 0.05] = np.nan
    r[rng.random(N_BEAMS) < 0.05] = np.inf
    scan = make_scan(r)
    pose = Pose2D(0.3, -0.2, 0.7)
    m = OccupancyMapper(MapperConfig())
    m.update(scan, pose)
    fast = m.observed & (m.log_odds < 0)
    ref = dense_reference(m, scan, pose) & ~(m.log_odds > 0)
    missed = ref & ~fast
    extra = fast & ~ref
    # half-cell sampling (per beam or grouped) misses some corner clips, ~1.5 %
    assert missed.sum() <= 0.025 * ref.sum()
    assert extra.sum() <= 0.015 * ref.sum()
    near = ref.copy()  # every extra cell touches a truly crossed cell
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            near |= np.roll(np.roll(ref, dr, 0), dc, 1)
    assert not (extra & ~near).any()


def test_points_outside_map_dropped() -> None:
    """A small map: beams leave it without errors, the border cells are seen."""
    m = OccupancyMapper(MapperConfig(size=2.0))
    m.update(make_scan(np.inf), Pose2D(0.0, 0.0, 0.0))
    assert m.observed[cell_of(m, 0.99, 0.0)]
    assert not m.occupied_mask().any()
    m.update(make_scan(3.0), Pose2D(5.0, 5.0, 0.0))  # sensor far outside: nothing


def test_bump_with_contact_point_and_sticky(mapper: OccupancyMapper) -> None:
    """A bump marks its contact occupied and later beams do not clear it."""
    pose = Pose2D(1.0, 1.0, math.pi / 2)
    mapper.mark_bump(pose, (0.178, 0.0), 0.178)
    cell = cell_of(mapper, 1.0, 1.0 + 0.178 + 0.025)
    assert mapper.occupied_mask()[cell]
    assert mapper.bumped[cell]
    for _ in range(20):  # the scan passes over the low obstacle
        mapper.update(make_scan(3.0), Pose2D(1.0, 0.5, math.pi / 2))
    assert mapper.occupied_mask()[cell]


def test_bump_without_contact_uses_direction(mapper: OccupancyMapper) -> None:
    """Without a contact point the LEFT bumper's hit lands on the left-front edge."""
    mapper.mark_bump(Pose2D(0.0, 0.0, 0.0), None, 0.178, BUMPER_DIRECTIONS[0])
    a = BUMPER_DIRECTIONS[0]
    cell = cell_of(mapper, 0.2 * math.cos(a), 0.2 * math.sin(a))
    assert mapper.occupied_mask()[cell]
    assert mapper.occupied_mask().sum() >= 2  # a short stretch of edge


def test_to_msg_and_grid_masks(mapper: OccupancyMapper) -> None:
    """The message keeps -1 for never-seen cells and 0..100 elsewhere, masks agree."""
    for _ in range(5):
        mapper.update(make_scan(2.01), Pose2D(0.0, 0.0, 0.0))
    msg = mapper.to_msg(3.5)
    assert msg.header.stamp == 3.5
    assert msg.data.dtype == np.int8 and msg.data.shape == (320, 320)
    assert msg.info.origin.x == pytest.approx(-8.0)
    assert (msg.data[~mapper.observed] == -1).all()
    known = msg.data[mapper.observed]
    assert known.min() >= 0 and known.max() <= 100
    free, occ, unknown = grid_masks(msg)
    assert (free == mapper.free_mask()).all()
    assert (occ == mapper.occupied_mask()).all()
    assert (unknown == ~(free | occ)).all()


def test_map_cells_are_world_aligned_whatever_the_start():
    """The origin is a whole number of cells, so maps line up with the ground-truth grid."""
    from tb_explore.config import MapperConfig
    from tb_explore.core.grid import OccupancyMapper

    mapper = OccupancyMapper(MapperConfig(), center=(0.637452, -1.92654))
    for v in mapper.origin:
        assert abs(v / 0.05 - round(v / 0.05)) < 1e-9
    assert abs(mapper.origin[0] + 8.0 - 0.637452) < 0.05


def test_incremental_msg_equals_full_recompute() -> None:
    """The message kept up to date cell by cell equals round(p * 100) of the whole grid,
    -1 where never observed, after every scan and bump; old messages never change."""
    rng = np.random.default_rng(3)
    m = OccupancyMapper(MapperConfig(size=8.0))
    first = None
    for k in range(60):
        ranges = rng.uniform(0.3, 7.0, N_BEAMS)
        ranges[rng.random(N_BEAMS) < 0.1] = np.nan
        ranges[rng.random(N_BEAMS) < 0.05] = np.inf
        pose = Pose2D(rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-math.pi, math.pi))
        m.update(make_scan(ranges), pose)
        if k % 7 == 0:
            m.mark_bump(pose, None, 0.178, BUMPER_DIRECTIONS[k % 3])
        msg = m.to_msg(float(k))
        ref = np.rint(m.probabilities() * 100.0).astype(np.int8)
        ref[~m.observed] = -1
        assert np.array_equal(msg.data, ref)
        if first is None:
            first, first_copy = msg, msg.data.copy()
    assert np.array_equal(first.data, first_copy)


# The endpoint rules written with whole-array numpy steps (see core/_endpoint_kernel.py).


def surface_incidence(
    ranges: np.ndarray, angle_increment: float, span: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(tan_phi, smooth, tan_signed) of each return: tan(incidence) on the surface it hit,
    from the range slope (inf: unknown), whether the surface runs on smoothly on both sides,
    and tan(incidence) with the sign of the range slope per beam index.

    On a plane the range slope is dr/dalpha = r tan(phi) (phi = 0: head-on). The slope is the
    central difference over ``span`` beams each side where both sides agree (same sign,
    within a factor 2: ``smooth``), else the flatter one-sided difference (the other side may
    step onto another surface); a beam with no finite neighbour gets inf.
    """
    r = np.asarray(ranges, dtype=np.float64)
    k = int(span)
    tan_phi = np.full(r.shape, np.inf)
    if k < 1 or r.size <= k:
        return tan_phi, np.zeros(r.shape, dtype=bool), np.full(r.shape, np.nan)
    with np.errstate(invalid="ignore"):
        step = r[k:] - r[:-k]  # [m] r[i+k] - r[i] for i < n-k
    step[~np.isfinite(step)] = np.inf
    back = np.full(r.shape, np.inf)
    back[k:] = step
    ahead = np.full(r.shape, np.inf)
    ahead[:-k] = step
    slope = np.minimum(np.abs(back), np.abs(ahead))  # [m per k beams]
    signed = np.where(np.abs(back) <= np.abs(ahead), back, ahead)
    # One smooth surface on both sides (same sign, within a factor 2): the central
    # difference, exact to second order; otherwise the flatter side.
    with np.errstate(invalid="ignore"):
        smooth = (back * ahead > 0) & (np.maximum(np.abs(back), np.abs(ahead)) <= 2 * slope)
    slope[smooth] = np.abs(back[smooth] + ahead[smooth]) / 2
    signed[smooth] = (back[smooth] + ahead[smooth]) / 2
    with np.errstate(invalid="ignore", divide="ignore"):
        tan_phi[:] = slope / (k * abs(angle_increment) * r)
        tan_signed = signed / (k * abs(angle_increment) * r)
    tan_phi[np.isnan(tan_phi)] = np.inf
    return tan_phi, smooth, tan_signed


def center_rule_push(
    ranges: np.ndarray,
    incidence: tuple[np.ndarray, np.ndarray, np.ndarray],
    tan_push: float,
    beams: tuple[np.ndarray, np.ndarray, float],
    sensor: tuple[float, float, float],
    max_walk: float,
    push: np.ndarray,
) -> np.ndarray:
    """[m] The centre rule's push: the middle of the beam's chord through the first cell,
    beyond the surface point and entered within ``max_walk`` [cells] of it, whose centre lies
    behind the surface (normal from the signed slope); ``push`` where the normal is unknown
    (no finite slope, or an edge steeper than ``tan_push``) or no such cell is found.

    Written as slab intersections of the beam with every cell around the walk, sorted by
    entry (the mapper's kernel walks cell to cell). ``beams``: (dx, dy, +1 or -1: the beam
    angle grows with the index); ``sensor``: (x, y) [cells] from the map origin, resolution.
    """
    tan_phi, smooth, tan_signed = incidence
    dx, dy, sign = beams
    sx, sy, res = sensor
    out = push.copy()
    eligible = np.isfinite(tan_phi) & (smooth | (tan_phi <= tan_push))
    for i in np.flatnonzero(eligible):
        u = np.array([dx[i], dy[i]])
        ts = sign * tan_signed[i]
        normal = np.array([u[0] + ts * u[1], u[1] - ts * u[0]])
        p = np.array([sx, sy]) + ranges[i] / res * u
        lo = np.floor(np.minimum(p, p + max_walk * u)).astype(int) - 1
        hi = np.floor(np.maximum(p, p + max_walk * u)).astype(int) + 1
        gx, gy = np.meshgrid(np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1))
        corner = np.stack([gx.ravel(), gy.ravel()]).astype(float)  # (2, cells) lower corners
        with np.errstate(divide="ignore", invalid="ignore"):
            ta = (corner - p[:, None]) / u[:, None]
            tb = (corner + 1.0 - p[:, None]) / u[:, None]
        along = u[:, None] != 0.0
        inside = (corner <= p[:, None]) & (p[:, None] < corner + 1.0)
        t_in = np.where(along, np.minimum(ta, tb), np.where(inside, -np.inf, np.inf)).max(0)
        t_out = np.where(along, np.maximum(ta, tb), np.where(inside, np.inf, -np.inf)).min(0)
        t_in = np.maximum(t_in, 0.0)
        depth = ((corner + 0.5 - p[:, None]) * normal[:, None]).sum(0)
        ok = (t_out > t_in) & (t_in <= max_walk) & (depth >= 0.0)
        if ok.any():
            j = np.flatnonzero(ok)[np.argmin(t_in[ok])]
            out[i] = 0.5 * (t_in[j] + t_out[j]) * res
    return out


def endpoint_push(tan_phi: np.ndarray, hit_push: float, max_incidence_deg: float) -> np.ndarray:
    """[m] How far beyond each range its endpoint is marked: ``hit_push`` along the normal.

    A beam meeting a flat face at incidence phi (0 = head-on) is only ``hit_push * cos(phi)``
    deep in the obstacle after ``hit_push`` along the beam, so an oblique return would land
    in the cell in front of the face whenever that cell's centre lies less than
    ``hit_push * (1 - cos(phi))`` outside it: faces seen at an angle get drawn a cell thick.
    The push along the beam is ``hit_push * sqrt(1 + tan(phi)^2)``; a return whose incidence
    is unknown (``tan_phi`` inf: no finite neighbour) or exceeds ``max_incidence_deg`` (an
    edge, a grazing hit) keeps the plain ``hit_push``. ``max_incidence_deg`` 0: always plain.
    """
    t = np.asarray(tan_phi, dtype=np.float64)
    push = np.full(t.shape, float(hit_push))
    if max_incidence_deg <= 0.0:
        return push
    ok = t <= math.tan(math.radians(max_incidence_deg))
    push[ok] *= np.sqrt(1.0 + t[ok] ** 2)
    return push


def endpoint_weight(
    tan_phi: np.ndarray, smooth: np.ndarray, from_deg: float, minimum: float
) -> np.ndarray:
    """Share (minimum .. 1) of ``l_occ`` each return adds to its endpoint cell.

    Returns on a smooth surface (see ``surface_incidence``) met at more than ``from_deg``
    incidence count ``cos(phi) / cos(from_deg)``, down to ``minimum``: a grazing beam ends a
    few mm before or behind the face depending on the pose error, and with full weight one
    stray beam per scan keeps the free cell in front of the face occupied. Edges, isolated
    returns and unknown incidence count in full.
    """
    t = np.asarray(tan_phi, dtype=np.float64)
    weight = np.ones(t.shape)
    if minimum >= 1.0:
        return weight
    graze = smooth & np.isfinite(t) & (t > math.tan(math.radians(from_deg)))
    cos_phi = 1.0 / np.sqrt(1.0 + t[graze] ** 2)
    weight[graze] = np.maximum(minimum, cos_phi / math.cos(math.radians(from_deg)))
    return weight


class ReferenceMapper:
    """The mapper's beam rules written plainly (whole-grid masks, one level at a time):
    what ``OccupancyMapper.update`` must reproduce bit for bit."""

    def __init__(self, cfg: MapperConfig, center: tuple[float, float] = (0.0, 0.0)) -> None:
        fast = OccupancyMapper(cfg, center)  # same layout and origin
        self.cfg, self.res, self.shape, self.origin = cfg, fast.resolution, fast.shape, fast.origin
        self.log_odds = np.zeros(self.shape, np.float32)
        self.observed = np.zeros(self.shape, bool)
        self.bumped = np.zeros(self.shape, bool)

    def update(self, scan: LaserScan, pose: Pose2D) -> None:
        cfg, res, (h, w) = self.cfg, self.res, self.shape
        ranges = np.asarray(scan.ranges, np.float64)
        nb = ranges.size
        if nb == 0:
            return
        with np.errstate(invalid="ignore"):
            usable = ~np.isnan(ranges) & (ranges >= scan.range_min)
            hit = usable & np.isfinite(ranges) & (ranges <= cfg.usable_range)
        theta = pose.theta + (scan.angle_min + scan.angle_increment * np.arange(nb))
        dx, dy = np.cos(theta), np.sin(theta)
        sx, sy = (pose.x - self.origin[0]) / res, (pose.y - self.origin[1]) / res
        incidence = surface_incidence(ranges, scan.angle_increment, cfg.push_slope_span)
        tan_phi, smooth, _ = incidence
        push = endpoint_push(tan_phi, cfg.hit_push, cfg.push_max_incidence)
        if cfg.center_rule:
            limit = cfg.push_max_incidence
            tan_push = math.tan(math.radians(limit)) if limit > 0.0 else 0.0
            sign = 1.0 if scan.angle_increment > 0 else -1.0
            sensor = (sx, sy, res)
            walk = cfg.center_walk / res
            push = center_rule_push(ranges, incidence, tan_push, (dx, dy, sign), sensor, walk, push)
        weight = endpoint_weight(tan_phi, smooth, cfg.grazing_from, cfg.grazing_weight)
        lc = np.where(usable, np.where(hit, ranges + push, cfg.usable_range), 0.0) / res
        t0, t1 = np.zeros(nb), lc.copy()  # slab clipping to the map
        for s, d, hi in ((sx, dx, w), (sy, dy, h)):
            inside = 0.0 <= s < hi
            with np.errstate(divide="ignore", invalid="ignore"):
                ta, tb = (0.0 - s) / d, (hi - 1e-6 - s) / d
            par = d == 0.0
            t0 = np.maximum(t0, np.where(par, -np.inf if inside else np.inf, np.minimum(ta, tb)))
            t1 = np.minimum(t1, np.where(par, np.inf if inside else -np.inf, np.maximum(ta, tb)))
        hit_mask = np.zeros(self.shape, bool)
        hit_weight = np.zeros(self.shape)  # best weight of the returns ending in a cell
        for i in np.flatnonzero(hit & (t1 >= lc)):
            ex = int(np.floor(sx + dx[i] * lc[i]))
            ey = int(np.floor(sy + dy[i] * lc[i]))
            if 0 <= ex < w and 0 <= ey < h:
                hit_mask[ey, ex] = True
                hit_weight[ey, ex] = max(hit_weight[ey, ex], weight[i])
        end = np.where(usable & (t1 > t0), t1, 0.0)
        if 0.0 <= sx < w and 0.0 <= sy < h:  # grouped beams, coarsest level first
            va, vb, vth, parent = [], [], [], None
            for s in (16, 8, 4, 2, 1):
                g0 = np.arange(0, nb, s)
                g1 = np.minimum(g0 + s, nb) - 1
                if s > 1:
                    with np.errstate(divide="ignore"):
                        reach = 0.5 / ((g1 - g0 + 1) * abs(scan.angle_increment))
                    stop = np.minimum(np.minimum.reduceat(end, g0), reach)
                else:
                    stop = end
                start = np.zeros(g0.size) if parent is None else parent[g0]
                stop = np.maximum(stop, start)
                va.append(start)
                vb.append(stop)
                vth.append(0.5 * (theta[g0] + theta[g1]))
                parent = np.repeat(stop, g1 - g0 + 1)
            va, vb, vth = np.concatenate(va), np.concatenate(vb), np.concatenate(vth)
        else:
            va, vb, vth = np.maximum(t0, 0.0), end, theta
        counts = np.ceil(np.maximum(vb - va, 0.0) / 0.5).astype(np.int64)
        which = np.repeat(np.arange(counts.size), counts)
        first = np.cumsum(counts) - counts
        t = 0.5 * np.arange(counts.sum(), dtype=np.float64) + (va - 0.5 * first)[which]
        ix = np.clip((sx + t * np.cos(vth)[which]).astype(np.int32), 0, w - 1)
        iy = np.clip((sy + t * np.sin(vth)[which]).astype(np.int32), 0, h - 1)
        touched = np.zeros(self.shape, bool)
        touched[iy, ix] = True
        free = touched & ~hit_mask
        if cfg.bump_sticky:
            free &= ~self.bumped
        self.log_odds[free] = np.maximum(self.log_odds[free] + cfg.l_free, cfg.l_min)
        added = self.log_odds[hit_mask] + np.float32(cfg.l_occ) * np.float32(hit_weight[hit_mask])
        self.log_odds[hit_mask] = np.minimum(added, cfg.l_max)
        self.observed |= free | hit_mask

    def mark_bump(self, pose: Pose2D, direction: float, radius: float = 0.178) -> None:
        """A bumper hit without contact point at ``direction`` [rad] (as the mapper's)."""
        point = (radius * math.cos(direction), radius * math.sin(direction))
        pts = bump_patch(pose, point, self.cfg.bump_halfwidth, 0.0, self.res)
        c = np.floor((pts[:, 0] - self.origin[0]) / self.res).astype(np.int64)
        r = np.floor((pts[:, 1] - self.origin[1]) / self.res).astype(np.int64)
        ok = (r >= 0) & (r < self.shape[0]) & (c >= 0) & (c < self.shape[1])
        cells = np.zeros(self.shape, bool)
        cells[r[ok], c[ok]] = True
        self.log_odds[cells] = np.minimum(self.log_odds[cells] + self.cfg.l_bump, self.cfg.l_max)
        self.observed |= cells
        self.bumped |= cells

    def grid_values(self) -> np.ndarray:
        p = (1.0 / (1.0 + np.exp(-self.log_odds))).astype(np.float32)
        values = np.rint(p * 100.0).astype(np.int8)
        values[~self.observed] = -1
        return values


def random_scan(rng: np.random.Generator, n: int, inc: float) -> LaserScan:
    """Ranges [m] of every kind: NaN, +inf, too short, beyond the usable range, ordinary,
    and a plane seen from oblique to grazing (pushed along its normal, weighted down)."""
    r = rng.uniform(0.2, 7.5, n)
    a = inc * (np.arange(n) - 0.5 * (n - 1))
    plane = rng.uniform(0.6, 2.0) / np.cos(np.clip(a + rng.uniform(0.5, 1.2), -1.5, 1.5))
    r[: n // 2] = plane[: n // 2]  # the first half of the beams on the plane
    r[rng.random(n) < 0.1] = np.nan
    r[rng.random(n) < 0.05] = np.inf
    r[rng.random(n) < 0.05] = rng.uniform(0.45, 0.5)  # close walls
    a_min = -0.5 * inc * (n - 1)
    rr = r.astype(np.float32)
    return LaserScan(Header(), a_min, a_min + inc * (n - 1), inc, 0.0, 0.1, 0.45, 10.0, rr)


@pytest.mark.parametrize(
    ("n_beams", "inc", "size", "spread"),
    [
        (640, INC, 16.0, 3.0),  # the Kinect scan in the middle of the map
        (640, INC, 8.0, 5.0),  # beams leaving the map, sensors near and beyond its border
        (100, 0.01, 6.0, 4.0),  # a beam count that is no multiple of the groups
        (37, -0.02, 8.0, 3.0),  # clockwise beams
        (1, 0.0, 8.0, 2.0),
    ],
)
def test_update_bit_identical_to_plain_reference(
    n_beams: int, inc: float, size: float, spread: float
) -> None:
    """Log-odds, observed cells and the OccupancyGrid values equal the plain reference's
    exactly, scan after scan, bumps included."""
    rng = np.random.default_rng(n_beams)
    cfg = MapperConfig(size=size)
    fast = OccupancyMapper(cfg, center=(0.31, -0.12))
    ref = ReferenceMapper(cfg, center=(0.31, -0.12))
    for k in range(40):
        pose = Pose2D(*rng.uniform(-spread, spread, 2), rng.uniform(-math.pi, math.pi))
        scan = random_scan(rng, n_beams, inc)
        if k == 5:  # nothing usable at all
            scan = LaserScan(Header(), 0.0, 0.0, inc, 0.0, 0.1, 0.45, 10.0, scan.ranges * np.nan)
        fast.update(scan, pose)
        ref.update(scan, pose)
        if k % 6 == 2:
            fast.mark_bump(pose, None, 0.178, BUMPER_DIRECTIONS[k % 3])
            ref.mark_bump(pose, BUMPER_DIRECTIONS[k % 3])
        assert np.array_equal(fast.log_odds.view(np.int32), ref.log_odds.view(np.int32)), k
        assert np.array_equal(fast.observed, ref.observed), k
        assert np.array_equal(fast.to_msg(0.0).data, ref.grid_values()), k


def test_grid_values_equal_the_probability_formula() -> None:
    """The in-place int8 conversion equals round(100 p) of the float32 probabilities for a
    million log-odds values (every value a mapper can hold lies in [l_min, l_max])."""
    from tb_explore.core.grid import _grid_values, _probabilities

    lo = np.linspace(-6.0, 6.0, 1_000_001, dtype=np.float32)
    lo = np.concatenate([lo, np.float32([-4.0, 4.0, 0.0, -0.0, 0.85, -0.4, 3.0])])
    expected = np.rint(_probabilities(lo) * 100.0).astype(np.int8)
    assert np.array_equal(_grid_values(lo), expected)


def _plane_ranges(distance: float, normal_deg: float, n: int = N_BEAMS) -> np.ndarray:
    """Ranges of a scan looking at a plane ``distance`` away whose normal is ``normal_deg``."""
    a = A_MIN + INC * np.arange(n)
    return distance / np.cos(a - math.radians(normal_deg))


@pytest.mark.parametrize("normal_deg", [0.0, 20.0, 45.0])
def test_endpoint_push_is_half_a_cell_along_the_surface_normal(normal_deg: float) -> None:
    """On a plane the push along each beam is hit_push / cos(incidence) up to the limit."""
    r = _plane_ranges(1.5, normal_deg)
    push = endpoint_push(surface_incidence(r, INC, 4)[0], 0.025, 60.0)
    incidence = np.abs(A_MIN + INC * np.arange(N_BEAMS) - math.radians(normal_deg))
    inside = incidence < math.radians(58.0)
    exact = 0.025 / np.cos(incidence)
    np.testing.assert_allclose(push[4:-4][inside[4:-4]], exact[4:-4][inside[4:-4]], rtol=5e-4)
    np.testing.assert_allclose(push[inside], exact[inside], rtol=1e-2)  # one-sided ends
    assert np.all(push[incidence > math.radians(62.0)] == 0.025)


def test_endpoint_push_keeps_the_plain_push_at_edges_and_gaps() -> None:
    """An edge (a range step on both sides), NaN neighbours and the switch 0 keep hit_push."""
    r = np.full(N_BEAMS, 2.0)
    r[300:310] = 1.0  # a thin post in front of a wall: steps on both sides of its ends
    r[400:] = np.nan
    r[398] = np.nan
    push = endpoint_push(surface_incidence(r, INC, 4)[0], 0.025, 60.0)
    assert push[300] == push[309] == 0.025  # the post's edges see a step both ways...
    assert push[305] == 0.025  # ...its middle is flat (slope 0)
    assert push[299] == 0.025  # the wall beside it uses its flat side
    assert push[399] == 0.025  # only NaN or far neighbours
    np.testing.assert_array_equal(
        endpoint_push(surface_incidence(_plane_ranges(1.5, 45.0), INC, 4)[0], 0.025, 0.0), 0.025
    )


def test_oblique_wall_is_not_drawn_thick() -> None:
    """A wall face 0.5 cm behind a cell centre, seen at 45-60 deg, leaves that cell free.

    Pushed 2.5 cm along the beam the oblique returns were only 1.25-1.8 cm deep and landed
    in the cell in front of the face (centre outside the wall), drawing the wall thick.
    """
    face = 2.030  # [m] face x; the cell 2.00..2.05 (centre 2.025) is in front of it
    cfg = MapperConfig()
    for push_limit, front_free in ((60.0, True), (0.0, False)):
        m = OccupancyMapper(
            dataclasses.replace(cfg, push_max_incidence=push_limit, center_rule=False)
        )
        for _ in range(6):
            pose = Pose2D(0.0, -1.9, math.radians(52.0))
            a = pose.theta + A_MIN + INC * np.arange(N_BEAMS)
            r = (face - pose.x) / np.cos(a)
            oblique = (a > math.radians(45.0)) & (a < math.radians(59.0))
            m.update(make_scan(np.where(oblique, r, np.nan)), pose)
        front, behind = cell_of(m, 2.025, 0.4), cell_of(m, 2.075, 0.4)
        assert m.free_mask()[front] == front_free, push_limit
        assert m.occupied_mask()[behind if front_free else front], push_limit


def test_endpoint_weight_falls_with_grazing_incidence_on_smooth_surfaces_only() -> None:
    """On a plane returns past grazing_from count cos(phi) / cos(grazing_from), at least the
    minimum; edges and isolated returns (no smooth surface around them) count in full."""
    r = _plane_ranges(1.5, 45.0)
    tan_phi, smooth, _ = surface_incidence(r, INC, 4)
    weight = endpoint_weight(tan_phi, smooth, 60.0, 0.25)
    incidence = np.abs(A_MIN + INC * np.arange(N_BEAMS) - math.radians(45.0))
    expected = np.clip(np.cos(incidence) / math.cos(math.radians(60.0)), 0.25, 1.0)
    middle = slice(4, -4)  # both sides on the plane
    np.testing.assert_allclose(weight[middle], expected[middle], atol=2e-3)
    assert weight[middle].min() < 0.8  # the scan does reach past 60 deg
    post = np.full(N_BEAMS, 2.0)
    post[300] = 1.0  # one return on a thin post: steps both ways, not a grazing surface
    tan_phi, smooth, _ = surface_incidence(post, INC, 4)
    assert endpoint_weight(tan_phi, smooth, 60.0, 0.25)[300] == 1.0
    assert np.all(endpoint_weight(tan_phi, smooth, 60.0, 1.0) == 1.0)  # 1: off


def test_grazing_returns_do_not_keep_the_cell_in_front_of_a_face_occupied() -> None:
    """A face on a cell boundary seen at 72-80 deg, the sensor jittered by +-1.2 cm between
    scans (odometry error): in two scans of five the pushed returns fall short of the face.
    At full weight those two outweigh the three passes; weighted down, the cell is free."""
    face = 2.000  # [m] face x: the cell 1.95..2.00 is in front of it, 2.00..2.05 behind
    jitter = [-0.012, -0.004, 0.0, 0.010, 0.012]  # [m] true minus believed sensor x
    outcome = {}
    for weight in (0.25, 1.0):  # (the weight alone: the centre rule frees it either way)
        m = OccupancyMapper(MapperConfig(grazing_weight=weight, center_rule=False))
        for k in range(40):
            believed = Pose2D(1.2, -1.0, math.radians(76.0))
            a = believed.theta + A_MIN + INC * np.arange(N_BEAMS)
            r = (face - (believed.x + jitter[k % 5])) / np.cos(a)
            grazing = (a > math.radians(72.0)) & (a < math.radians(80.0))
            m.update(make_scan(np.where(grazing, r, np.nan)), believed)
        front, behind = cell_of(m, 1.975, 2.0), cell_of(m, 2.025, 2.0)
        assert m.occupied_mask()[behind], weight
        outcome[weight] = bool(m.free_mask()[front])
    assert outcome == {0.25: True, 1.0: False}


def _cylinder_ranges(pose: Pose2D, center: tuple[float, float], radius: float) -> np.ndarray:
    """Ranges [m] of the scan from ``pose`` to a cylinder (NaN where a beam misses it)."""
    a = pose.theta + A_MIN + INC * np.arange(N_BEAMS)
    ox, oy = pose.x - center[0], pose.y - center[1]
    b = np.cos(a) * ox + np.sin(a) * oy
    disc = b * b - (ox * ox + oy * oy - radius * radius)
    with np.errstate(invalid="ignore"):
        return np.where(disc > 0.0, -b - np.sqrt(disc), np.nan)


def _half_plane_ranges(pose: Pose2D, point: tuple[float, float], normal: float) -> np.ndarray:
    """Ranges [m] of the scan from ``pose`` to the solid half-plane beyond the line through
    ``point`` with outward-facing ``normal`` [rad] pointing into it (NaN: beam misses)."""
    a = pose.theta + A_MIN + INC * np.arange(N_BEAMS)
    n = np.array([math.cos(normal), math.sin(normal)])
    depth = (point[0] - pose.x) * n[0] + (point[1] - pose.y) * n[1]
    facing = np.cos(a) * n[0] + np.sin(a) * n[1]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(facing > 1e-9, depth / facing, np.nan)


@pytest.mark.parametrize("center_rule", [True, False])
def test_center_rule_draws_an_oblique_wall_without_a_rim(center_rule: bool) -> None:
    """A wall at 30 deg to the grid seen from a 140 deg arc in front: with the centre rule
    hardly any occupied cell has its centre in front of the face, while the half-cell push
    along the normal draws a rim of them (a cell there can hold a point half a cell deep
    with its centre up to 0.18 cell in front); no cell with its centre behind is free."""
    point, normal = (1.503, 0.217), math.radians(30.0)
    m = OccupancyMapper(MapperConfig(center_rule=center_rule))
    for k in range(15):
        bearing = normal + math.radians(-70.0 + 10.0 * k)
        d = 0.9 + 0.15 * (k % 5)  # [m] from the face point
        pose = Pose2D(point[0] - d * math.cos(bearing), point[1] - d * math.sin(bearing), 0.0)
        pose = Pose2D(pose.x, pose.y, bearing + 0.15 * ((k % 3) - 1))
        m.update(make_scan(_half_plane_ranges(pose, point, normal)), pose)
    rows, cols = np.mgrid[0 : m.height, 0 : m.width]
    x, y = m.cell_to_world(rows, cols)
    depth = (x - point[0]) * math.cos(normal) + (y - point[1]) * math.sin(normal)
    occupied = m.occupied_mask()
    in_front = (occupied & (depth < 0.0)).sum() / occupied.sum()
    assert not (m.free_mask() & (depth >= 0.0)).any()
    if center_rule:
        assert in_front < 0.02, in_front
    else:  # what the rule mends
        assert in_front > 0.1, in_front


def test_center_rule_frees_nothing_inside_a_cylinder() -> None:
    """A 0.15 m cylinder seen from 16 poses around it: no cell whose centre lies inside is
    drawn free (the walk along a curved face judges the cells by its tangent)."""
    center, radius = (1.512, 0.318), 0.15
    m = OccupancyMapper(MapperConfig())
    for k in range(16):
        bearing = 2.0 * math.pi * k / 16
        d = 1.0 + 0.1 * (k % 4)  # [m] sensor to the cylinder's axis
        pose = Pose2D(center[0] - d * math.cos(bearing), center[1] - d * math.sin(bearing), 0.0)
        pose = Pose2D(pose.x, pose.y, bearing + 0.2 * ((k % 3) - 1))
        m.update(make_scan(_cylinder_ranges(pose, center, radius)), pose)
    rows, cols = np.mgrid[0 : m.height, 0 : m.width]
    x, y = m.cell_to_world(rows, cols)
    inside = np.hypot(x - center[0], y - center[1]) < radius
    assert not (m.free_mask() & inside).any()
    assert m.occupied_mask()[inside].sum() >= 12  # its whole outline is drawn


def test_center_rule_frees_the_cell_in_front_of_a_grazed_face() -> None:
    """A face 7.9 mm before a cell border (the cell's centre 17 mm in front of it) seen only
    at 72-80 deg: the plain push (2.5 cm along the beam, under 7.9 mm along the normal)
    keeps that cell occupied; the centre rule walks on to the cell behind the face."""
    face = 2.0421  # [m] face x; the cell 2.00..2.05 (centre 2.025) holds it
    outcome = {}
    for rule in (True, False):
        m = OccupancyMapper(MapperConfig(center_rule=rule))
        for k in range(20):
            pose = Pose2D(1.2 + 0.003 * (k % 5), -1.0, math.radians(76.0))
            a = pose.theta + A_MIN + INC * np.arange(N_BEAMS)
            r = (face - pose.x) / np.cos(a)
            grazing = (a > math.radians(72.0)) & (a < math.radians(80.0))
            m.update(make_scan(np.where(grazing, r, np.nan)), pose)
        front, behind = cell_of(m, 2.025, 2.0), cell_of(m, 2.075, 2.0)
        outcome[rule] = (bool(m.free_mask()[front]), bool(m.occupied_mask()[behind]))
    assert outcome == {True: (True, True), False: (False, False)}


@pytest.mark.parametrize(("push_limit", "grazing"), [(60.0, 0.25), (0.0, 0.25), (75.0, 1.0)])
def test_compiled_push_and_weight_equal_the_numpy_rules(push_limit: float, grazing: float) -> None:
    """The mapper's one-pass kernel gives endpoint_push and endpoint_weight bit for bit."""
    rng = np.random.default_rng(7)
    cfg = MapperConfig(push_max_incidence=push_limit, grazing_weight=grazing)
    mapper = OccupancyMapper(cfg)
    for _ in range(20):
        r = np.asarray(random_scan(rng, N_BEAMS, INC).ranges, np.float64)
        push, weight, tan_signed = mapper._push_and_weight(r, INC)
        tan_phi, smooth, signed = surface_incidence(r, INC, cfg.push_slope_span)
        eligible = np.isfinite(tan_phi) & (smooth | (tan_phi <= mapper._tan_push))
        np.testing.assert_array_equal(tan_signed, np.where(eligible, signed, np.nan))
        np.testing.assert_array_equal(push, endpoint_push(tan_phi, cfg.hit_push, push_limit))
        expected = endpoint_weight(tan_phi, smooth, cfg.grazing_from, grazing)
        np.testing.assert_array_equal(weight, expected)
