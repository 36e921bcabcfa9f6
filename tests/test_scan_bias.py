"""The scan's least-of-rows bias under depth noise (tb_explore/core/scan_bias.py): the
model matches what depthimage_to_laserscan makes of noisy depth, the SLAM's scan has it
added back, and exact depth has none."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from tb_explore.config import NoiseConfig, ScanConfig
from tb_explore.core.depth import depth_to_scan, scan_rows
from tb_explore.core.depth_noise import DepthNoise
from tb_explore.core.noise import NoiseParams, noise_streams
from tb_explore.core.scan_bias import expected_largest_normal, range_bias
from tb_explore.msgs import CameraInfo, DepthImage, Header

KINECT = CameraInfo()
AXIAL_ONLY = NoiseParams(depth_sigma_base=0.0012, depth_sigma_quadratic=0.0019)
SCAN = ScanConfig()


def test_expected_largest_of_ten_normals():
    """1.5388 for ten draws (the tabulated value), 0.5642 (1 / sqrt(pi)) for two; one draw
    has no bias."""
    assert expected_largest_normal(10) == pytest.approx(1.5388, abs=1e-4)
    assert expected_largest_normal(2) == pytest.approx(1.0 / math.sqrt(math.pi), abs=1e-6)
    assert expected_largest_normal(1) == 0.0
    assert expected_largest_normal(20) > expected_largest_normal(10)


def _noisy_scan(z: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(measured, true) ranges [m] of a head-on plane at ``z`` [m] through the axial noise
    and depthimage_to_laserscan, over the beams that take one image column."""
    first, last = scan_rows(KINECT, SCAN)
    rows = last - first + 1
    depth = np.full((rows, KINECT.width), z, np.float32)
    rng = noise_streams(seed)["depth_scan"]
    noisy = DepthNoise(AXIAL_ONLY, rng, KINECT.fx).apply(depth, KINECT, first, 0.4, 5.0)
    scan = depth_to_scan(DepthImage(Header(0.0, "camera"), KINECT, noisy, first), SCAN, 0.0)
    exact = depth_to_scan(DepthImage(Header(0.0, "camera"), KINECT, depth, first), SCAN, 0.0)
    return np.asarray(scan.ranges, np.float64), np.asarray(exact.ranges, np.float64)


@pytest.mark.parametrize("z", [1.0, 2.0, 3.0, 4.0])
def test_the_scan_of_a_noisy_wall_lies_short_by_the_modelled_bias(z):
    """A head-on wall at 1-4 m: its scan's mean error is the model's bias (1.54 sigma short,
    4 mm at 2 m, 3.4 cm at 4 m) within 12 %, and the debiased ranges are centred on the
    wall within a fifth of a sigma."""
    bias = range_bias(AXIAL_ONLY, SCAN.scan_height)
    assert bias is not None and bias.rows == 10
    errors, fixed = [], []
    for seed in range(4):
        measured, true = _noisy_scan(z, seed)
        ok = np.isfinite(measured) & np.isfinite(true)
        angles = SCAN_ANGLES[ok]
        errors.append(measured[ok] - true[ok])
        fixed.append(measured[ok] + bias.bias(measured[ok], angles) - true[ok])
    err, out = np.concatenate(errors), np.concatenate(fixed)
    sigma = 0.0012 + 0.0019 * (z - 0.4) ** 2
    expected = bias.bias(np.array([z]), np.array([0.0]))[0]
    assert expected == pytest.approx(1.539 * sigma, rel=0.01)
    assert -err.mean() == pytest.approx(expected, rel=0.12)
    assert abs(out.mean()) < 0.2 * sigma


SCAN_ANGLES = depth_to_scan(
    DepthImage(
        Header(0.0, "camera"),
        KINECT,
        np.full((scan_rows(KINECT, SCAN)[1] - scan_rows(KINECT, SCAN)[0] + 1, KINECT.width), 2.0,
                np.float32),
        scan_rows(KINECT, SCAN)[0],
    ),
    SCAN,
    0.0,
).angles  # fmt: skip


def test_debias_lengthens_finite_ranges_and_keeps_nan():
    """NaN stays NaN, every finite range gets longer, the scan's other fields stay."""
    bias = range_bias(NoiseParams.from_config(NoiseConfig(profile="realistic")), 10)
    assert bias is not None
    ranges = np.array([np.nan, 1.0, 3.0, np.inf], np.float32)
    scan = depth_to_scan(
        DepthImage(Header(0.0, "camera"), KINECT, np.full((10, KINECT.width), 2.0, np.float32),
                   scan_rows(KINECT, SCAN)[0]),
        SCAN,
        0.0,
    )  # fmt: skip
    scan = replace(scan, ranges=ranges, angle_min=0.0, angle_increment=0.1)
    out = bias.debias(scan)
    assert math.isnan(out.ranges[0]) and out.ranges[3] == np.inf
    assert out.ranges[1] > 1.0 and out.ranges[2] - 3.0 > out.ranges[1] - 1.0
    assert out.angle_min == scan.angle_min and out.range_max == scan.range_max


def test_exact_depth_has_no_bias():
    """The ideal profile, depth noise off, a one-row scan: nothing to add back."""
    assert range_bias(NoiseParams.from_config(NoiseConfig()), 10) is None
    assert range_bias(NoiseParams(gyro_bias_sigma=0.001), 10) is None
    assert range_bias(AXIAL_ONLY, 1) is None
