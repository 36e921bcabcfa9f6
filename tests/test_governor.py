"""Speed governor: the contest's speed zones (free, near by scan or map, contact) and their caps."""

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
W_MAX = 0.99 * LIM.max_angular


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
    """Commands are capped at 0.99 of each free-zone cap with their signs kept; small ones
    pass."""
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
    spin_arc = SpeedGovernor(LIM).limit(Twist.from_vw(2.0, 5.0), None, None, ORIGIN, CAM)
    assert spin_arc.w == pytest.approx(W_MAX) and spin_arc.v == pytest.approx(W_MAX * 0.4)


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


def test_the_occupied_cut_off_is_the_mappers_threshold():
    """A run mapping with occupied_threshold 0.8 slows for a cell of value 80, not 79; the
    rear guard reads the same cut-off."""
    gov = SpeedGovernor(LIM, occupied_threshold=0.8)
    gov.limit(Twist.from_vw(0.2, 0.0), None, make_grid([(40, 48, 79)]), ORIGIN, CAM)
    assert not gov.near_obstacle
    gov.limit(Twist.from_vw(0.2, 0.0), None, make_grid([(40, 48, 80)]), ORIGIN, CAM)
    assert gov.near_obstacle
    gov = SpeedGovernor(LIM, control_period=0.1, occupied_threshold=0.8)
    assert gov.reverse_speed(wall_behind(-0.2, value=79), ORIGIN) == math.inf
    assert math.isfinite(gov.reverse_speed(wall_behind(-0.2, value=80), ORIGIN))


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


def test_contact_zone_caps_both_axes():
    """While in contact speeds are capped at contact_linear / contact_angular; free space
    keeps the full caps."""
    gov = SpeedGovernor(LIM)
    free = gov.limit(Twist.from_vw(-0.25, 0.0), None, None, ORIGIN, CAM)
    assert free.v == pytest.approx(-V_FAST) and gov.zone == "free"
    held = gov.limit(Twist.from_vw(-0.25, 0.0), None, None, ORIGIN, CAM, in_contact=True)
    assert held.v == pytest.approx(-0.99 * LIM.contact_linear) and gov.zone == "contact"
    turn = gov.limit(Twist.from_vw(0.0, -0.5), None, None, ORIGIN, CAM, in_contact=True)
    assert turn.w == pytest.approx(-0.99 * LIM.contact_angular)


@pytest.mark.parametrize(
    "zone,v,w",
    [
        ("free", 0.99 * 0.25, 0.99 * math.pi / 6),
        ("near", 0.99 * 0.1, 0.99 * math.pi / 6),
        ("contact", 0.99 * 0.08, 0.99 * 0.42),
    ],
)
def test_zone_caps_table(zone, v, w):
    """Each zone's caps, margin included; turns in place keep pi/6 near obstacles."""
    assert SpeedGovernor(LIM).zone_caps(zone) == pytest.approx((v, w))


def test_unknown_zone_name_is_an_error():
    """A zone name that does not exist is refused, not treated as free space."""
    with pytest.raises(ValueError, match="speed zone"):
        SpeedGovernor(LIM).zone_caps("fast")


def test_entering_the_slow_zone_brakes_at_once():
    """With the smoother on, a return that makes the zone 'near' cuts v to the slow cap in
    the same tick (zones are hard caps, not smoothed)."""
    gov = SpeedGovernor(LIM, control_period=0.1)
    for _ in range(10):
        gov.limit(Twist.from_vw(0.25, 0.0), None, None, ORIGIN, CAM)
    out = gov.limit(Twist.from_vw(0.25, 0.0), scan_with_return(0.55, 0.0), None, ORIGIN, CAM)
    assert gov.near_obstacle and out.v == pytest.approx(V_SLOW)


def test_speed_ups_are_ramped_in_the_run_loop_setting():
    """With the run loop's control period the linear command rises by linear_accel x 0.1 s
    per call; without a period (tools, tests) it is only capped."""
    gov = SpeedGovernor(LIM, control_period=0.1)
    seen = [gov.limit(Twist.from_vw(0.25, 0.0), None, None, ORIGIN, CAM).v for _ in range(7)]
    step = LIM.linear_accel * 0.1
    assert seen[:4] == pytest.approx([step, 2 * step, 3 * step, 4 * step])
    assert seen[-1] == pytest.approx(V_FAST)
    brake = LIM.linear_decel * 0.1  # [m/s] the largest fall per call
    slower = [gov.limit(Twist.from_vw(0.02, 0.0), None, None, ORIGIN, CAM).v for _ in range(2)]
    assert slower == pytest.approx([max(V_FAST - brake, 0.02), 0.02])
    out = SpeedGovernor(LIM).limit(Twist.from_vw(0.25, 0.0), None, None, ORIGIN, CAM)
    assert out.v == pytest.approx(V_FAST)


