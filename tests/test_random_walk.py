"""The seed's random-walk state machine, its helpers and the laser window (scripted 10 Hz runs)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from tb_explore.config import Config, LimitsConfig, RandomWalkConfig
from tb_explore.control.base import Observation
from tb_explore.control.laser import summarize_window, window_indices
from tb_explore.control.strategies.random_walk import (
    BUMPER,
    EXPLORE,
    SCAN,
    RandomWalk,
    centered_angle,
    weighted_choice,
)
from tb_explore.core.geometry import wrap_angle
from tb_explore.msgs import (
    Bumper,
    BumperEvent,
    BumperState,
    Header,
    LaserScan,
    Odometry,
    Pose2D,
    Twist,
)
from tb_explore.strategy import StrategyContext

DT = 0.1  # [s]
N_BEAMS = 640
ANGLE_MIN, ANGLE_MAX, INC = -0.521567, 0.524275, 0.00163668
FIXED_GAPS = [167, 190, 207, 222, 236, 249, 261, 272, 284, 295, 306, 316, 327, 338, 349, 360]
FIXED_GAPS += [371, 383, 396, 409, 424, 440, 460, 499]  # beams that never get a pixel
FRONT = 0.178 + 0.118  # [m] camera range -> distance from the front edge
LIM = LimitsConfig()
WINDOW = math.radians(10.0)


def make_scan(ranges) -> LaserScan:
    """A scan with the TurtleBot's depthimage_to_laserscan geometry (ranges[0] = right)."""
    return LaserScan(
        header=Header(0.0, "camera_depth_frame"),
        angle_min=ANGLE_MIN,
        angle_max=ANGLE_MAX,
        angle_increment=INC,
        time_increment=0.0,
        scan_time=0.1,
        range_min=0.45,
        range_max=10.0,
        ranges=np.asarray(ranges, dtype=np.float32),
    )


def constant(r: float):
    """A ranges function: every beam reads r (NaN allowed), with the fixed gaps."""

    def fn(yaw: float) -> np.ndarray:
        out = np.full(N_BEAMS, r, dtype=np.float64)
        out[FIXED_GAPS] = np.nan
        return out

    return fn


def by_heading(yaw: float) -> np.ndarray:
    """Free range [m] that depends on the world direction of each beam."""
    angles = yaw + ANGLE_MIN + INC * np.arange(N_BEAMS)
    return 2.2 + 1.2 * np.cos(angles - 1.0) + 0.4 * np.sin(3 * angles)


class Rig:
    """A kinematic base at 10 Hz feeding scripted observations to a strategy."""

    def __init__(self, strategy, ranges_fn, yaw: float = 0.0):
        self.s = strategy
        self.ranges_fn = ranges_fn  # yaw -> ranges, or None for "no scan yet"
        self.x = self.y = 0.0
        self.yaw = yaw
        self.path = 0.0  # [m] signed, along the heading
        self.turned = 0.0  # [rad] signed, unwrapped
        self.t = 0.0
        self.log: list[tuple[str, int, Twist]] = []

    def tick(self, events=()) -> Twist:
        scan = None
        if self.ranges_fn is not None:
            scan = make_scan(self.ranges_fn(self.yaw))
        odom = Odometry(pose=Pose2D(self.x, self.y, self.yaw).to_pose())
        obs = Observation(self.t, scan, tuple(events), odom, None)
        cmd = self.s.step(obs)
        self.log.append((self.s.state, self.s.substate, cmd))
        v, w = cmd.v, cmd.w
        self.x += v * DT * math.cos(self.yaw + 0.5 * w * DT)
        self.y += v * DT * math.sin(self.yaw + 0.5 * w * DT)
        self.yaw = wrap_angle(self.yaw + w * DT)
        self.path += v * DT
        self.turned += w * DT
        self.t += DT
        return cmd

    def until(self, cond, max_ticks: int = 3000) -> None:
        for _ in range(max_ticks):
            if cond():
                return
            self.tick()
        raise AssertionError("condition never met")


