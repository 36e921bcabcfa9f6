"""Speed governor: the contest caps, the slow zone from scan returns and from the map."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tb_explore.config import LimitsConfig
from tb_explore.control.governor import SpeedGovernor
from tb_explore.msgs import Header, LaserScan, MapMetaData, OccupancyGrid, Pose2D, Twist

LIM = LimitsConfig()
CAM = Pose2D(-0.118, 0.0, 0.0)
ORIGIN = Pose2D()
V_FAST = 0.99 * LIM.max_linear
V_SLOW = 0.99 * LIM.slow_linear
W_MAX = LIM.angular_margin * LIM.max_angular  # the yaw-rate margin is the tighter one


def make_scan(ranges: np.ndarray) -> LaserScan:
    """A 640-beam scan with the TurtleBot's depthimage_to_laserscan geometry."""
    return LaserScan(
        header=Header(0.0, "camera_depth_frame"),
        angle_min=-0.521567,
        angle_max=0.524275,
        angle_increment=0.00163668,
        time_increment=0.0,
        scan_time=0.1,
        range_min=0.45,
        range_max=10.0,
        ranges=np.asarray(ranges, dtype=np.float32),
    )


def scan_with_return(r: float, angle: float) -> LaserScan:
    """NaN everywhere except one beam at ``angle`` [rad] with range ``r`` [m]."""
    ranges = np.full(640, np.nan)
    i = int(round((angle + 0.521567) / 0.00163668))
    ranges[i] = r
    return make_scan(ranges)


GRID_ORIGIN = Pose2D(-2.0, -2.0, 0.0)  # world pose of cell (0, 0)'s lower-left corner


def make_grid(cells: list[tuple[int, int, int]], origin: Pose2D = GRID_ORIGIN) -> OccupancyGrid:
    """An 80 x 80 grid of 5 cm cells, free except (row, col, value) entries."""
    data = np.zeros((80, 80), dtype=np.int8)
    for r, c, v in cells:
        data[r, c] = v
    return OccupancyGrid(Header(0.0, "odom"), MapMetaData(0.05, 80, 80, origin), data)


@pytest.mark.parametrize(
    "v,w,ev,ew",
    [
        (1.0, 0.0, V_FAST, 0.0),
        (-1.0, 0.0, -V_FAST, 0.0),
        (0.0, 2.0, 0.0, W_MAX),
        (0.0, -2.0, 0.0, -W_MAX),
        (0.1, 0.2, 0.1, 0.2),  # inside the caps: untouched
        (0.0, 0.0, 0.0, 0.0),
    ],
)
def test_caps_keep_sign_and_never_increase(v, w, ev, ew):
    """Commands are capped inside the limits (0.99 x v, angular_margin x w) with their signs
    kept; small ones pass."""
    gov = SpeedGovernor(LIM)
    out = gov.limit(Twist.from_vw(v, w), None, None, ORIGIN, CAM)
    assert out.v == pytest.approx(ev) and out.w == pytest.approx(ew)
    assert abs(out.v) <= abs(v) and abs(out.w) <= abs(w)
    assert not gov.near_obstacle


def test_curvature_is_kept_when_scaling():
    """Both axes are scaled by one factor so the commanded arc stays the same."""
    out = SpeedGovernor(LIM).limit(Twist.from_vw(0.5, -0.4), None, None, ORIGIN, CAM)
    assert out.v == pytest.approx(V_FAST)
    assert out.w / out.v == pytest.approx(-0.4 / 0.5)
    free = SpeedGovernor(LIM, keep_curvature=False).limit(
        Twist.from_vw(0.5, -0.4), None, None, ORIGIN, CAM
    )
    assert free.v == pytest.approx(V_FAST) and free.w == pytest.approx(-0.4)


@pytest.mark.parametrize(
    "r,near",
    [
        (0.59, True),  # centre 0.472 -> edge 0.294
        (0.61, False),  # centre 0.492 -> edge 0.314
        (3.0, False),
    ],
)
def test_slow_near_a_scan_return_straight_ahead(r, near):
    """A return is moved to the robot centre through the camera offset before comparing."""
    gov = SpeedGovernor(LIM)
    out = gov.limit(Twist.from_vw(0.25, 0.0), scan_with_return(r, 0.0), None, ORIGIN, CAM)
    assert gov.near_obstacle is near
    assert out.v == pytest.approx(V_SLOW if near else V_FAST)
    assert gov.clearance == pytest.approx(r - 0.118 - 0.178, abs=1e-4)


