"""Log-odds occupancy grid: beam rules, bumps, masks and the OccupancyGrid message."""

import math

import numpy as np
import pytest

from tb_explore.config import MapperConfig
from tb_explore.core.grid import BUMPER_DIRECTIONS, OccupancyMapper, grid_masks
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
def test_endpoint_lands_in_the_cell_whose_centre_is_behind_the_surface(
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
