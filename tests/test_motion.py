"""Motion library: closed-loop travel and heading on odometry (kinematic fake at 10 Hz)."""

from __future__ import annotations

import math

import pytest

from tb_explore.control.motion import Motion
from tb_explore.core.geometry import wrap_angle
from tb_explore.msgs import Odometry, Pose2D, Twist

DT = 0.1  # [s]


class FakeBase:
    """Unicycle integrating each command over one tick; ``gain`` < 1 models lagging wheels."""

    def __init__(self, x: float = 0.0, y: float = 0.0, yaw: float = 0.0, gain: float = 1.0):
        self.x, self.y, self.yaw, self.gain = x, y, yaw, gain
        self.path = 0.0  # [m] signed distance driven along the heading
        self.turned = 0.0  # [rad] signed, unwrapped

    def odom(self) -> Odometry:
        return Odometry(pose=Pose2D(self.x, self.y, self.yaw).to_pose())

    def apply(self, cmd: Twist) -> None:
        v, w = cmd.v * self.gain, cmd.w * self.gain
        mid = self.yaw + 0.5 * w * DT
        self.x += v * DT * math.cos(mid)
        self.y += v * DT * math.sin(mid)
        self.yaw = wrap_angle(self.yaw + w * DT)
        self.path += v * DT
        self.turned += w * DT


def run_travel(motion, base, args, max_ticks=2000):
    """Call travel until done; returns the commands sent."""
    cmds = []
    for _ in range(max_ticks):
        cmd, done = motion.travel(*args, base.odom())
        if done:
            return cmds
        cmds.append(cmd)
        base.apply(cmd)
    raise AssertionError("motion never finished")


@pytest.mark.parametrize("dist,speed", [(1.0, 0.25), (0.33, 0.25), (0.1, -0.25), (0.75, 0.1)])
def test_travel_distance_is_accurate_and_never_faster_than_requested(dist, speed):
    """The base drives |dist| in the sign of speed, to within a millimetre, at <= |speed|."""
    base, m = FakeBase(yaw=0.7), Motion(dt=DT)
    cmds = run_travel(m, base, (dist, speed, 0.0, 0.0))
    assert base.path == pytest.approx(math.copysign(dist, speed), abs=1.5e-3)
    assert all(abs(c.v) <= abs(speed) + 1e-12 and c.w == 0.0 for c in cmds)
    assert all(math.copysign(1, c.v) == math.copysign(1, speed) for c in cmds)
    assert len(cmds) == math.ceil(dist / abs(speed) / DT - 1e-9)


def test_seed_mode_overshoots_by_up_to_one_tick():
    """Without exact_stop the seed's overshoot (up to one tick at full speed) is kept."""
    base = FakeBase()
    run_travel(Motion(dt=DT, exact_stop=False), base, (0.33, 0.25, 0.0, 0.0))
    assert base.path == pytest.approx(0.35)  # 14 ticks of 2.5 cm


@pytest.mark.parametrize("rot,speed", [(math.pi / 2, math.pi / 6), (math.pi / 4, -math.pi / 6)])
def test_rotation_is_accurate_and_signed(rot, speed):
    """A rotation turns |rot| in the direction of speed's sign (CCW positive)."""
    base = FakeBase(yaw=3.0)  # crosses the +-pi wrap
    cmds = run_travel(Motion(dt=DT), base, (0.0, 0.0, rot, speed))
    assert base.turned == pytest.approx(math.copysign(rot, speed), abs=2.5e-3)
    assert all(abs(c.w) <= abs(speed) + 1e-12 and c.v == 0.0 for c in cmds)


def test_full_turn_is_counted_across_the_wrap():
    """A 2*pi rotation accumulates through the +-pi wrap instead of stopping early."""
    base = FakeBase(yaw=-3.0)
    run_travel(Motion(dt=DT), base, (0.0, 0.0, 2 * math.pi, math.pi / 6))
    assert base.turned == pytest.approx(2 * math.pi, abs=2.5e-3)