def turned_in(rig: Rig, state: str, sub: int) -> float:
    """Rotation [rad] commanded on the ticks that ended in (state, sub)."""
    return sum(c.w * DT for st, sb, c in rig.log if st == state and sb == sub)


def walker(seed: int = 1, **cfg) -> RandomWalk:
    config = replace(Config(), random_walk=replace(RandomWalkConfig(), **cfg), limits=LIM)
    return RandomWalk(StrategyContext.create(config=config, seed=seed))


def press(b: Bumper) -> BumperEvent:
    return BumperEvent(b, BumperState.PRESSED)


def release(b: Bumper) -> BumperEvent:
    return BumperEvent(b, BumperState.RELEASED)


# ----------------------------------------------------------------- helpers


def test_centered_angle_bounds_and_weighting():
    """centeredAngle: values in [low, low + (n-1)^3/n^2] that crowd towards the low end."""
    rng = np.random.default_rng(0)
    low, high = 50.0, 135.0
    vals = np.array([centered_angle(low, high, rng) for _ in range(5000)])
    span = high - low
    assert vals.min() == low
    assert vals.max() <= low + (span - 1) ** 3 / span**2 + 1e-9
    k = np.cbrt((vals - low) * span**2)
    assert np.allclose(k, np.round(k), atol=1e-6)  # integer draws, cubed
    assert np.mean(vals < low + span / 2) > 0.75  # ~79 % for a cube
    assert centered_angle(10.0, 10.0, rng) == 10.0


class FixedDraw:
    """A stand-in generator whose integers() returns a fixed value."""

    def __init__(self, value: int):
        self.value = value

    def integers(self, n: int) -> int:
        assert 0 <= self.value < n
        return self.value


def test_weighted_choice_buckets_like_the_seed_table():
    """The seed's Table 1: N 1.5, W 1.5, S 2.0, E 1.0 and a draw of 3.5 picks South."""
    scores = [1.5, 1.5, 2.0, 1.0]
    assert weighted_choice(scores, FixedDraw(350)) == 2
    assert weighted_choice(scores, FixedDraw(0)) == 0
    assert weighted_choice(scores, FixedDraw(599)) == 3
    assert weighted_choice([0.0] * 12, FixedDraw(0)) is None


def test_weighted_choice_frequencies_follow_scores():
    """Over many draws each index wins in proportion to its score."""
    rng = np.random.default_rng(3)
    scores = [0.0, 1.0, 3.0, 0.0, 2.0]
    counts = np.bincount([weighted_choice(scores, rng) for _ in range(20000)], minlength=5)
    assert counts[0] == counts[3] == 0
    assert counts / counts.sum() == pytest.approx([0, 1 / 6, 3 / 6, 0, 2 / 6], abs=0.015)


# ----------------------------------------------------------- laser window


def test_window_covers_ten_degrees_each_side():
    """The window holds the beams within +/-10 deg of the optical axis."""
    scan = make_scan(np.ones(N_BEAMS))
    s, e = window_indices(scan, WINDOW)
    angles = scan.angles
    assert np.all(np.abs(angles[s:e]) <= WINDOW)
    assert abs(angles[s - 1]) > WINDOW and abs(angles[e]) > WINDOW
    assert e - s == 213


def test_fixed_gaps_are_ignored():
    """Isolated NaN beams (pixels never mapped to them) do not block; min/mean are kept."""
    w = summarize_window(make_scan(constant(2.0)(0.0)), WINDOW)
    assert not w.blocked
    assert w.nearest == pytest.approx(2.0) and w.average == pytest.approx(2.0)
    assert w.nan_share == pytest.approx(18 / 213)  # 18 fixed gaps fall in the window


