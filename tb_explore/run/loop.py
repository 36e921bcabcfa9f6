"""The contest run: the one place that wires sim -> core -> control -> sim at fixed rates.

Each 10 Hz control tick: read the sensors, correct the odometry's drift by matching the scan
to the earlier ones (``ScanMatcher``: the map pose is the odometry pose plus an offset), update
the map from that pose, let the strategy choose a command, cap it with the speed governor,
apply it and advance the physics. Ground truth flows only to the recorder and the scores.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from tb_explore.config import Config
from tb_explore.control.base import Observation, Strategy
from tb_explore.control.governor import SpeedGovernor
from tb_explore.core.geometry import pose2d_compose, to_world
from tb_explore.core.grid import BUMPER_DIRECTIONS, OccupancyMapper, bump_point
from tb_explore.core.scanmatch import ScanMatcher
from tb_explore.errors import StartPoseError
from tb_explore.msgs import BumperState, Header, Odometry, Pose, Pose2D, Twist
from tb_explore.run.metrics import Scorer, Scores, max_speed_near
from tb_explore.world.model import World
from tb_explore.world.truth import GroundTruth, ground_truth

log = logging.getLogger(__name__)

STRATEGIES = ("frontier", "random-walk")
# [m] the ground-truth check of the 0.1 m/s cap counts a tick as near an obstacle when the
# robot's edge is within slow_down_distance less this of a tall obstacle's cell centre (the
# centres lie up to half a cell inside the surfaces; the robot's map and scan are no finer)
NEAR_ALLOWANCE = 0.05


def make_strategy(name: str, cfg: Config, rng: np.random.Generator) -> Strategy:
    """The strategy called ``name`` with its configuration."""
    if name == "random-walk":
        from tb_explore.control.random_walk import RandomWalk

        return RandomWalk(cfg.random_walk, cfg.limits, rng, control_dt=1.0 / cfg.sim.control_hz)
    if name == "frontier":
        from tb_explore.control.frontier_explorer import FrontierExplorer

        return FrontierExplorer(cfg.frontier, cfg.limits, rng)
    raise ValueError(f"unknown strategy '{name}'")


@dataclass
class Frame:
    """An animation frame: the map and the robot at one moment."""

    t: float  # [s]
    grid: np.ndarray  # int8 map data (-1 unknown, 0..100)
    pose: Pose2D  # true pose
    n_traj: int  # number of trajectory rows up to this frame


@dataclass
class RunRecord:
    """Everything a run leaves behind, filled in as it goes."""

    world: World
    truth: GroundTruth
    strategy: str
    seed: int
    start: Pose2D
    time_limit: float
    rows: list[tuple] = field(default_factory=list)  # trajectory.csv rows
    coverage: list[tuple[float, float]] = field(default_factory=list)  # (t [s], coverage)
    bumps: list[tuple[float, float, float, int]] = field(default_factory=list)  # t, x, y, bumper
    frames: list[Frame] = field(default_factory=list)
    sim_time: float = 0.0  # [s]
    wall_time: float = 0.0  # [s]
    stop_reason: str = "time_limit"
    explored_time: float | None = None  # [s] when the strategy declared the world explored
    distance: float = 0.0  # [m] true distance travelled
    max_v: float = 0.0  # [m/s] largest true linear speed of the base
    max_w: float = 0.0  # [rad/s] largest true yaw rate of the base
    # the same over the ticks when the base touched nothing in that tick or the one before
    # (a collision pushes and twists the base past any commanded speed)
    max_v_free: float = 0.0  # [m/s]
    max_w_free: float = 0.0  # [rad/s]
    contact_time: float = 0.0  # [s] control ticks in which the base touched an obstacle
    # [m/s] largest true linear speed with the robot's edge within the slow-down distance
    # (less NEAR_ALLOWANCE) of a tall obstacle, where the 0.1 m/s cap applies
    max_v_near: float = 0.0
    true_speeds: list[float] = field(default_factory=list)  # [m/s] per trajectory row
    bumper_events: int = 0  # PRESSED events
    scores: Scores | None = None
    mapper: OccupancyMapper | None = None
    timings: dict[str, float] = field(default_factory=dict)  # [s] wall time per section


class SectionClock:
    """Accumulates wall time per named section of the loop (for the benchmark only)."""

    def __init__(self, totals: dict[str, float]) -> None:
        self.totals = totals
        self._t = time.perf_counter()

    def lap(self, section: str) -> None:
        """Charge the time since the previous lap to ``section``."""
        now = time.perf_counter()
        self.totals[section] = self.totals.get(section, 0.0) + (now - self._t)
        self._t = now


def odom_in_world(
    odom: Odometry, start: Pose2D, offset: tuple[float, float] = (0.0, 0.0)
) -> Odometry:
    """Odometry re-expressed in the world (map) frame: the odom frame sits at the start pose,
    moved by ``offset`` [m] (the scan matcher's drift correction)."""
    p = pose2d_compose(start, odom.pose2d)
    pose = Pose2D(p.x + offset[0], p.y + offset[1], p.theta).to_pose()
    return Odometry(
        header=Header(odom.header.stamp, "map"),
        child_frame_id=odom.child_frame_id,
        pose=Pose(pose.position, pose.orientation),
        twist=odom.twist,
    )


def run_contest(
    sim,
    world: World,
    cfg: Config,
    strategy_name: str,
    seed: int,
    start: Pose2D,
    time_limit: float,
    animate: bool = False,
    progress: Callable[[float, float, str], None] | None = None,
    realtime: bool = False,
) -> RunRecord:
    """Run one contest trial on an open simulator and return its record.

    ``sim`` is a ``tb_explore.sim.simulation.Simulation`` already placed at ``start``;
    ``progress(t, coverage, state)`` is called about once per simulated second. Ctrl-C ends
    the run early with stop_reason ``interrupted``; the record is complete either way.
    """
    rng = np.random.default_rng(seed)
    strategy = make_strategy(strategy_name, cfg, rng)
    governor = SpeedGovernor(cfg.limits, control_period=1.0 / cfg.sim.control_hz)
    mapper = OccupancyMapper(cfg.mapper, center=(start.x, start.y))
    matcher = ScanMatcher(cfg.scan_match, mapper.origin, mapper.resolution, mapper.shape)
    truth = ground_truth(world, resolution=cfg.mapper.resolution)
    xmin, xmax, ymin, ymax = truth.extent
    if not (xmin <= start.x <= xmax and ymin <= start.y <= ymax):
        raise StartPoseError(
            f"start pose ({start.x:g}, {start.y:g}) is outside the world "
            f"(x {xmin:.2f}..{xmax:.2f}, y {ymin:.2f}..{ymax:.2f} m)"
        )
    scorer = Scorer(truth, (start.x, start.y), mapper.origin, mapper.resolution, mapper.shape)
    record = RunRecord(world, truth, strategy_name, seed, start, time_limit, mapper=mapper)
    camera = sim.camera_offset()
    dt = 1.0 / cfg.sim.control_hz
    n_ticks = int(round(time_limit * cfg.sim.control_hz))
    cov_every = max(1, int(round(cfg.run.coverage_period * cfg.sim.control_hz)))
    anim_every = max(1, int(round(cfg.run.animate_period * cfg.sim.control_hz)))
    progress_every = max(1, int(round(cfg.sim.control_hz)))
    wall0 = time.perf_counter()
    last_true = sim.true_pose()
    last_scan = None
    grid_msg = mapper.to_msg(0.0)
    tick = 0
    held: set[int] = set()  # bumpers pressed now
    last_press = -math.inf  # [s] stamp of the last PRESSED event
    touched_before = False  # ground truth: the base touched an obstacle in the last tick
    clock = SectionClock(record.timings)
    try:
        for tick in range(n_ticks + 1):
            clock.lap("other")
            frame = sim.sense()
            clock.lap("sensing")
            stamp = frame.stamp
            raw = odom_in_world(frame.odom, start).pose2d
            if frame.scan is not None:
                matcher.update(frame.scan, pose2d_compose(raw, camera))
            odom = odom_in_world(
                frame.odom, start, (float(matcher.offset[0]), float(matcher.offset[1]))
            )
            pose = odom.pose2d
            if frame.scan is not None:
                last_scan = frame.scan
                mapper.update(frame.scan, pose2d_compose(pose, camera))
            for event in frame.bumper_events:
                if event.state == BumperState.RELEASED:
                    held.discard(int(event.bumper))
                if event.state == BumperState.PRESSED:
                    held.add(int(event.bumper))
                    last_press = stamp
                    record.bumper_events += 1
                    mapper.mark_bump(
                        pose,
                        event.contact,
                        cfg.limits.robot_radius,
                        direction=BUMPER_DIRECTIONS[event.bumper],
                    )
                    base_xy = bump_point(event.contact, event.bumper, cfg.limits.robot_radius)
                    bx, by = to_world(pose, *base_xy)
                    record.bumps.append((stamp, bx, by, int(event.bumper)))
            if frame.scan is not None or frame.bumper_events:
                grid_msg = mapper.to_msg(stamp)
            clock.lap("mapping")
            true_pose = sim.true_pose()
            v_true, w_true = sim.true_twist()
            record.max_v = max(record.max_v, abs(v_true))
            record.true_speeds.append(abs(v_true))
            record.max_w = max(record.max_w, abs(w_true))
            touching = sim.take_touched()
            if touching:
                record.contact_time += dt
            if not (touching or touched_before):
                record.max_v_free = max(record.max_v_free, abs(v_true))
                record.max_w_free = max(record.max_w_free, abs(w_true))
            touched_before = touching
            record.distance += math.hypot(true_pose.x - last_true.x, true_pose.y - last_true.y)
            last_true = true_pose
            if tick % cov_every == 0:
                record.coverage.append((stamp, scorer.coverage(mapper.free_mask())))
            if animate and tick % anim_every == 0:
                record.frames.append(
                    Frame(stamp, grid_msg.data.copy(), true_pose, len(record.rows))
                )
            clock.lap("metrics")
            if tick == n_ticks:
                record.stop_reason = "time_limit"
                cmd = Twist()
            else:
                obs = Observation(stamp, last_scan, frame.bumper_events, odom, grid_msg, camera)
                cmd = strategy.step(obs)
                clock.lap("strategy")
                in_contact = bool(held) or stamp - last_press < cfg.limits.contact_hold
                cmd = governor.limit(cmd, last_scan, grid_msg, pose, camera, in_contact)
                clock.lap("governor")
            record.rows.append(
                (
                    stamp,
                    true_pose.x,
                    true_pose.y,
                    true_pose.theta,
                    raw.x,
                    raw.y,
                    raw.theta,
                    cmd.v,
                    cmd.w,
                    strategy.state,
                    pose.x,
                    pose.y,
                )
            )
            if progress is not None and tick % progress_every == 0:
                cov = record.coverage[-1][1] if record.coverage else 0.0
                progress(stamp, cov, strategy.state)
            clock.lap("recording")
            if tick == n_ticks:
                break
            if strategy.done:
                record.stop_reason = "explored"
                record.explored_time = getattr(strategy, "done_time", None) or stamp
                sim.apply(Twist())
                break
            sim.apply(cmd)
            t_before = time.perf_counter()
            sim.advance(dt)
            clock.lap("simulation")
            if realtime:
                time.sleep(max(0.0, dt - (time.perf_counter() - t_before)))
    except KeyboardInterrupt:
        record.stop_reason = "interrupted"
        log.info("run interrupted at t=%.1f s", sim.time)
    finally:
        record.sim_time = sim.time
        record.wall_time = time.perf_counter() - wall0
    final_cov = scorer.coverage(mapper.free_mask())
    if not record.coverage or record.coverage[-1][0] < record.sim_time:
        record.coverage.append((record.sim_time, final_cov))
    if animate:
        record.frames.append(
            Frame(
                record.sim_time,
                mapper.to_msg(record.sim_time).data,
                sim.true_pose(),
                len(record.rows),
            )
        )
    record.scores = scorer.score(mapper.free_mask(), mapper.occupied_mask())
    n = min(len(record.rows), len(record.true_speeds))
    record.max_v_near = max_speed_near(
        truth,
        np.array([(r[1], r[2]) for r in record.rows[:n]]).reshape(-1, 2),
        np.array(record.true_speeds[:n]),
        cfg.limits.robot_radius,
        cfg.limits.slow_down_distance - NEAR_ALLOWANCE,
    )
    return record
