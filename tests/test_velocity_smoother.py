"""Velocity smoother: per-axis caps, acceleration and deceleration limits, deadband; and the
governor's zones holding on ground truth against a strategy that always asks for too much."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tb_explore.config import Config, LimitsConfig
from tb_explore.control.governor import AxisLimits, VelocitySmoother
from tb_explore.msgs import Pose2D, Twist

LIN = AxisLimits(accel=0.5, decel=2.5)  # [m/s^2]
ANG = AxisLimits(accel=1.0, decel=3.2)  # [rad/s^2]
DT = 0.1  # [s]
VMAX, WMAX = 0.25, 0.5  # [m/s], [rad/s]


def smoother(lin: AxisLimits = LIN, ang: AxisLimits = ANG, period: float | None = DT):
    """A smoother with the given limits."""
    return VelocitySmoother(lin, ang, period)


def steady(sm: VelocitySmoother, v: float, w: float, ticks: int = 30) -> tuple[float, float]:
    """Feed one command until the output settles; the last output."""
    out = (0.0, 0.0)
    for _ in range(ticks):
        out = sm.apply(v, w, VMAX, WMAX)
    return out


def test_caps_scale_both_axes_by_one_factor():
    """Without a period only the caps act: one factor on both axes, signs kept."""
    sm = smoother(period=None)
    v, w = sm.apply(2.0, -5.0, VMAX, WMAX)
    assert w == pytest.approx(-WMAX) and v == pytest.approx(0.2)
    assert sm.apply(0.1, 0.2, VMAX, WMAX) == pytest.approx((0.1, 0.2))
    assert sm.apply(-1.0, 0.0, VMAX, WMAX) == pytest.approx((-VMAX, 0.0))


def test_linear_speed_up_ramps_at_the_accel_limit():
    """From rest v rises by accel x period per call up to the cap."""
    sm = smoother()
    seen = [sm.apply(1.0, 0.0, VMAX, WMAX)[0] for _ in range(7)]
    assert seen == pytest.approx([0.05, 0.10, 0.15, 0.20, 0.25, 0.25, 0.25])


def test_turn_in_place_ramps_at_the_angular_accel_limit():
    """From rest w rises by 0.1 rad/s per 0.1 s call up to the cap."""
    sm = smoother()
    seen = [sm.apply(0.0, -3.0, VMAX, WMAX)[1] for _ in range(6)]
    assert seen == pytest.approx([-0.1, -0.2, -0.3, -0.4, -0.5, -0.5])


def test_an_arc_from_rest_keeps_its_curvature():
    """The axis nearest its limit sets one factor for both: the arc is the one asked for."""
    sm = smoother()
    for _ in range(8):
        v, w = sm.apply(0.2, 0.4, VMAX, WMAX)
        assert w == pytest.approx(2.0 * v)
    assert (v, w) == pytest.approx((0.2, 0.4))


def test_a_commanded_stop_brakes_at_the_decel_limit():
    """A stop or slow-down falls by at most decel x period per call (nav2's smoother):
    with 0.1 m/s^2 and 0.1 rad/s^2 a stop from (0.25, 0.3) gives (0.24, 0.29)."""
    sm = smoother(lin=AxisLimits(0.5, 0.1), ang=AxisLimits(1.0, 0.1))
    steady(sm, 0.25, 0.3)
    assert sm.apply(0.0, 0.0, VMAX, WMAX) == pytest.approx((0.24, 0.29))
    assert sm.apply(0.05, 0.06, VMAX, WMAX) == pytest.approx((0.23, 0.28))


def test_a_turn_stops_over_two_calls_with_the_default_limits():
    """Turning at 0.5 rad/s while driving at 0.2 m/s, then a stop: v (2.5 m/s^2) is at rest in
    one call, w (3.2 rad/s^2) falls to 0.18 rad/s, then to rest."""
    sm = smoother()
    steady(sm, 0.2, 0.5)
    assert sm.apply(0.0, 0.0, VMAX, WMAX) == pytest.approx((0.0, 0.18))
    assert sm.apply(0.0, 0.0, VMAX, WMAX) == (0.0, 0.0)


def test_a_slower_zone_brakes_at_once():
    """The zone's cap bounds the braking floor: entering the 0.1 m/s zone at 0.25 m/s gives
    0.1 m/s in the same call, whatever the deceleration limit."""
    sm = smoother(lin=AxisLimits(0.5, 0.1))
    steady(sm, 0.25, 0.0)
    assert sm.apply(0.25, 0.0, 0.1, WMAX) == pytest.approx((0.1, 0.0))
    assert sm.apply(0.0, 0.0, 0.1, WMAX) == pytest.approx((0.09, 0.0))


def test_hard_brake_into_a_turn_stops_then_ramps_the_turn():
    """Driving at 0.2 m/s with a slight turn, then a full-rate turn in place: v stops at once
    and w climbs from where it was by the angular accel limit."""
    sm = smoother()
    steady(sm, 0.2, 0.09)
    seen = [sm.apply(0.0, 0.5, VMAX, WMAX) for _ in range(5)]
    assert [v for v, _ in seen] == [0.0] * 5
    assert [w for _, w in seen] == pytest.approx([0.19, 0.29, 0.39, 0.49, 0.5])


def test_reversal_brakes_then_starts_the_new_direction_from_rest():
    """A reversal brakes in the old direction at the decel limit; once at rest the new side
    ramps from zero: 0.2 m/s brakes to rest in one call, 0.5 rad/s needs two."""
    sm = smoother()
    steady(sm, 0.2, 0.0)
    assert sm.apply(-0.2, 0.0, VMAX, WMAX) == pytest.approx((-0.05, 0.0))
    steady(sm, 0.0, 0.5)
    assert sm.apply(0.0, -0.5, VMAX, WMAX) == pytest.approx((0.0, 0.18))
    assert sm.apply(0.0, -0.5, VMAX, WMAX) == pytest.approx((0.0, -0.1))


def test_deceleration_limit_keeps_an_axis_the_common_factor_would_brake():
    """Spinning at 0.5 rad/s, then an arc (0.25, 0.1): v may only start at 0.05 m/s, which
    with the arc's curvature would cut w to 0.02; the angular decel limit (0.32 per call)
    keeps w at 0.18 instead; on the next call the arc (0.1, 0.04) is within the limits."""
    sm = smoother()
    steady(sm, 0.0, 0.5)
    assert sm.apply(0.25, 0.1, VMAX, WMAX) == pytest.approx((0.05, 0.18))
    assert sm.apply(0.25, 0.1, VMAX, WMAX) == pytest.approx((0.1, 0.04))
    fast_brake = smoother(ang=AxisLimits(1.0, 100.0))
    steady(fast_brake, 0.0, 0.5)
    assert fast_brake.apply(0.25, 0.1, VMAX, WMAX) == pytest.approx((0.05, 0.02))


def test_deadband_zeroes_small_outputs_without_stalling_the_ramp():
    """Outputs below the deadband are sent as zero; the ramp behind them goes on."""
    sm = smoother(lin=AxisLimits(0.1, 2.5, deadband=0.015))
    seen = [sm.apply(0.1, 0.0, VMAX, WMAX)[0] for _ in range(3)]
    assert seen == pytest.approx([0.0, 0.02, 0.03])
    assert sm.apply(0.005, 0.0, VMAX, WMAX)[0] == 0.0


def test_non_finite_command_stops():
    """A NaN or infinite command is a stop."""
    sm = smoother()
    steady(sm, 0.2, 0.0)
    assert sm.apply(math.nan, 0.1, VMAX, WMAX) == (0.0, 0.0)
    assert sm.apply(0.1, math.inf, VMAX, WMAX) == (0.0, 0.0)


def test_reset_and_from_limits():
    """``reset`` sets where the next change is measured from; ``from_limits`` reads the
    config's linear_* / angular_* keys."""
    sm = VelocitySmoother.from_limits(LimitsConfig(), DT)
    assert sm.linear.accel == LimitsConfig().linear_accel
    assert sm.angular.decel == LimitsConfig().angular_decel
    sm.reset(0.2, 0.0)
    assert sm.last == (0.2, 0.0)
    assert sm.apply(0.25, 0.0, VMAX, WMAX) == pytest.approx((0.25, 0.0))


def test_random_commands_keep_every_invariant():
    """Random commands and caps: never above the caps; each rise within accel x period; each
    fall within decel x period unless the cap forces more; the output's sign is the
    command's, or the last output's while an axis brakes for a stop or reversal."""
    rng = np.random.default_rng(3)
    sm = smoother(lin=AxisLimits(0.5, 0.8), ang=AxisLimits(1.0, 1.5))
    last = (0.0, 0.0)
    for _ in range(3000):
        v, w = rng.choice([-3.0, -0.1, 0.0, 0.05, 0.3, 3.0]), rng.choice([-6.0, -0.2, 0, 0.4, 6])
        vmax, wmax = rng.choice([0.08, 0.1, 0.25]), rng.choice([0.42, 0.52])
        out = sm.apply(v, w, vmax, wmax)
        axes = (sm.linear, sm.angular)
        for o, c, u, cap, lim in zip(out, (v, w), last, (vmax, wmax), axes, strict=True):
            assert abs(o) <= cap + 1e-12
            if o != 0.0 and o * c <= 0.0:  # still braking in the old direction
                assert o * u > 0.0 and abs(o) < abs(u)
            rise = abs(o) - (abs(u) if o * u > 0 else 0.0)
            assert rise <= lim.accel * DT + 1e-12
            fall = abs(u) - (abs(o) if o * u > 0 else 0.0)
            if fall > lim.decel * DT + 1e-12:  # braking harder only down to the cap
                assert abs(o) == pytest.approx(cap)
        last = out


class AlwaysTooFast:
    """A user strategy asking for 2 m/s and 5 rad/s all the time, flipping the signs."""

    def __init__(self, ctx: object) -> None:
        self.ticks = 0
        self.state = "too_fast"

    def step(self, obs: object) -> Twist:
        """2 m/s and 5 rad/s with the linear sign flipped every 3.7 s, angular every 2.3 s."""
        self.ticks += 1
        v = 2.0 if (self.ticks // 37) % 2 == 0 else -2.0
        w = 5.0 if (self.ticks // 23) % 2 == 0 else -5.0
        if (self.ticks // 50) % 3 == 2:
            v = 0.0  # turns in place too
        return Twist.from_vw(v, w)


@pytest.mark.slow
@pytest.mark.parametrize("world", ["practice", "maze"])
def test_speed_zones_hold_on_ground_truth_for_a_greedy_strategy(world):
    """However fast a strategy asks to go, the true speeds stay within the contest's caps
    (+2%): 0.25 m/s, 0.1 m/s with the edge within 0.25 m of a tall obstacle, pi/6 rad/s
    away from contacts."""
    from tb_explore.sim.simulation import Simulation
    from tb_explore.trial.loop import run_contest
    from tb_explore.world.sdf import load_world

    cfg = Config()
    w = load_world(world)
    start = w.start or Pose2D()
    with Simulation(w, cfg, start=start) as sim:
        rec = run_contest(sim, w, cfg, AlwaysTooFast, 0, start, 240.0)
    assert rec.max_v <= 0.25 * 1.02
    assert rec.max_v_free <= 0.25 * 1.02
    assert rec.max_w_free <= math.pi / 6 * 1.02
    assert rec.max_v_near <= 0.1 * 1.02
    assert rec.max_v_near > 0.05, "never near an obstacle: the test proves nothing"