def test_dead_zone_run_blocks():
    """A NaN run bordered by near returns (a surface in the dead zone) counts as a contact."""
    ranges = np.full(N_BEAMS, 0.6)
    ranges[300:340] = np.nan  # less than 20 % of the window
    w = summarize_window(make_scan(ranges), WINDOW)
    assert w.blocked and w.nearest == 0.0


def test_far_run_is_free_space():
    """A NaN run bordered only by returns beyond 1.5 m is open space (the view across a
    6 m arena between obstacles 2-4 m away); a border at dead-zone distance is not."""
    ranges = np.full(N_BEAMS, 5.1)
    ranges[150:500] = np.nan  # the whole window and more
    w = summarize_window(make_scan(ranges), WINDOW)
    assert not w.blocked and w.nearest == math.inf and w.nan_share == 1.0
    ranges[140:150] = 2.4  # obstacles 2-4 m away either side: still open space
    ranges[500:510] = 3.7
    assert not summarize_window(make_scan(ranges), WINDOW).blocked
    ranges[490:500] = 0.6  # a surface running into the dead zone next to the run
    assert summarize_window(make_scan(ranges), WINDOW).blocked


@pytest.mark.parametrize(
    "ranges",
    [np.full(N_BEAMS, np.nan), np.full(N_BEAMS, 0.455), None],
    ids=["all-nan", "inside-dead-zone", "no-scan"],
)
def test_blocked_cases(ranges):
    """No valid beam at all, a minimum inside 0.46 m, or no scan yet: nearest = 0."""
    w = summarize_window(None if ranges is None else make_scan(ranges), WINDOW)
    assert w.blocked and w.nearest == 0.0


def test_narrow_scan_uses_every_beam():
    """A scan narrower than the window is used whole (the seed's default range)."""
    scan = LaserScan(Header(), -0.1, 0.1, 0.01, 0.0, 0.1, 0.45, 10.0, np.linspace(1, 2, 21))
    assert window_indices(scan, WINDOW) == (0, 21)
    assert summarize_window(scan, WINDOW).nearest == pytest.approx(1.0)


# ------------------------------------------------------------------ explore


def test_explore_steps_forward_then_turns():
    """Open space: a 0.75 m step at full speed, then a centred random turn to a random side."""
    seed = 11
    rw = walker(seed, scan_chance=0.0)
    rig = Rig(rw, constant(3.0))
    first = rig.tick()
    assert rw.state == EXPLORE and first.v == pytest.approx(0.25) and first.w == 0.0
    rig.until(lambda: rw.substate == 2)
    assert rig.path == pytest.approx(0.75, abs=2e-3)
    rig.until(lambda: rw.substate == 0)
    g = np.random.default_rng(seed)
    g.random()  # the scan roll
    deg = centered_angle(0.0, 135.0, g)
    side = 1.0 if g.integers(2) == 1 else -1.0
    assert rig.turned == pytest.approx(side * math.radians(deg), abs=3e-3)
    assert all(abs(c.w) <= math.pi / 6 + 1e-12 for _, _, c in rig.log)
    assert rw.state == EXPLORE


def test_explore_step_is_limited_by_the_nearest_range():
    """The step is (range - 0.296 m to the front) - clearance, slow when < 0.3 m would remain."""
    rw = walker(scan_chance=0.0)
    rig = Rig(rw, constant(0.9))
    cmd = rig.tick()
    assert cmd.v == pytest.approx(0.1)
    rig.until(lambda: rw.substate == 2)
    assert rig.path == pytest.approx(0.9 - FRONT - 0.1, abs=2e-3)


def test_explore_seed_mode_measures_from_the_camera():
    """range_from_front=False reproduces the seed: step = camera range - clearance."""
    rw = walker(scan_chance=0.0, range_from_front=False)
    rig = Rig(rw, constant(0.7))
    rig.until(lambda: rw.substate == 2)
    assert rig.path == pytest.approx(0.6, abs=2e-3)


