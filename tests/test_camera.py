"""The simulated Kinect: exact pinhole depth, band renders equal to full renders, dead zone."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import arena_world, box_model, cylinder_model

from tb_explore.msgs import Pose2D

CAM_X = -0.118  # [m] camera ahead of base_footprint (behind, in fact)


def test_band_equals_rows_of_full_render(make_sim) -> None:
    """The 640 x 10 band render is bit-identical to rows 235..244 of a 640 x 480 render."""
    extra = (
        box_model("box", 1.2, 0.4, 0.3, 0.5, 0.6, yaw=0.5),
        cylinder_model("cyl", 1.6, -0.5, 0.15, 1.0),
        box_model("low", 0.9, -0.1, 0.4, 0.3, 0.1),
    )
    sim = make_sim(arena_world(3.0, extra), start=Pose2D(0.0, 0.0, 0.2))
    band = sim.render_depth()
    full = sim.render_depth(full=True)
    assert band.row_offset == 235 and band.data.shape == (10, 640)
    assert full.row_offset == 0 and full.data.shape == (480, 640)
    np.testing.assert_array_equal(band.data, full.data[235:245])
    assert np.isfinite(band.data).sum() > 5000
    # the full image sees the floor below the scan rows (the robot's middle plate, nearer
    # than 0.4 m, blanks the rows below about 394)
    assert np.isfinite(full.data[330:390]).mean() > 0.9
    assert np.isnan(full.data[400:]).mean() > 0.9


def test_depth_is_nan_outside_valid_range(make_sim) -> None:
    """Published depth is NaN at or below 0.4 m and at or beyond 5.0 m."""
    sim = make_sim(arena_world(4.0), start=Pose2D(-3.5, 0.0, 0.0))  # far wall 7.3 m away
    full = sim.render_depth(full=True)
    valid = full.data[np.isfinite(full.data)]
    assert valid.size > 0 and valid.min() > 0.4 and valid.max() < 5.0
    assert np.isnan(full.data[235:245]).all()  # the far wall is beyond 5 m


@pytest.mark.parametrize("distance", [0.8, 1.5, 3.0])
def test_flat_wall_ranges_within_1cm(make_sim, distance: float) -> None:
    """Facing a flat wall, every finite beam is within 1 cm of the true range."""
    face = CAM_X + distance  # wall face x [m] in the world, robot at the origin facing +x
    wall = box_model("wall", face + 0.05, 0.0, 0.1, 6.0, 1.0)
    sim = make_sim(arena_world(3.5, (wall,)))
    scan = sim.sense().latest_scan
    finite = np.isfinite(scan.ranges)
    assert finite.sum() >= 600
    true = distance / np.cos(scan.angles)
    # beams hold the nearest of their pixels: the true range over the beam's angular width
    half = scan.angle_increment
    lo = distance / np.cos(np.maximum(np.abs(scan.angles) - half, 0.0))
    err = np.where(scan.ranges < lo, lo - scan.ranges, np.maximum(scan.ranges - true, 0.0))
    assert np.nanmax(np.abs(err[finite])) < 0.01
    assert np.nanmax(np.abs(scan.ranges[finite] - true[finite])) < 0.01


def test_nothing_nearer_than_range_min(make_sim) -> None:
    """A wall 0.42 m ahead of the camera: no finite beam below 0.45 m, centre beams NaN."""
    wall = box_model("wall", CAM_X + 0.42 + 0.05, 0.0, 0.1, 6.0, 1.0)
    sim = make_sim(arena_world(3.5, (wall,)))
    scan = sim.sense().latest_scan
    finite = scan.ranges[np.isfinite(scan.ranges)]
    assert finite.size > 0 and finite.min() >= 0.45
    assert np.isnan(scan.ranges[300:340]).all()


def test_pole_appears_at_its_bearing(make_sim) -> None:
    """A thin pole's nearest beam lies at the pole's bearing from the camera."""
    px, py = 1.5, 0.6
    sim = make_sim(arena_world(3.5, (cylinder_model("pole", px, py, 0.03, 1.0),)))
    scan = sim.sense().latest_scan
    near = np.where(scan.ranges < 2.5, scan.ranges, np.nan)
    i = int(np.nanargmin(near))
    bearing = math.atan2(py, px - CAM_X)
    assert scan.angles[i] == pytest.approx(bearing, abs=0.01)
    assert scan.ranges[i] == pytest.approx(math.hypot(px - CAM_X, py) - 0.03, abs=0.01)


def test_scan_follows_the_robot_pose(make_sim) -> None:
    """Turned to face a wall at 90 deg, the scan sees it at the same range."""
    wall = box_model("wall", 0.0, 1.5, 6.0, 0.1, 1.0)  # face at y = 1.45
    sim = make_sim(arena_world(3.5, (wall,)), start=Pose2D(0.0, 0.0, math.pi / 2))
    scan = sim.sense().latest_scan
    assert scan.ranges[320] == pytest.approx(1.45 - CAM_X, abs=0.01)
