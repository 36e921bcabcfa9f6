"""The live view, headless (Agg): frames are drawn and saved; what they show is where it is."""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from PIL import Image

from tb_explore.config import Config
from tb_explore.core.grid import OccupancyMapper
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
from tb_explore.trial.hooks import RunStart, TickInfo
from tb_explore.viz.live import LiveView, scan_points, strategy_plan

CAMERA = Pose2D(-0.118, 0.0, 0.0)


def start_info(strategy=None) -> RunStart:
    """A run starting at the origin."""
    return RunStart(
        world="fake",
        start=Pose2D(),
        camera_offset=CAMERA,
        config=Config(),
        map_origin=(-8.0, -8.0),
        map_resolution=0.05,
        map_shape=(320, 320),
        strategy=strategy,
    )


def wall_scan(distance: float, stamp: float) -> LaserScan:
    """A scan whose every beam returns ``distance`` [m] (NaN at both edges)."""
    ranges = np.full(640, distance, np.float32)
    ranges[:5] = np.nan
    return LaserScan(
        Header(stamp, "camera_depth_frame"), -0.52, 0.52, 1.04 / 639, 0, 0.1, 0.45, 10, ranges
    )


def tick(stamp: float, pose: Pose2D, strategy=None, events=()) -> TickInfo:
    """A tick at ``pose`` with a wall scan at 2 m and the mapper's empty grid."""
    grid = OccupancyMapper(Config().mapper, center=(0.0, 0.0)).to_msg(stamp)
    grid.data[150:170, 150:170] = 0  # a known free patch around the origin
    return TickInfo(
        stamp=stamp,
        scan=wall_scan(2.0, stamp),
        bumper_events=tuple(events),
        odom=Odometry(),
        map_to_odom=Pose2D(),
        pose=pose,
        true_pose=Pose2D(pose.x + 0.05, pose.y, pose.theta),
        cmd=Twist.from_vw(0.2, 0.1),
        grid=grid,
        grid_changed=True,
        state="navigate",
        strategy=strategy,
    )


def pixel(view: LiveView, x: float, y: float) -> tuple[int, int]:
    """The (row, col) of world point (x, y) in the view's canvas."""
    px, py = view.ax.transData.transform((x, y))
    height = view.figure.canvas.get_width_height()[1]
    return int(round(height - py)), int(round(px))


def near_colour(img: np.ndarray, rc: tuple[int, int], colour: tuple[int, int, int]) -> bool:
    """True when a pixel within 2 px of ``rc`` has (about) ``colour``."""
    r, c = rc
    patch = img[r - 2 : r + 3, c - 2 : c + 3].reshape(-1, 3).astype(int)
    return bool((np.abs(patch - np.array(colour)).sum(axis=1) < 60).any())


TAB_RED = (214, 39, 40)
TAB_ORANGE = (255, 127, 14)
MAGENTA = (255, 0, 255)


def test_a_frame_is_drawn_and_saved(tmp_path: Path) -> None:
    """Headless, a frame shows the scan, plan and goal where they are in the world, and
    saves as a PNG of the figure's size."""
    plan = np.array([[0.0, 0.0], [1.0, 1.0], [1.0, 2.0]])
    strategy = SimpleNamespace(plan=plan, goal=(1.0, 2.0))
    view = LiveView(offscreen=True)
    assert not view.has_window
    view.on_start(start_info(strategy))
    view.on_tick(tick(0.1, Pose2D(0.0, 0.0, 0.0), strategy))
    assert view.draws == 1
    img = view.rgb()
    # the scan's middle beam: 2 m straight ahead of the camera
    assert near_colour(img, pixel(view, CAMERA.x + 2.0, 0.0), TAB_RED)
    assert near_colour(img, pixel(view, 1.0, 1.5), TAB_ORANGE)  # on the plan
    assert near_colour(img, pixel(view, 1.0, 2.0), TAB_ORANGE)  # the goal star
    assert not near_colour(img, pixel(view, -1.5, -1.5), TAB_RED)
    out = tmp_path / "frame.png"
    view.save_png(out)
    with Image.open(out) as png:
        assert png.size == view.figure.canvas.get_width_height()


def test_redraws_are_paced_on_the_wall_clock() -> None:
    """Ticks arriving much faster than the refresh rate draw once, not once per tick."""
    view = LiveView(refresh_hz=0.5, offscreen=True)
    view.on_start(start_info())
    for k in range(50):
        view.on_tick(tick(0.1 * k, Pose2D(0.01 * k, 0.0, 0.0)))
    assert view.draws == 1
    assert view.path.n > 1  # the path kept every tick's pose (spaced)


def test_without_a_window_nothing_is_drawn_until_asked(tmp_path: Path) -> None:
    """With no window and no offscreen drawing the ticks cost no drawing; save_png still works."""
    view = LiveView(window=False)
    view.on_start(start_info())
    for k in range(5):
        view.on_tick(tick(0.1 * k, Pose2D()))
    assert view.draws == 0
    view.save_png(tmp_path / "late.png")
    assert (tmp_path / "late.png").stat().st_size > 0