def test_explore_goes_to_scan_when_the_roll_says_so():
    """With scan_chance 1 the state is SCAN right after the step, and the tick stops."""
    rw = walker(scan_chance=1.0)
    rig = Rig(rw, constant(3.0))
    rig.until(lambda: rw.state != EXPLORE)
    assert rw.state == SCAN
    assert rig.log[-1][2].v == 0.0 and rig.log[-1][2].w == 0.0
    assert rig.path == pytest.approx(0.75, abs=2e-3)


def test_far_nan_window_gives_a_full_fast_step():
    """Nothing within the 5 m depth limit ahead: nearest is inf and the step is 0.75 m fast."""

    def far(yaw):
        r = np.full(N_BEAMS, 5.2)
        r[100:540] = np.nan
        return r

    rw = walker(scan_chance=0.0)
    rig = Rig(rw, far)
    assert rig.tick().v == pytest.approx(0.25)
    rig.until(lambda: rw.substate == 2)
    assert rig.path == pytest.approx(0.75, abs=2e-3)


@pytest.mark.parametrize(
    "ranges_fn", [constant(np.nan), constant(0.455), None], ids=["nan", "dead-zone", "no-scan"]
)
def test_blocked_turns_at_least_min_deflection_then_back_double(ranges_fn):
    """Blocked: no step, a turn of >= 50 deg, and still blocked: twice as far the other way."""
    seed = 5
    rw = walker(seed, scan_chance=0.0)
    rig = Rig(rw, ranges_fn)
    rig.tick()
    rig.until(lambda: rw.substate == 4)
    rig.until(lambda: rw.substate == 0)
    first_turn = turned_in(rig, EXPLORE, 2)
    g = np.random.default_rng(seed)
    g.random()
    deg = centered_angle(50.0, 135.0, g)
    side = 1.0 if g.integers(2) == 1 else -1.0
    assert deg >= 50.0
    assert first_turn == pytest.approx(side * math.radians(deg), abs=3e-3)
    assert rig.turned == pytest.approx(-side * math.radians(deg), abs=6e-3)  # a - 2a
    assert rig.path == 0.0


def test_unblocked_after_turn_does_not_turn_back():
    """If the turn clears the view, exploring resumes without the double turn back."""
    # Blocked while facing +x (|yaw| < 40 deg), open elsewhere.
    rw = walker(2, scan_chance=0.0)
    rig = Rig(rw, lambda yaw: constant(np.nan if abs(yaw) < math.radians(40) else 3.0)(yaw))
    rig.tick()
    rig.until(lambda: rw.substate in (0, 4))
    assert rw.substate == 0
    assert abs(rig.turned) >= math.radians(50) - 3e-3


# --------------------------------------------------------------------- scan


def test_scan_takes_twelve_stops_and_aligns_to_the_weighted_choice():
    """SCAN: 12 stops 30 deg apart around a full turn, then the shortest turn to the pick."""
    seed = 7
    rw = walker(seed, scan_chance=1.0)
    rig = Rig(rw, by_heading, yaw=0.3)
    rig.until(lambda: rw.state == SCAN)
    rig.until(lambda: rw.substate == 2)
    assert turned_in(rig, SCAN, 1) == pytest.approx(2 * math.pi, abs=5e-3)
    log = rw.scan_log
    assert len(log) == 12
    yaws = [y for y, _ in log]
    steps = [wrap_angle(b - a) for a, b in zip(yaws, yaws[1:], strict=False)]
    assert steps == pytest.approx([math.pi / 6] * 11, abs=3e-3)
    dists = [d for _, d in log]
    assert min(dists) > 0 and max(dists) - min(dists) > 1.0  # heading-dependent
    g = np.random.default_rng(seed)
    g.random()  # explore's scan roll
    idx = weighted_choice(dists, g)
    assert rw.scan_target == yaws[idx]
    rig.until(lambda: rw.state != SCAN)
    assert rw.state == EXPLORE
    assert wrap_angle(rig.yaw - yaws[idx]) == pytest.approx(0.0, abs=3e-3)


