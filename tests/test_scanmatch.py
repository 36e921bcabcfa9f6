"""Translation-only scan matching: drift is undone where the scans constrain it, only there."""

import math

import numpy as np
import pytest

from tb_explore.config import ScanMatchConfig
from tb_explore.core.scanmatch import ScanMatcher, signed_range_slope
from tb_explore.msgs import Header, LaserScan, Pose2D

N_BEAMS = 640
INC = 0.00163668  # [rad]
A_MIN = -0.521567  # [rad]


def room_scan(pose: Pose2D, walls_x: bool = True, half: float = 2.0) -> LaserScan:
    """The scan of a square room |x|, |y| <= ``half`` seen from ``pose`` (ray-cast exactly);
    without ``walls_x`` only the walls y = +-half exist (a corridor along x)."""
    a = pose.theta + A_MIN + INC * np.arange(N_BEAMS)
    dx, dy = np.cos(a), np.sin(a)
    with np.errstate(divide="ignore", invalid="ignore"):
        ty = np.where(dy > 0, (half - pose.y) / dy, (-half - pose.y) / dy)
        tx = np.where(dx > 0, (half - pose.x) / dx, (-half - pose.x) / dx)
    t_x = np.where(tx > 0, tx, np.inf) if walls_x else np.inf
    t = np.minimum(np.where(ty > 0, ty, np.inf), t_x)
    r = np.where(t <= 3.0, t, np.inf).astype(np.float32)
    return LaserScan(Header(), A_MIN, A_MIN + INC * (N_BEAMS - 1), INC, 0.0, 0.1, 0.45, 10.0, r)


def poses(n: int, seed: int = 0) -> list[Pose2D]:
    """Sensor poses spread over the room's middle, every heading."""
    rng = np.random.default_rng(seed)
    return [Pose2D(*rng.uniform(-1.0, 1.0, 2), rng.uniform(-math.pi, math.pi)) for _ in range(n)]


def matcher(**kw) -> ScanMatcher:
    return ScanMatcher(ScanMatchConfig(**kw), (-4.0, -4.0), 0.05, (160, 160))


def test_signed_slope_follows_the_surface_and_flags_steps() -> None:
    """On a plane the slope is dr/dbeam with its sign; a range step is not smooth."""
    r = 1.5 / np.cos(A_MIN + INC * np.arange(N_BEAMS) - 0.3)
    slope, smooth = signed_range_slope(r, 4)
    exact = np.gradient(r)
    assert smooth[4:-4].all() and not smooth[:4].any() and not smooth[-4:].any()
    np.testing.assert_allclose(slope[4:-4], exact[4:-4], rtol=1e-3)
    r[300:] += 0.5
    assert not signed_range_slope(r, 4)[1][296:304].any()


def test_drift_after_the_reference_is_built_is_undone() -> None:
    """Reference built on the true poses, then the odometry jumps by (1.5, -1.0) cm: the
    offset converges to the opposite and the corrected pose is back on the truth."""
    m = matcher()
    for p in poses(60):
        m.update(room_scan(p), p)
    assert np.abs(m.offset).max() < 1e-3  # no drift: (almost) no correction
    drift = np.array([0.015, -0.010])
    for p in poses(120, seed=1):
        odom = Pose2D(p.x + drift[0], p.y + drift[1], p.theta)
        m.update(room_scan(p), odom)
    np.testing.assert_allclose(m.offset, -drift, atol=1.5e-3)
    assert m.matched_scans > 0


def test_a_corridor_only_corrects_across_its_walls() -> None:
    """Walls along x pin y, not x: the x drift stays, the y drift is undone."""
    m = matcher()
    for p in poses(60):
        m.update(room_scan(p, walls_x=False), p)
    drift = np.array([0.02, 0.012])
    for p in poses(120, seed=1):
        m.update(room_scan(p, walls_x=False), Pose2D(p.x + drift[0], p.y + drift[1], p.theta))
    assert m.offset[0] == pytest.approx(0.0, abs=1e-3)
    assert m.offset[1] == pytest.approx(-drift[1], abs=1.5e-3)


def test_each_scan_moves_the_offset_at_most_max_step() -> None:
    """A sudden 3 cm jump is taken in steps of at most max_step; disabled, nothing moves."""
    m = matcher(max_residual=0.05)
    for p in poses(60):
        m.update(room_scan(p), p)
    before = m.offset.copy()
    p = poses(1, seed=2)[0]
    m.update(room_scan(p), Pose2D(p.x + 0.03, p.y, p.theta))
    assert 0.0 < np.hypot(*(m.offset - before)) <= 0.005 + 1e-12
    off = matcher(enabled=False)
    for p in poses(5):
        off.update(room_scan(p), Pose2D(p.x + 0.03, p.y, p.theta))
    assert not off.offset.any()