def test_closing_stops_drawing_only() -> None:
    """After the window is closed, ticks are still accepted and nothing more is drawn."""
    view = LiveView(refresh_hz=1000.0, offscreen=True, budget=1.0)
    view.on_start(start_info())
    view.on_tick(tick(0.1, Pose2D()))
    view._on_close(None)  # what the window's close event does
    n = view.draws
    view.on_tick(tick(0.2, Pose2D()))
    view.on_end(SimpleNamespace(mapper=None, sim_time=0.2))
    assert view.draws == n


def test_bumper_hits_are_marked() -> None:
    """A PRESSED event with a contact point is marked at its world position."""
    view = LiveView(offscreen=True)
    view.on_start(start_info())
    pose = Pose2D(1.0, 0.0, math.pi / 2)
    press = BumperEvent(Bumper.CENTER, BumperState.PRESSED, 0.1, contact=(0.178, 0.0))
    view.on_tick(tick(0.1, pose, events=[press]))
    assert view.view_state.bumps == [pytest.approx((1.0, 0.178))]
    assert near_colour(view.rgb(), pixel(view, 1.0, 0.178), MAGENTA)


def test_scan_points_in_the_world() -> None:
    """A beam at angle a from a sensor at (x, y, yaw) lands at range r along yaw + a."""
    scan = wall_scan(2.0, 0.0)
    pts = scan_points(scan, Pose2D(1.0, 1.0, math.pi / 2))
    assert len(pts) == 635  # the NaN beams draw nothing
    mid = pts[320 - 5]
    a = math.pi / 2 + scan.angle_min + scan.angle_increment * 320
    assert mid == pytest.approx((1.0 + 2.0 * math.cos(a), 1.0 + 2.0 * math.sin(a)))


class _Broken:
    @property
    def plan(self):
        raise RuntimeError("user bug")


@pytest.mark.parametrize(
    ("strategy", "has_plan", "goal"),
    [
        (SimpleNamespace(plan=[[0, 0], [1, 1]], goal=(1, 1)), True, (1.0, 1.0)),
        (
            SimpleNamespace(nav=SimpleNamespace(path=np.zeros((3, 2))), goal=np.array([2.0, 3.0])),
            True,
            (2.0, 3.0),
        ),
        # not a member of the contract (tb_explore/contract.py): shows nothing
        (SimpleNamespace(navigator_path=np.zeros((3, 2))), False, None),
        (
            SimpleNamespace(navigator=SimpleNamespace(path=np.ones((4, 2)), goal=Pose2D(1, 2))),
            True,
            (1.0, 2.0),
        ),
        (SimpleNamespace(goal=SimpleNamespace(target=(4.0, 5.0))), False, (4.0, 5.0)),
        (SimpleNamespace(plan=np.zeros((0, 2)), goal=None), False, None),
        (SimpleNamespace(path="not a plan", goal="nope"), False, None),
        (_Broken(), False, None),
        (None, False, None),
    ],
)
def test_strategy_plan_conventions(strategy, has_plan, goal) -> None:
    """Plans and goals are read from the documented attributes, anything else shows nothing."""
    plan, got_goal = strategy_plan(strategy)
    assert (plan is not None) == has_plan
    if plan is not None:
        assert plan.shape[1] == 2
    assert got_goal == goal


def test_a_real_run_with_the_view_is_the_same_run(tmp_path: Path) -> None:
    """A short simulated run with the view draws frames and follows the same trajectory."""
    from tb_explore.trial.job import simulate

    plain = simulate("maze.sdf", Config(), "frontier", time_limit=2.0)
    view = LiveView(offscreen=True)
    viewed = simulate("maze.sdf", Config(), "frontier", time_limit=2.0, observers=[view])
    assert viewed.rows == plain.rows
    assert view.draws >= 2  # the first tick and the end
    view.save_png(tmp_path / "run.png")


WINDOW_SCRIPT = """
import matplotlib
matplotlib.use("TkAgg")
import matplotlib.pyplot as plt
from tb_explore.config import Config
from tb_explore.trial.job import simulate
from tb_explore.viz.live import LiveView

view = LiveView(refresh_hz=50.0, budget=1.0)
assert view.has_window


class Closer:
    def on_tick(self, tick):
        if abs(tick.stamp - 1.0) < 1e-6:
            self.draws = view.draws
            plt.close(view.figure)  # what the window's close button does


closer = Closer()
record = simulate("maze.sdf", Config(), "frontier", time_limit=2.0, observers=[view, closer])
assert view.closed and not view.has_window
assert closer.draws >= 2 and view.draws == closer.draws  # nothing drawn after closing
assert record.stop_reason == "time_limit" and len(record.rows) == 21
print("ok")
"""


@pytest.mark.skipif(shutil.which("xvfb-run") is None, reason="needs xvfb-run")
def test_window_under_xvfb_draws_and_closes_without_ending_the_run() -> None:
    """In a real Tk window (on Xvfb) the view draws during the run; closing the window
    stops the drawing and the run goes on to its end."""
    pytest.importorskip("tkinter")
    result = subprocess.run(
        ["xvfb-run", "-a", sys.executable, "-c", WINDOW_SCRIPT],
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.strip().endswith("ok")