def test_scan_pauses_one_tick_at_each_stop():
    """Between the 12 rotations the robot stops for one tick (the seed's travel(0,0,0,0))."""
    rw = walker(1, scan_chance=1.0)
    rig = Rig(rw, constant(2.0))
    rig.until(lambda: rw.state == SCAN)
    rig.until(lambda: rw.substate == 2)
    stops = [c for st, sub, c in rig.log if st == SCAN and sub == 1 and c.w == 0.0]
    assert len(stops) == 11


def test_scan_with_only_zero_distances_keeps_the_heading():
    """All stops blocked: the heading at the end of the turn is kept."""
    rw = walker(4, scan_chance=1.0)
    rig = Rig(rw, constant(np.nan), yaw=1.0)
    rig.until(lambda: rw.state == SCAN)
    rig.until(lambda: rw.state != SCAN)
    assert rw.state == EXPLORE
    assert all(d == 0.0 for _, d in rw.scan_log)
    assert wrap_angle(rig.yaw - 1.0) == pytest.approx(0.0, abs=5e-3)


# ------------------------------------------------------------------- bumper


@pytest.mark.parametrize(
    "bumper,turn",
    [(Bumper.LEFT, -math.pi / 4), (Bumper.CENTER, math.pi / 2), (Bumper.RIGHT, math.pi / 4)],
)
def test_bumper_preempts_explore_retreats_and_turns(bumper, turn):
    """A hit during a step: back 0.1 m at full speed, turn by bumper side, then explore."""
    rw = walker(3, scan_chance=0.0)
    rig = Rig(rw, constant(3.0))
    for _ in range(5):
        rig.tick()
    assert rw.state == EXPLORE and rw.substate == 1
    p0, t0 = rig.path, rig.turned
    cmd = rig.tick([press(bumper)])
    assert rw.state == BUMPER and cmd.v == pytest.approx(-0.25) and cmd.w == 0.0
    rig.tick([release(bumper)])
    rig.until(lambda: rw.substate == 1)
    assert rig.path - p0 == pytest.approx(-0.1, abs=2e-3)
    rig.until(lambda: rw.state != BUMPER)
    assert rw.state == EXPLORE and rw.substate == 0
    assert rig.turned - t0 == pytest.approx(turn, abs=3e-3)
    assert all(abs(c.w) <= math.pi / 6 + 1e-12 for _, _, c in rig.log)


def test_bumper_preempts_scan_and_returns_to_explore():
    """A hit mid-scan abandons the scan; after the bumper move the walk explores again."""
    rw = walker(3, scan_chance=1.0)
    rig = Rig(rw, constant(3.0))
    rig.until(lambda: rw.state == SCAN)
    for _ in range(15):
        rig.tick()
    assert rw.state == SCAN
    rig.tick([press(Bumper.RIGHT)])
    assert rw.state == BUMPER
    rig.tick([release(Bumper.RIGHT)])
    rig.until(lambda: rw.state != BUMPER)
    assert rw.state == EXPLORE


def test_last_pressed_bumper_decides_and_a_new_press_restarts():
    """Of several presses the last one decides the turn; a press mid-move restarts it."""
    rw = walker(3, scan_chance=0.0)
    rig = Rig(rw, constant(3.0))
    rig.tick()
    rig.tick([press(Bumper.LEFT), press(Bumper.RIGHT)])
    rig.tick([release(Bumper.LEFT), release(Bumper.RIGHT)])
    rig.until(lambda: rw.substate == 1)
    rig.tick()
    rig.tick()
    assert rig.log[-1][2].w > 0  # RIGHT: counter-clockwise
    p0, t0 = rig.path, rig.turned
    rig.tick([press(Bumper.CENTER)])
    assert rw.substate == 0 and rig.log[-1][2].v < 0  # retreat again
    rig.tick([release(Bumper.CENTER)])
    rig.until(lambda: rw.state != BUMPER)
    assert rig.path - p0 == pytest.approx(-0.1, abs=2e-3)
    assert rig.turned - t0 == pytest.approx(math.pi / 2, abs=3e-3)