def test_hard_brake_into_a_turn_ramps_the_turn():
    """Stopping from 0.2 m/s into a full-rate turn in place: v falls by linear_decel x
    period per tick, the yaw rate rises by angular_accel x period per tick instead of
    jumping to the cap."""
    lim = LimitsConfig(angular_accel=1.0)  # [rad/s^2] a ramp of several ticks to the cap
    gov = SpeedGovernor(lim, control_period=0.1)
    for _ in range(10):
        gov.limit(Twist.from_vw(0.2, -0.09), None, None, ORIGIN, CAM)
    rates = []
    for k in range(8):
        out = gov.limit(Twist.from_vw(0.0, -0.5), None, None, ORIGIN, CAM)
        assert out.v == pytest.approx(max(0.2 - (k + 1) * lim.linear_decel * 0.1, 0.0))
        rates.append(out.w)
    step = lim.angular_accel * 0.1
    assert rates[:3] == pytest.approx([-0.09 - step, -0.09 - 2 * step, -0.09 - 3 * step])
    assert rates[-1] == pytest.approx(-0.5)


def wall_cells(col: int, value: int = 100) -> list[tuple[int, int, int]]:
    """A wall one cell thick along grid column ``col`` (x = -2 + 0.05 col .. + 0.05 m)."""
    return [(r, col, value) for r in range(80)]


def wall_behind(face_x: float, value: int = 100) -> OccupancyGrid:
    """A wall one cell thick along a grid column whose face towards +x is at ``face_x`` [m]
    (a multiple of the 5 cm cell)."""
    col = int(round((face_x + 2.0) / 0.05)) - 1
    return make_grid([(r, col, value) for r in range(80)])


@pytest.mark.parametrize("gap", [0.0, 0.008, 0.02])
def test_reversing_speed_closes_at_most_the_gap_to_a_mapped_wall_behind(gap: float) -> None:
    """A wall straight behind, ``gap`` [m] from the rear edge to its cells: reversing may
    close the gap plus half a cell (where the face may lie) within one control period, no
    more (cells a little off straight back close slower, hence the 1 %); a wall the fastest
    reversal cannot reach in a period leaves it free."""
    gov = SpeedGovernor(LIM, control_period=0.1)
    pose = Pose2D(-0.2 + LIM.robot_radius + gap, 0.0, 0.0)
    expected = (gap + 0.025) / 0.1  # [m/s]
    assert gov.reverse_speed(wall_behind(-0.2), pose) == pytest.approx(expected, rel=0.01)
    far = wall_behind(-0.5)
    assert gov.reverse_speed(far, ORIGIN) == math.inf


def test_a_reversal_into_a_touching_wall_behind_is_stopped_and_driving_off_is_not() -> None:
    """The rear edge past a mapped wall's face (no bumper there): a reversal is cut to zero;
    driving forward or turning in place is left as asked."""
    gov = SpeedGovernor(LIM, control_period=0.1)
    grid = wall_behind(-0.15)
    pose = Pose2D(-0.15 + LIM.robot_radius - 0.03, 0.0, 0.0)  # the edge 3 cm into the cells
    assert gov.reverse_speed(grid, pose) == 0.0
    out = gov.limit(Twist.from_vw(-0.05, 0.2), None, grid, pose, CAM)
    assert out.v == 0.0 and out.w > 0.0
    gov = SpeedGovernor(LIM, control_period=0.1)
    assert gov.limit(Twist.from_vw(0.05, 0.0), None, grid, pose, CAM).v == pytest.approx(0.05)


def test_reversing_past_a_wall_beside_or_into_unknown_is_not_limited() -> None:
    """Cells beside the base (a door's jambs) are not closed on by a reversal, and unknown
    cells behind are not obstacles to it."""
    gov = SpeedGovernor(LIM, control_period=0.1)
    row = int(round((2.0 + LIM.robot_radius + 0.01) / 0.05))  # y = +0.2 .. 0.25: beside
    beside = make_grid([(row, c, 100) for c in range(30, 50)])
    assert gov.reverse_speed(beside, ORIGIN) > LIM.max_linear
    unknown = wall_behind(-0.2, value=-1)
    assert gov.reverse_speed(unknown, ORIGIN) == math.inf
    assert SpeedGovernor(LIM).reverse_speed(beside, ORIGIN) == math.inf  # no period: no limit