def test_side_return_uses_beam_geometry():
    """A return at 30 deg is measured from the centre: |(-0.118,0) + r(cos, sin)| - radius."""
    r, a = 0.6, math.radians(28.0)
    gov = SpeedGovernor(LIM)
    gov.limit(Twist.from_vw(0.2, 0.0), scan_with_return(r, a), None, ORIGIN, CAM)
    idx = int(round((a + 0.521567) / 0.00163668))
    beam = -0.521567 + idx * 0.00163668
    expected = math.hypot(-0.118 + r * math.cos(beam), r * math.sin(beam)) - 0.178
    assert gov.clearance == pytest.approx(expected, abs=1e-5)


def test_nan_only_scan_is_not_near():
    """Invalid beams (NaN) carry no obstacle for the governor; the map covers the dead zone."""
    gov = SpeedGovernor(LIM)
    out = gov.limit(Twist.from_vw(0.25, 0.0), make_scan(np.full(640, np.nan)), None, ORIGIN, CAM)
    assert not gov.near_obstacle and out.v == pytest.approx(V_FAST)


# Robot at the world origin = cell (40, 40)'s lower-left corner with origin (-2, -2).
@pytest.mark.parametrize(
    "row,col,value,near",
    [
        (40, 48, 100, True),  # cell spans x 0.40..0.45: nearest point 0.40 -> edge 0.222
        (40, 49, 100, True),  # 0.45 -> 0.272
        (40, 50, 100, False),  # 0.50 -> 0.322
        (40, 48, 64, False),  # below the occupied threshold
        (40, 48, 65, True),
        (40, 48, -1, True),  # unknown: an obstacle may hide there
        (40, 50, -1, False),
        (30, 30, 100, False),  # diagonal: nearest corner (-0.45, -0.45) -> 0.458
    ],
)
def test_slow_near_an_occupied_cell(row, col, value, near):
    """An occupied cell whose nearest point is within radius + slow_down of the centre slows."""
    gov = SpeedGovernor(LIM)
    out = gov.limit(Twist.from_vw(-0.25, 0.3), None, make_grid([(row, col, value)]), ORIGIN, CAM)
    assert gov.near_obstacle is near
    assert out.v == pytest.approx(-V_SLOW if near else -V_FAST, rel=1e-9)
    assert out.v < 0 and out.w > 0


def test_unknown_cells_slow_only_when_asked():
    """With ``unknown_slows`` off an unknown cell next to the robot is clear space."""
    from dataclasses import replace

    gov = SpeedGovernor(replace(LIM, unknown_slows=False))
    out = gov.limit(Twist.from_vw(0.25, 0.0), None, make_grid([(40, 48, -1)]), ORIGIN, CAM)
    assert not gov.near_obstacle and out.v == pytest.approx(V_FAST)


def test_diagonal_cell_within_reach_slows():
    """A cell whose corner is 0.25 m away diagonally counts (nearest point, not centre)."""
    gov = SpeedGovernor(LIM)
    # cell (35, 35) spans -0.25..-0.20 in x and y: nearest corner (-0.2, -0.2), 0.283 m
    gov.limit(Twist.from_vw(0.2, 0.0), None, make_grid([(35, 35, 100)]), ORIGIN, CAM)
    assert gov.near_obstacle
    assert gov.clearance == pytest.approx(math.hypot(0.2, 0.2) - 0.178, abs=1e-9)


def test_robot_at_or_outside_the_grid_edge():
    """The look-up window is clipped to the grid; a robot off the map sees no cells."""
    grid = make_grid([(0, 0, 100)])
    gov = SpeedGovernor(LIM)
    gov.limit(Twist.from_vw(0.2, 0.0), None, grid, Pose2D(-1.9, -1.9, 0.0), CAM)
    assert gov.near_obstacle
    gov.limit(Twist.from_vw(0.2, 0.0), None, grid, Pose2D(-5.0, -5.0, 0.0), CAM)
    assert not gov.near_obstacle


def test_far_occupied_cells_are_ignored():
    """Occupied cells beyond the window (a wall 1 m away) do not slow the robot."""
    cells = [(r, 60, 100) for r in range(80)]  # x = 1.0 m
    gov = SpeedGovernor(LIM)
    out = gov.limit(Twist.from_vw(0.25, 0.0), None, make_grid(cells), ORIGIN, CAM)
    assert not gov.near_obstacle and out.v == pytest.approx(V_FAST)


def test_non_finite_command_stops():
    """A NaN command is replaced by a stop rather than passed on."""
    out = SpeedGovernor(LIM).limit(Twist.from_vw(math.nan, 0.1), None, None, ORIGIN, CAM)
    assert out.v == 0.0 and out.w == 0.0


def test_contact_caps_speed_below_the_slow_limit():
    """While a bumper is pressed speeds are capped at contact_linear / contact_angular."""
    gov = SpeedGovernor(LimitsConfig())
    free = gov.limit(Twist.from_vw(-0.25, 0.0), None, None, Pose2D(), CAM)
    held = gov.limit(Twist.from_vw(-0.25, 0.0), None, None, Pose2D(), CAM, in_contact=True)
    assert free.v == pytest.approx(-0.25 * 0.99)
    assert held.v == pytest.approx(-0.08 * 0.99)
    turn = gov.limit(Twist.from_vw(0.0, -0.5), None, None, Pose2D(), CAM, in_contact=True)
    assert turn.w == pytest.approx(-0.42 * 0.99)


