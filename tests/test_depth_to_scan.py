"""depth_to_scan follows depthimage_to_laserscan on synthetic images with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tb_explore.config import ScanConfig
from tb_explore.core.depth import buffer_to_depth, depth_to_scan, scan_model, scan_rows
from tb_explore.msgs import CameraInfo, DepthImage, Header

INFO = CameraInfo()  # Kinect: 640 x 480, fx = fy = 554.2563, cx = 320.5, cy = 240.5
CFG = ScanConfig()  # scan_height 10, range_min 0.45, range_max 10


def band(value: float | np.ndarray, rows: int = 10, offset: int = 235) -> DepthImage:
    data = np.broadcast_to(np.asarray(value, dtype=np.float32), (rows, 640)).copy()
    return DepthImage(Header(1.0, "camera_depth_frame"), INFO, data, row_offset=offset)


def column_angles() -> np.ndarray:
    return -np.arctan((np.arange(640) - INFO.cx) / INFO.fx)


def test_beam_count_and_angles() -> None:
    """640 beams from +0.524275 to -0.521567 rad, increment 0.00163668, rows 235..244."""
    scan = depth_to_scan(band(2.0), CFG, stamp=3.5)
    assert len(scan.ranges) == 640 and scan.ranges.dtype == np.float32
    assert scan.angle_max == pytest.approx(0.524275, abs=1e-6)
    assert scan.angle_min == pytest.approx(-0.521567, abs=1e-6)
    assert scan.angle_increment == pytest.approx(0.00163668, abs=1e-8)
    assert scan_rows(INFO, CFG) == (235, 244)
    assert scan.header.frame_id == "camera_depth_frame" and scan.header.stamp == 3.5
    assert (scan.range_min, scan.range_max) == pytest.approx((0.45, 10.0))
    assert scan.scan_time == pytest.approx(0.1) and scan.time_increment == 0.0


def test_flat_wall_ranges() -> None:
    """A wall at z along the optical axis reads z/cos(angle) on every beam a pixel reaches."""
    z = 2.0
    scan = depth_to_scan(band(z), CFG, 0.0)
    model = scan_model(INFO, CFG)
    hit = np.zeros(640, bool)
    hit[model.beam_of_column] = True
    np.testing.assert_array_equal(np.isfinite(scan.ranges), hit)
    # Each beam holds the smallest range among its columns: the column nearest the axis.
    th = column_angles()
    expect = np.full(640, np.inf)
    np.minimum.at(expect, model.beam_of_column, z / np.cos(th))
    np.testing.assert_allclose(scan.ranges[hit], expect[hit], rtol=1e-6)
    # and within half a beam of the beam's own angle
    np.testing.assert_allclose(scan.ranges[hit], z / np.cos(scan.angles[hit]), rtol=2e-3)


def test_never_hit_beams_stay_nan() -> None:
    """About 24 beams (25 here, the last one among them) get no pixel and stay NaN."""
    scan = depth_to_scan(band(1.0), CFG, 0.0)
    n_nan = int(np.isnan(scan.ranges).sum())
    assert n_nan == 25
    # column 0 truncates to beam 638: the angle_max beam itself is never written
    assert np.isfinite(scan.ranges[0]) and np.isnan(scan.ranges[-1])


def test_ranges0_is_the_right_side() -> None:
    """ranges[0] comes from image column 639 (robot's right), beam 638 from column 0."""
    img = np.full((10, 640), 3.0, np.float32)
    img[:, 639] = 1.0
    img[:, 0] = 2.0
    scan = depth_to_scan(band(img), CFG, 0.0)
    assert scan.ranges[0] == pytest.approx(1.0 / math.cos(scan.angle_min), rel=1e-3)
    assert scan.ranges[-2] == pytest.approx(2.0 / math.cos(scan.angle_max), rel=1e-3)
    assert scan.angle_min < 0 < scan.angle_max


def test_too_near_is_never_written() -> None:
    """Pixels whose range is below range_min leave the beam NaN (or keep a valid value)."""
    img = np.full((10, 640), 0.42, np.float32)  # centre ranges 0.42 < 0.45, edges 0.48
    scan = depth_to_scan(band(img), CFG, 0.0)
    finite = scan.ranges[np.isfinite(scan.ranges)]
    assert finite.size > 0 and finite.min() >= 0.45
    assert np.isnan(scan.ranges[318:322]).all()
    # a too-near pixel in one row does not hide a valid pixel in another
    img = np.full((10, 640), np.nan, np.float32)
    img[2, 300] = 0.3
    img[7, 300] = 1.5
    scan = depth_to_scan(band(img), CFG, 0.0)
    assert np.nanmin(scan.ranges) == pytest.approx(1.5 / math.cos(column_angles()[300]), rel=1e-6)


def test_beyond_range_max_is_not_written() -> None:
    """A range above range_max is dropped like a too-near one."""
    scan = depth_to_scan(band(12.0), CFG, 0.0)
    assert np.isnan(scan.ranges).all()


def test_minimum_over_rows() -> None:
    """Each beam keeps the smallest range over the 10 rows."""
    img = np.full((10, 640), 3.0, np.float32)
    img[9, :] = 1.0
    img[4, 100] = 0.8
    scan = depth_to_scan(band(img), CFG, 0.0)
    model = scan_model(INFO, CFG)
    th = column_angles()
    assert scan.ranges[model.beam_of_column[100]] == pytest.approx(0.8 / math.cos(th[100]), 1e-6)
    assert np.nanmax(scan.ranges) < 1.2


def test_rows_outside_the_band_are_ignored() -> None:
    """Only rows 235..244 count, whichever rows the image holds."""
    img = np.full((480, 640), 2.0, np.float32)
    img[234] = 1.0
    img[245] = 1.0
    full = DepthImage(Header(), INFO, img)
    scan = depth_to_scan(full, CFG, 0.0)
    assert np.nanmin(scan.ranges) == pytest.approx(2.0, rel=1e-5)
    with pytest.raises(ValueError):
        depth_to_scan(band(2.0, rows=10, offset=236), CFG, 0.0)


def test_inf_beats_nan_and_finite_beats_inf() -> None:
    """+Inf depth writes +Inf into a NaN beam; a valid range replaces Inf; NaN never writes."""
    img = np.full((10, 640), np.nan, np.float32)
    img[3, 50] = np.inf  # beam of column 50: Inf
    img[3, 400] = np.inf
    img[8, 400] = 2.0  # beam of column 400: finite wins
    scan = depth_to_scan(band(img), CFG, 0.0)
    model = scan_model(INFO, CFG)
    assert scan.ranges[model.beam_of_column[50]] == np.inf
    assert np.isfinite(scan.ranges[model.beam_of_column[400]])
    others = np.ones(640, bool)
    others[[model.beam_of_column[50], model.beam_of_column[400]]] = False
    assert np.isnan(scan.ranges[others]).all()


def test_buffer_to_depth() -> None:
    """z = far*near/(far-(far-near)d); NaN for background and outside (min, max)."""
    near, far = 0.05, 8.0

    def d_of(z: float) -> float:
        return (far - far * near / z) / (far - near)

    buf = np.array([d_of(1.0), d_of(4.9), d_of(0.39), d_of(5.1), 1.0, 1.0 - 5e-7])
    z = buffer_to_depth(buf, near, far, 0.4, 5.0)
    assert z.dtype == np.float32
    assert z[0] == pytest.approx(1.0, rel=1e-6) and z[1] == pytest.approx(4.9, rel=1e-6)
    assert np.isnan(z[2:]).all()


def reference_scan(img: np.ndarray, first_row: int) -> np.ndarray:
    """A slow, literal per-pixel loop of the depthimage_to_laserscan rules (for comparison)."""
    m = scan_model(INFO, CFG)
    out = np.full(640, np.nan, np.float32)
    rmin, rmax = np.float32(CFG.range_min), np.float32(CFG.range_max)
    for v in range(first_row, first_row + CFG.scan_height):
        for u in range(640):
            depth = float(img[v - first_row, u])
            th = -math.atan2((u - INFO.cx) * (1.0 / INFO.fx), 1.0)
            idx = int((th - m.angle_min) / m.angle_increment)
            r = depth
            if math.isfinite(depth):
                r = math.hypot((u - INFO.cx) * depth * (1.0 / INFO.fx), depth)
            r = np.float32(r)
            old = out[idx]
            if not np.isfinite(r) and not np.isfinite(old):
                if not np.isnan(r):
                    out[idx] = r
                continue
            if not (rmin <= r <= rmax):
                continue
            if not np.isfinite(old) or r < old:
                out[idx] = r
    return out


def test_matches_literal_loop_on_random_images() -> None:
    """The vectorised conversion equals a per-pixel loop bit for bit on messy images."""
    rng = np.random.default_rng(7)
    img = rng.uniform(0.2, 11.0, (10, 640)).astype(np.float32)
    img[rng.random((10, 640)) < 0.3] = np.nan
    img[rng.random((10, 640)) < 0.05] = np.inf
    scan = depth_to_scan(band(img), CFG, 0.0)
    np.testing.assert_array_equal(scan.ranges, reference_scan(img, 235))
