"""Wheel-encoder + gyro odometry tracks the true pose."""

from __future__ import annotations

import math

import pytest
from conftest import arena_world

from tb_explore.msgs import Pose2D, Twist


def odom_in_world(odom: Pose2D, start: Pose2D) -> Pose2D:
    """Odometry (which starts at zero) expressed in the world frame."""
    c, s = math.cos(start.theta), math.sin(start.theta)
    return Pose2D(
        start.x + c * odom.x - s * odom.y,
        start.y + s * odom.x + c * odom.y,
        start.theta + odom.theta,
    )


def run(sim, v: float, w: float, seconds: float) -> None:
    for _ in range(int(round(seconds * 10))):
        sim.apply(Twist.from_vw(v, w))
        sim.advance(0.1)


def test_odometry_starts_at_zero(make_sim) -> None:
    """At the start pose the odometry reads (0, 0, 0) in the odom frame."""
    sim = make_sim(arena_world(), start=Pose2D(1.0, -0.5, 0.7))
    odom = sim.sense().odom
    assert (odom.pose2d.x, odom.pose2d.y, odom.pose2d.theta) == pytest.approx((0, 0, 0))
    assert odom.header.frame_id == "odom" and odom.child_frame_id == "base_footprint"
    true = sim.true_pose()
    assert (true.x, true.y, true.theta) == pytest.approx((1.0, -0.5, 0.7), abs=1e-3)


def test_one_metre_square(make_sim) -> None:
    """A 1 m square at 0.25 m/s and pi/6 rad/s ends within 3 cm and 2 deg of the truth."""
    start = Pose2D(-0.5, -0.5, 0.3)
    sim = make_sim(arena_world(), start=start)
    for _ in range(4):
        run(sim, 0.25, 0.0, 4.0)
        run(sim, 0.0, math.pi / 6, 3.0)
    run(sim, 0.0, 0.0, 0.5)
    odom = odom_in_world(sim.sense().odom.pose2d, start)
    true = sim.true_pose()
    assert math.hypot(odom.x - true.x, odom.y - true.y) < 0.03
    dtheta = math.atan2(math.sin(odom.theta - true.theta), math.cos(odom.theta - true.theta))
    assert abs(math.degrees(dtheta)) < 2.0
    # and the robot really drove a square: back near its start
    assert math.hypot(true.x - start.x, true.y - start.y) < 0.15


def test_twist_matches_truth_and_command(make_sim) -> None:
    """While driving an arc the odometry twist and the true twist follow the command."""
    sim = make_sim(arena_world(), start=Pose2D(-1.0, -1.0, 0.0))
    run(sim, 0.2, 0.3, 2.0)
    odom = sim.sense().odom
    v, w = sim.true_twist()
    assert odom.twist.v == pytest.approx(0.2, abs=0.005)
    assert odom.twist.w == pytest.approx(0.3, abs=0.01)
    assert v == pytest.approx(0.2, abs=0.005) and w == pytest.approx(0.3, abs=0.01)