@pytest.mark.parametrize("repeat", [True, False])
def test_bumper_still_held_repeats_the_move(repeat):
    """A bumper still pressed after the move repeats it (configurable; the seed did not)."""
    rw = walker(3, scan_chance=0.0, bumper_repeat_while_held=repeat)
    rig = Rig(rw, constant(3.0))
    rig.tick([press(Bumper.CENTER)])
    rig.until(lambda: rw.substate == 1)
    rig.until(lambda: rw.substate != 1)
    if not repeat:
        assert rw.state == EXPLORE
        return
    assert rw.state == BUMPER and rw.substate == 0
    p0 = rig.path
    rig.tick([release(Bumper.CENTER)])
    rig.until(lambda: rw.state != BUMPER)
    assert rig.path - p0 == pytest.approx(-0.1, abs=2e-3)


# ------------------------------------------------------------ determinism


def run_commands(seed: int, ticks: int = 600) -> list[tuple[float, float, str]]:
    rw = walker(seed)
    rig = Rig(rw, by_heading)
    out = []
    for i in range(ticks):
        events = [press(Bumper.LEFT)] if i == 250 else [release(Bumper.LEFT)] if i == 251 else []
        c = rig.tick(events)
        out.append((c.v, c.w, rw.state))
    return out


def test_same_seed_same_commands():
    """Two walks with one seed command exactly the same; another seed differs."""
    a, b = run_commands(21), run_commands(21)
    assert a == b
    assert {s for _, _, s in a} == {EXPLORE, SCAN, BUMPER}
    assert run_commands(22) != a


def test_protocol_surface():
    """Name, state labels and done follow the Strategy protocol."""
    rw = walker()
    assert rw.name == "random-walk" and rw.state == EXPLORE and rw.done is False


class WedgedRig(Rig):
    """A base that does not move at all, whatever it is told (wedged where no bumper reaches)."""

    def tick(self, events=()) -> Twist:
        x, y, yaw = self.x, self.y, self.yaw
        cmd = super().tick(events)
        self.x, self.y, self.yaw = x, y, yaw
        return cmd


def test_stall_watchdog_backs_off_when_odometry_stops_moving():
    """Motion commanded with no odometry progress for stall_timeout starts the bumper move."""
    rw = walker(stall_timeout=5.0)
    rig = WedgedRig(rw, constant(3.0))
    for _ in range(49):
        rig.tick()
    assert rw.state == EXPLORE and rw.stalls == 0
    rig.until(lambda: rw.stalls == 1, max_ticks=20)
    assert rw.state == BUMPER and rig.log[-1][2].v < 0  # backing off
    assert rig.t <= 5.0 + 2 * DT


def test_a_stalled_back_off_goes_on_to_the_turn():
    """When the back-off itself makes no progress, the watchdog moves on to the turn instead
    of backing off again (which would stall the same way until the time limit)."""
    rw = walker(stall_timeout=5.0)
    rig = WedgedRig(rw, constant(3.0))
    rig.until(lambda: rw.stalls == 1, max_ticks=80)
    assert rw.state == BUMPER and rig.log[-1][2].v < 0  # backing off
    rig.until(lambda: rw.stalls == 2, max_ticks=80)
    assert rw.state == BUMPER and rw.substate == 1
    assert rig.log[-1][2].v == 0.0 and rig.log[-1][2].w != 0.0  # turning on the spot


def test_stall_watchdog_stays_quiet_while_the_robot_moves():
    """A free-moving base never triggers the watchdog."""
    rw = walker(stall_timeout=5.0)
    rig = Rig(rw, by_heading)
    for _ in range(1500):
        rig.tick()
    assert rw.stalls == 0
