"""Planar geometry helpers."""

import math

import numpy as np
import pytest

from tb_explore.core.geometry import (
    angle_diff,
    pose2d_between,
    pose2d_compose,
    pose2d_inverse,
    to_local,
    to_world,
    to_world_array,
    wrap_angle,
    wrap_angle_lower,
    wrap_angles,
)
from tb_explore.msgs import Pose2D


@pytest.mark.parametrize(
    ("a", "expected"),
    [
        (0.0, 0.0),
        (math.pi, math.pi),
        (-math.pi, math.pi),
        (3 * math.pi, math.pi),
        (-3 * math.pi, math.pi),
        (7.0, 7.0 - 2 * math.pi),
        (-7.0, -7.0 + 2 * math.pi),
    ],
)
def test_wrap_angle_range(a: float, expected: float) -> None:
    """wrap_angle maps into (-pi, pi], -pi going to +pi."""
    assert wrap_angle(a) == pytest.approx(expected)
    assert float(wrap_angles(np.array([a]))[0]) == pytest.approx(expected)


def test_angle_diff_shortest() -> None:
    """angle_diff is the short way round across the +-pi seam."""
    assert angle_diff(math.radians(170), math.radians(-170)) == pytest.approx(math.radians(-20))
    assert angle_diff(math.radians(-170), math.radians(170)) == pytest.approx(math.radians(20))


def test_compose_inverse_roundtrip() -> None:
    """p * p^-1 is the identity and between() undoes compose()."""
    p, q = Pose2D(1.0, 2.0, 0.5), Pose2D(0.3, -0.2, 2.0)
    e = pose2d_compose(p, pose2d_inverse(p))
    assert (e.x, e.y, e.theta) == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
    b = pose2d_between(p, pose2d_compose(p, q))
    assert (b.x, b.y, b.theta) == pytest.approx((q.x, q.y, q.theta))


def test_to_world_camera_offset() -> None:
    """The camera 0.118 m behind a robot facing +y sits at y - 0.118."""
    pose = Pose2D(1.0, 1.0, math.pi / 2)
    assert to_world(pose, -0.118, 0.0) == pytest.approx((1.0, 1.0 - 0.118))
    assert to_local(pose, *to_world(pose, 0.3, 0.4)) == pytest.approx((0.3, 0.4))
    arr = to_world_array(pose, np.array([[-0.118, 0.0], [0.0, 1.0]]))
    assert arr == pytest.approx(np.array([[1.0, 0.882], [0.0, 1.0]]))


@pytest.mark.parametrize(
    ("a", "expected"),
    [
        (0.0, 0.0),
        (math.pi, -math.pi),
        (-math.pi, -math.pi),
        (3 * math.pi, -math.pi),
        (7.0, 7.0 - 2 * math.pi),
        (-7.0, -7.0 + 2 * math.pi),
    ],
)
def test_wrap_angle_lower_is_half_open_at_minus_pi(a, expected):
    """wrap_angle_lower maps into [-pi, pi): +pi comes out as -pi."""
    assert wrap_angle_lower(a) == pytest.approx(expected, abs=1e-12)
    assert -math.pi <= wrap_angle_lower(a) < math.pi


def test_wrap_angle_lower_agrees_with_wrap_angle_off_the_seam():
    """Away from +-pi both wraps give the same bits."""
    for a in np.linspace(-20.0, 20.0, 4001):
        if abs(abs(wrap_angle(float(a))) - math.pi) > 1e-9:
            assert wrap_angle_lower(float(a)) == wrap_angle(float(a))