def ramped(period: float = 0.1) -> SpeedGovernor:
    """A governor that ramps speed-ups at LIM.linear_accel (0.5 m/s^2) over 0.1 s ticks."""
    return SpeedGovernor(LIM, control_period=period)


def test_speed_ups_are_ramped_and_slowing_down_is_immediate():
    """From rest the linear command grows by linear_accel x period per call up to the cap;
    a lower command passes at once."""
    gov = ramped()
    step = LIM.linear_accel * 0.1
    seen = [gov.limit(Twist.from_vw(0.25, 0.0), None, None, ORIGIN, CAM).v for _ in range(7)]
    assert seen[:4] == pytest.approx([step, 2 * step, 3 * step, 4 * step])
    assert seen[-1] == pytest.approx(V_FAST)
    assert gov.limit(Twist.from_vw(0.02, 0.0), None, None, ORIGIN, CAM).v == pytest.approx(0.02)


def test_ramp_keeps_the_arc_and_leaves_turns_in_place_alone():
    """A ramped arc keeps its curvature; a turn in place is not delayed."""
    gov = ramped()
    out = gov.limit(Twist.from_vw(0.2, 0.4), None, None, ORIGIN, CAM)
    assert out.v == pytest.approx(0.05) and out.w / out.v == pytest.approx(2.0)
    spin = ramped().limit(Twist.from_vw(0.0, 0.5), None, None, ORIGIN, CAM)
    assert spin.w == pytest.approx(W_MAX)


def test_reversal_stops_for_one_tick_first():
    """Going from reverse to forward, the first command is a stop, then the ramp."""
    gov = ramped()
    for _ in range(5):
        gov.limit(Twist.from_vw(-0.1, 0.0), None, None, ORIGIN, CAM)
    first = gov.limit(Twist.from_vw(0.1, 0.0), None, None, ORIGIN, CAM)
    second = gov.limit(Twist.from_vw(0.1, 0.0), None, None, ORIGIN, CAM)
    assert first.v == 0.0
    assert second.v == pytest.approx(LIM.linear_accel * 0.1)


def test_no_ramp_without_a_control_period():
    """Without a control period (tools, tests) commands are only capped."""
    out = SpeedGovernor(LIM).limit(Twist.from_vw(0.25, 0.0), None, None, ORIGIN, CAM)
    assert out.v == pytest.approx(V_FAST)


def test_arcs_near_an_obstacle_turn_slower_turns_in_place_do_not():
    """Within the slow zone an arc's yaw rate is capped at near_arc_angular (its curvature
    kept); a turn in place keeps the full rate; far from obstacles arcs keep it too."""
    near = scan_with_return(0.55, 0.0)
    gov = SpeedGovernor(LIM)
    arc = gov.limit(Twist.from_vw(0.1, -0.5), near, None, ORIGIN, CAM)
    assert gov.near_obstacle
    assert arc.w == pytest.approx(-0.99 * LIM.near_arc_angular)
    assert arc.w / arc.v == pytest.approx(-5.0)
    spin = gov.limit(Twist.from_vw(0.0, -0.5), near, None, ORIGIN, CAM)
    assert spin.w == pytest.approx(-W_MAX)
    free = gov.limit(Twist.from_vw(0.1, -0.5), None, None, ORIGIN, CAM)
    assert free.w == pytest.approx(-W_MAX)


def test_hard_brake_holds_the_yaw_rate_for_a_tick():
    """Stopping from 0.2 m/s into a full-rate turn: the turn waits one tick at the last
    yaw rate (the base pitches and slips), then goes ahead; a gentle slow-down does not."""
    gov = SpeedGovernor(LIM, control_period=0.1)
    for _ in range(10):
        gov.limit(Twist.from_vw(0.2, -0.09), None, None, ORIGIN, CAM)
    out = gov.limit(Twist.from_vw(0.0, -0.5), None, None, ORIGIN, CAM)
    assert out.v == 0.0 and out.w == pytest.approx(-0.09)
    out = gov.limit(Twist.from_vw(0.0, -0.5), None, None, ORIGIN, CAM)
    assert out.w == pytest.approx(-LIM.angular_margin * LIM.max_angular)
    gov.limit(Twist.from_vw(0.15, 0.0), None, None, ORIGIN, CAM)
    out = gov.limit(Twist.from_vw(0.1, 0.4), None, None, ORIGIN, CAM)
    assert out.w == pytest.approx(0.4)