def test_axes_stop_independently():
    """A combined motion stops the shorter axis first and is done when both are reached."""
    base, m = FakeBase(), Motion(dt=DT)
    cmds = run_travel(m, base, (0.1, 0.25, 1.0, 0.5))
    assert base.path == pytest.approx(0.1, abs=1.5e-3)
    assert base.turned == pytest.approx(1.0, abs=2.5e-3)
    assert cmds[5].v == 0.0 and cmds[5].w == pytest.approx(0.5)


def test_lagging_base_still_reaches_the_amount():
    """Closed loop: a base doing only 90 % of each command still ends on the amount."""
    base = FakeBase(gain=0.9)
    run_travel(Motion(dt=DT), base, (0.5, 0.25, 0.0, 0.0))
    assert base.path == pytest.approx(0.5, abs=1.5e-3)


def test_same_arguments_keep_monitoring_and_reset_starts_anew():
    """Repeating the arguments after completion is not a new move; reset() makes it one."""
    base, m = FakeBase(), Motion(dt=DT)
    run_travel(m, base, (0.2, 0.25, 0.0, 0.0))
    cmd, done = m.travel(0.2, 0.25, 0.0, 0.0, base.odom())
    assert done and cmd.v == 0.0
    m.reset()
    cmd, done = m.travel(0.2, 0.25, 0.0, 0.0, base.odom())
    assert not done and cmd.v == pytest.approx(0.25)


def test_changed_arguments_start_a_new_motion():
    """New arguments abandon the current motion and start counting from the current pose."""
    base, m = FakeBase(), Motion(dt=DT)
    for _ in range(3):
        cmd, _ = m.travel(1.0, 0.25, 0.0, 0.0, base.odom())
        base.apply(cmd)
    cmds = run_travel(m, base, (0.2, 0.1, 0.0, 0.0))
    assert base.path == pytest.approx(0.075 + 0.2, abs=1.5e-3)
    assert len(cmds) == 20


def test_progress_is_signed():
    """Being pushed backwards adds to the remaining distance instead of counting as progress."""
    base, m = FakeBase(), Motion(dt=DT)
    m.travel(0.3, 0.25, 0.0, 0.0, base.odom())
    base.x -= 0.05  # shoved back 5 cm
    m.travel(0.3, 0.25, 0.0, 0.0, base.odom())
    assert m.remaining_distance == pytest.approx(0.35)


def test_null_and_speedless_motions_are_done_at_once():
    """Zero amounts (or zero speeds) finish immediately with a stop command."""
    base, m = FakeBase(), Motion(dt=DT)
    cmd, done = m.travel(0.0, 0.25, 0.0, 0.0, base.odom())
    assert done and cmd.v == 0.0 and cmd.w == 0.0
    cmd, done = m.travel(0.0, 0.0, 1.0, 0.0, base.odom())
    assert done and cmd.w == 0.0


@pytest.mark.parametrize(
    "start_deg,target_deg,expected_turn_deg",
    [(170, -170, 20), (-170, 170, -20), (10, 100, 90), (0, -135, -135), (-90, 90, 180)],
)
def test_set_heading_turns_the_shortest_way(start_deg, target_deg, expected_turn_deg):
    """set_heading takes the shortest rotation, across the +-pi wrap, and ends on the heading."""
    base, m = FakeBase(yaw=math.radians(start_deg)), Motion(dt=DT)
    target = math.radians(target_deg)
    first = None
    for _ in range(500):
        cmd, done = m.set_heading(target, math.pi / 6, base.odom())
        if done:
            break
        first = first or cmd
        base.apply(cmd)
    else:
        raise AssertionError("never aligned")
    assert base.turned == pytest.approx(math.radians(expected_turn_deg), abs=2.5e-3)
    assert wrap_angle(base.yaw - target) == pytest.approx(0.0, abs=2.5e-3)
    assert abs(first.w) == pytest.approx(math.pi / 6)


def test_set_heading_after_travel_is_a_new_motion():
    """A heading request right after a finished travel starts its own turn."""
    base, m = FakeBase(), Motion(dt=DT)
    run_travel(m, base, (0.0, 0.0, 0.5, 0.5))
    cmd, done = m.set_heading(0.0, 0.5, base.odom())
    assert not done and cmd.w < 0.0
