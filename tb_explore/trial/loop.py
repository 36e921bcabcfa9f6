"""The contest run: the one place that wires sim -> core -> control -> sim at fixed rates.

Each 10 Hz control tick: read the sensors, correct the odometry's drift by matching the scan
to the earlier ones (``ScanMatcher``: the map pose is the odometry pose plus an offset), update
the map from that pose, let the strategy choose a command, cap it with the speed governor,
apply it and advance the physics. Ground truth flows only to the recorder and the scores.

The run owns the truth and the rules: the strategy is read only through
:mod:`tb_explore.contract`, gets its own copies of the sensor data (what it does to them
changes nothing the governor, the mapper, the recorder or the scorer use), every command it
returns is checked, and a :class:`~tb_explore.trial.referee.Referee` watches for tampering.
Every ending (``contract.STOP_REASONS``) leaves a complete record.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tb_explore import contract
from tb_explore.config import Config, check_map_memory
from tb_explore.control.base import Observation
from tb_explore.control.governor import SpeedGovernor
from tb_explore.core.depth_points import camera_pose
from tb_explore.core.geometry import pose2d_compose, pose2d_inverse, to_world
from tb_explore.core.grid import BUMPER_DIRECTIONS, OccupancyMapper, bump_point
from tb_explore.core.noise import NoiseParams
from tb_explore.core.scan_bias import range_bias
from tb_explore.core.scanmatch import ScanMatcher
from tb_explore.errors import StartPoseError, StrategyError, WorldError
from tb_explore.msgs import (
    BumperState,
    DepthImage,
    Header,
    LaserScan,
    OccupancyGrid,
    Odometry,
    Pose,
    Pose2D,
    Twist,
)
from tb_explore.strategy import StrategyContext
from tb_explore.trial import interrupts
from tb_explore.trial.checks import estimated_map_shape, world_warnings
from tb_explore.trial.hooks import DepthFrame, RunStart, TickInfo, notify
from tb_explore.trial.isolation import IsolatedStrategyError
from tb_explore.trial.metrics import Scorer, Scores, max_speed_near
from tb_explore.trial.referee import Referee
from tb_explore.trial.registry import (
    check_constructor,
    resolve_strategy,
    strategy_label,
)
from tb_explore.world.model import World
from tb_explore.world.truth import GroundTruth, ground_truth

log = logging.getLogger(__name__)

# [m] the ground-truth check of the 0.1 m/s cap counts a tick as near an obstacle when the
# robot's edge is within slow_down_distance less this of a tall obstacle's cell centre (the
# centres lie up to half a cell inside the surfaces; the robot's map and scan are no finer)
NEAR_ALLOWANCE = 0.05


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
    # (name, t [s], by) of each low obstacle when the map first marked it, by "depth",
    # "bumper" or "scan" (see Scorer.low_cells)
    low_obstacles_seen: list[tuple[str, float, str]] = field(default_factory=list)
    strategy_name: str = ""  # the strategy's own name (its ``name``, else its class name)
    params: dict[str, Any] = field(default_factory=dict)  # the strategy's ctx.params
    error: str | None = None  # a strategy failure: "ExceptionType: message"
    error_traceback: str | None = None  # ... and the user's traceback
    error_time: float | None = None  # [s] simulated time of the failure
    tampering: list[str] = field(default_factory=list)  # what the referee found
    # frontiers the strategy found but could not reach: (x [m], y [m], length [m]) each
    unreachable: list[tuple[float, float, float]] | None = None
    world_warnings: list[str] = field(default_factory=list)  # loader, simulator, map size
    scores: Scores | None = None
    mapper: OccupancyMapper | None = None
    timings: dict[str, float] = field(default_factory=dict)  # [s] wall time per section
    slam: dict[str, Any] | None = None  # loop closures' figures (summary localization)


def make_loop_closer(cfg: Config, camera: Pose2D) -> Any:
    """The run's LoopCloser, or None: ``slam.loop_closure`` true (GTSAM required: else a
    ConfigError naming the extra), false, or unset (on when GTSAM is installed and the
    gyro drifts; so never under the ideal profile)."""
    from tb_explore.core import posegraph

    want = cfg.slam.loop_closure
    noise = NoiseParams.from_config(cfg.noise)
    if want is None:
        want = noise.gyro_on and cfg.scan_match.enabled and posegraph.gtsam_available()
    if not want:
        return None
    posegraph.import_gtsam()  # the one-line error when the extra is missing
    from tb_explore.core.loopclosure import LoopCloser

    return LoopCloser(cfg.slam, cfg.scan_match, noise, camera)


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


def odom_in_world(odom: Odometry, start: Pose2D, correction: Pose2D | None = None) -> Odometry:
    """Odometry re-expressed in the world (map) frame: the odom frame sits at the start pose,
    moved by ``correction`` (the scan matcher's drift correction, ``map = correction o
    odometry``; a shift [m] alone when its yaw is 0)."""
    p = pose2d_compose(start, odom.pose2d)
    c = correction or Pose2D()
    if c.theta == 0.0:
        pose = Pose2D(p.x + c.x, p.y + c.y, p.theta).to_pose()
    else:
        pose = pose2d_compose(c, p).to_pose()
    return Odometry(
        header=Header(odom.header.stamp, "map"),
        child_frame_id=odom.child_frame_id,
        pose=Pose(pose.position, pose.orientation),
        twist=odom.twist,
        pose_covariance=odom.pose_covariance,
        twist_covariance=odom.twist_covariance,
    )


STOP_REASONS_EXPLORED = contract.EXPLORED_REASONS


class ContestSession:
    """One contest trial on an open simulator, advanced one control tick at a time.

    A tick is ``sense()`` (sensors, scan matching, mapping, ground-truth metrics; returns the
    strategy's ``Observation``), then ``command(cmd, state)`` (the governor caps the command,
    the trajectory row is recorded, observers are told), then ``advance(cmd)`` (physics).
    ``run_contest`` drives it with a strategy, the Gymnasium environment with actions.
    """

    def __init__(
        self,
        sim: Any,
        world: World,
        cfg: Config,
        start: Pose2D,
        time_limit: float,
        *,
        seed: int = 0,
        strategy_label: str = "",
        animate: bool = False,
        progress: Callable[[float, float, str], None] | None = None,
        realtime: bool = False,
        observers: Sequence[Any] = (),
        depth_layer: bool = True,
    ) -> None:
        self.sim = sim
        self.cfg = cfg
        self.start = start
        self.animate = animate
        self.progress = progress
        self.realtime = realtime
        self.observers = list(observers)
        self.governor = SpeedGovernor(
            cfg.limits,
            control_period=1.0 / cfg.sim.control_hz,
            occupied_threshold=cfg.mapper.occupied_threshold,
        )
        check_map_memory(cfg, *estimated_map_shape(world, cfg, start))
        self.truth = ground_truth(world, resolution=cfg.mapper.resolution)
        xmin, xmax, ymin, ymax = self.truth.extent
        if not (xmin <= start.x <= xmax and ymin <= start.y <= ymax):
            raise StartPoseError(
                f"start pose ({start.x:g}, {start.y:g}) is outside the world "
                f"(x {xmin:.2f}..{xmax:.2f}, y {ymin:.2f}..{ymax:.2f} m)"
            )
        # the map: fitted to the world (mapper.size 0), or the user's square on the start
        self.mapper = OccupancyMapper(cfg.mapper, (start.x, start.y), self.truth.extent)
        mapper = self.mapper
        # loop closures on a pose graph (the slam extra), when asked or when they can help
        self.closer = make_loop_closer(cfg, sim.camera_offset())
        noise = NoiseParams.from_config(cfg.noise)
        # the heading is matched too where the gyro drifts (a perfect one is the best estimate)
        # or where closures may turn the map
        self.matcher = ScanMatcher(
            cfg.scan_match,
            mapper.origin,
            mapper.resolution,
            mapper.shape,
            estimate_yaw=noise.gyro_on or self.closer is not None,
        )
        # the SLAM's scans carry the least-of-rows bias added back (None: exact depth)
        self._range_bias = range_bias(noise, cfg.scan.scan_height)
        self.scorer = Scorer(
            self.truth, (start.x, start.y), mapper.origin, mapper.resolution, mapper.shape
        )
        self.record = RunRecord(
            world, self.truth, strategy_label, seed, start, time_limit, mapper=mapper
        )
        self.referee = Referee(self.truth, self.scorer, mapper, start)
        built = tuple(getattr(getattr(sim, "built", None), "warnings", ()))
        self.record.world_warnings = world_warnings(world, cfg, start, built)
        if cfg.world.strict and self.record.world_warnings:
            count = len(self.record.world_warnings)
            raise WorldError(
                f"strict world: {self.record.world_warnings[0]} ({count} world warning(s) in "
                "all; drop --strict-world or world.strict to run anyway)"
            )
        for line in self.record.world_warnings:
            if line not in world.warnings and line not in built:  # the others are logged
                log.warning("%s", line)
        self.camera = sim.camera_offset()
        # the depth obstacle layer (config depth_layer, unless the strategy is scan-only)
        self._depth = sim.depth_source() if cfg.depth_layer.enabled and depth_layer else None
        self._depth_n = 0  # depth images integrated so far
        self._depth_frame: DepthFrame | None = None  # this tick's, for the observers
        # the observation's depth image (config depth_image), for a strategy that wants it
        self._image_source = sim.depth_image_source() if cfg.depth_image.enabled else None
        self._images = 0  # depth images rendered for the observation so far
        self.depth_image: DepthImage | None = None  # the latest
        robot = getattr(sim, "robot", None)
        self._camera_mount = (  # [m] height above the floor, [rad] tilt down
            float(getattr(robot, "camera_z", 0.0)),
            float(getattr(robot, "camera_pitch", 0.0)),
        )
        self._low_unseen = list(self.scorer.low_cells)  # low obstacles not marked yet
        self.dt = 1.0 / cfg.sim.control_hz
        self.n_ticks = int(round(time_limit * cfg.sim.control_hz))
        self._cov_every = max(1, int(round(cfg.run.coverage_period * cfg.sim.control_hz)))
        self._anim_every = max(1, int(round(cfg.run.animate_period * cfg.sim.control_hz)))
        self._progress_every = max(1, int(round(cfg.sim.control_hz)))
        self._wall0 = time.perf_counter()
        self._last_true = sim.true_pose()
        self.last_scan = None
        self._slam_scan: LaserScan | None = None  # the latest scan as the SLAM takes it
        self.grid_msg = mapper.to_msg(0.0)
        self.tick = 0
        self._held: set[int] = set()  # bumpers pressed now
        self._last_press = -math.inf  # [s] stamp of the last PRESSED event
        self._touched_before = False  # ground truth: the base touched an obstacle last tick
        self.clock = SectionClock(self.record.timings)
        self._finished = False
        # this tick's sensing, kept for command()
        self._frame: Any = None
        self._raw = start
        self._odom: Odometry | None = None
        self._pose = start
        self._true_pose = self._last_true
        self._grid_changed = False
        # the strategy's own copies of the latest scan and map (made when they change)
        self._scan_view: tuple[LaserScan | None, LaserScan | None] = (None, None)
        self._grid_view: tuple[OccupancyGrid | None, OccupancyGrid | None] = (None, None)
        self._depth_view: tuple[DepthImage | None, DepthImage | None] = (None, None)

    @property
    def at_limit(self) -> bool:
        """True on the last tick (the time limit): it records a row but takes no command."""
        return self.tick >= self.n_ticks

    def run_start(self, strategy: Any) -> RunStart:
        """What observers are told before the first tick."""
        m = self.mapper
        return RunStart(
            world=self.record.world.name,
            start=self.start,
            camera_offset=self.camera,
            config=self.cfg,
            map_origin=(float(m.origin[0]), float(m.origin[1])),
            map_resolution=float(m.resolution),
            map_shape=(int(m.shape[0]), int(m.shape[1])),
            strategy=strategy,
            render_depth=self._render_full_depth,
        )

    def _render_full_depth(self) -> Any:
        return self.sim.render_depth(full=True)

    def sense(self) -> Observation:
        """Read the sensors, update the map and the metrics; the strategy's observation."""
        record, mapper, cfg, sim = self.record, self.mapper, self.cfg, self.sim
        clock = self.clock
        clock.lap("other")
        frame = sim.sense()
        clock.lap("sensing")
        stamp = frame.stamp
        raw = odom_in_world(frame.odom, self.start).pose2d
        depth_due = self._depth is not None and (
            stamp >= self._depth_n / self.cfg.depth_layer.rate_hz - 1e-9
        )
        if frame.scan is not None or frame.bumper_events or depth_due:
            self.referee.before_map_update(stamp)
        scan = frame.scan
        if scan is not None and self._range_bias is not None:
            scan = self._range_bias.debias(scan)
        if scan is not None:
            self.matcher.update(scan, pose2d_compose(raw, self.camera))
        odom = odom_in_world(frame.odom, self.start, self.matcher.correction)
        pose = odom.pose2d
        if scan is not None:
            self.last_scan, self._slam_scan = frame.scan, scan
            mapper.update(scan, pose2d_compose(pose, self.camera))
        closer = self.closer
        self._depth_frame = None
        if depth_due:
            self._update_depth(stamp, pose)
        for event in frame.bumper_events:
            if event.state == BumperState.RELEASED:
                self._held.discard(int(event.bumper))
            if event.state == BumperState.PRESSED:
                self._held.add(int(event.bumper))
                self._last_press = stamp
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
        if closer is not None and scan is not None:
            if closer.add_scan(stamp, scan, pose, raw, self.matcher.settled):
                # the closures moved the keyframes: redraw the map, jump the correction
                moved = closer.rebuild(stamp, pose, mapper, self.matcher)
                self.matcher.set_correction(pose2d_compose(moved, pose2d_inverse(raw)))
                odom = odom_in_world(frame.odom, self.start, self.matcher.correction)
                pose = odom.pose2d
            record.slam = closer.summary()
        self._grid_changed = frame.scan is not None or bool(frame.bumper_events) or depth_due
        if self._grid_changed:
            self.grid_msg = mapper.to_msg(stamp)
            self.referee.after_map_update()
            if self._low_unseen:
                self._note_low_obstacles(stamp)
        clock.lap("mapping")
        true_pose = sim.true_pose()
        self.referee.check_pose(true_pose, stamp)
        v_true, w_true = sim.true_twist()
        record.max_v = max(record.max_v, abs(v_true))
        record.true_speeds.append(abs(v_true))
        record.max_w = max(record.max_w, abs(w_true))
        touching = sim.take_touched()
        if touching:
            record.contact_time += self.dt
        if not (touching or self._touched_before):
            record.max_v_free = max(record.max_v_free, abs(v_true))
            record.max_w_free = max(record.max_w_free, abs(w_true))
        self._touched_before = touching
        record.distance += math.hypot(
            true_pose.x - self._last_true.x, true_pose.y - self._last_true.y
        )
        self._last_true = true_pose
        if self.tick % self._cov_every == 0:
            record.coverage.append((stamp, self.scorer.coverage(mapper.free_mask())))
        if self.animate and self.tick % self._anim_every == 0:
            record.frames.append(
                Frame(stamp, self.grid_msg.data.copy(), true_pose, len(record.rows))
            )
            if len(record.frames) >= self.cfg.run.animate_max_frames:
                del record.frames[1::2]  # keep every other frame, the first included,
                self._anim_every *= 2  # and take them half as often from now on
        clock.lap("metrics")
        self._frame, self._raw, self._odom, self._pose = frame, raw, odom, pose
        self._true_pose = true_pose
        if self._image_source is not None and (
            stamp >= self._images / self.cfg.depth_image.rate_hz - 1e-9
        ):
            self._images += 1
            self.depth_image = self._image_source.render(stamp)
        return Observation(
            stamp,
            self.last_scan,
            frame.bumper_events,
            odom,
            self.grid_msg,
            self.camera,
            self.depth_image,
        )

    def _update_depth(self, stamp: float, pose: Pose2D) -> None:
        """Render the depth image's lower rows and integrate them from the camera's pose
        in the map (the corrected base pose, the camera's mount), with the scan taken at
        the same moment (the tick's)."""
        assert self._depth is not None
        self._depth_n += 1
        image = self._depth.render(stamp)
        height, pitch = self._camera_mount
        position, rotation = camera_pose(pose2d_compose(pose, self.camera), height, pitch)
        layer = self.cfg.depth_layer
        self.mapper.update_depth(image, position, rotation, layer, self._slam_scan)
        self._depth_frame = DepthFrame(image, position, rotation)

    def _note_low_obstacles(self, stamp: float) -> None:
        """Record the low obstacles the map marks for the first time, and by what."""
        unseen = []
        for name, cells in self._low_unseen:
            by = self.mapper.marked_by(cells)
            if by is None:
                unseen.append((name, cells))
            else:
                self.record.low_obstacles_seen.append((name, float(stamp), by))
        self._low_unseen = unseen

    def strategy_observation(self, obs: Observation) -> Observation:
        """``obs`` as the strategy gets it: its own copies of the scan, the map and the
        events (made only when they change), so what it does to them stays its own."""
        scan_src, scan = self._scan_view
        if obs.scan is not scan_src:
            scan = None
            if obs.scan is not None:
                scan = dataclasses.replace(
                    obs.scan,
                    ranges=obs.scan.ranges.copy(),
                    intensities=obs.scan.intensities.copy(),
                )
            self._scan_view = (obs.scan, scan)
        grid_src, grid = self._grid_view
        if obs.grid is not grid_src:
            grid = None
            if obs.grid is not None:
                grid = dataclasses.replace(obs.grid, data=obs.grid.data.copy())
            self._grid_view = (obs.grid, grid)
        depth_src, depth = self._depth_view
        if obs.depth is not depth_src:
            depth = (
                None
                if obs.depth is None
                else dataclasses.replace(obs.depth, data=obs.depth.data.copy())
            )
            self._depth_view = (obs.depth, depth)
        events = tuple(dataclasses.replace(e) for e in obs.bumper_events)
        return Observation(obs.stamp, scan, events, obs.odom, grid, obs.camera_offset, depth)

    def command(self, cmd: Twist, state: str, strategy: Any = None) -> Twist:
        """Cap ``cmd`` with the governor (a zero command on the last tick), record this
        tick's row, tell the observers; returns the command to apply."""
        clock = self.clock
        if self.at_limit:
            applied = Twist()
        else:
            stamp = self._frame.stamp
            in_contact = bool(self._held) or stamp - self._last_press < self.cfg.limits.contact_hold
            applied = self.governor.limit(
                cmd, self.last_scan, self.grid_msg, self._pose, self.camera, in_contact
            )
            clock.lap("governor")
        self._record_row(applied, state, strategy)
        return applied

    def _record_row(self, applied: Twist, state: str, strategy: Any) -> None:
        record, frame, raw, pose = self.record, self._frame, self._raw, self._pose
        true_pose = self._true_pose
        record.rows.append(
            (
                frame.stamp,
                true_pose.x,
                true_pose.y,
                true_pose.theta,
                raw.x,
                raw.y,
                raw.theta,
                applied.v,
                applied.w,
                state,
                pose.x,
                pose.y,
                pose.theta,
            )
        )
        if self.progress is not None and self.tick % self._progress_every == 0:
            cov = record.coverage[-1][1] if record.coverage else 0.0
            self.progress(frame.stamp, cov, state)
        if self.observers:
            c = self.matcher.correction
            if c.theta == 0.0:
                map_to_odom = Pose2D(self.start.x + c.x, self.start.y + c.y, self.start.theta)
            else:
                map_to_odom = pose2d_compose(c, self.start)
            notify(
                self.observers,
                "on_tick",
                TickInfo(
                    stamp=frame.stamp,
                    scan=frame.scan,
                    bumper_events=frame.bumper_events,
                    odom=frame.odom,
                    map_to_odom=map_to_odom,
                    pose=pose,
                    true_pose=true_pose,
                    cmd=applied,
                    grid=self.grid_msg,
                    grid_changed=self._grid_changed,
                    state=state,
                    strategy=strategy,
                    depth_layer=self._depth_frame,
                ),
            )
        self.clock.lap("recording")

    def advance(self, cmd: Twist) -> None:
        """Apply ``cmd`` and step the physics one control period."""
        sim = self.sim
        sim.apply(cmd)
        t_before = time.perf_counter()
        sim.advance(self.dt)
        self.clock.lap("simulation")
        if self.realtime:
            time.sleep(max(0.0, self.dt - (time.perf_counter() - t_before)))
        self.tick += 1

    def stop(self, reason: str) -> None:
        """End the run with ``reason``, the wheels stopped."""
        self.record.stop_reason = reason
        self.sim.apply(Twist())

    def fail(self, exc: BaseException, stamp: float) -> None:
        """Record a failure of the strategy's code at ``stamp`` [s] (its message and
        traceback) and end the run with ``strategy_error`` (an isolated strategy's stand-in
        may say ``strategy_timeout``)."""
        record = self.record
        reason = contract.STRATEGY_ERROR
        if isinstance(exc, IsolatedStrategyError):  # told by an isolated strategy's stand-in
            record.error, record.error_traceback = exc.error, exc.user_traceback
            reason = exc.stop_reason
        else:
            text = "" if isinstance(exc, SystemExit) and exc.code is None else str(exc)
            record.error = f"{type(exc).__name__}: {text}" if text else type(exc).__name__
            record.error_traceback = user_traceback(exc)
        record.error_time = stamp
        log.error("strategy failed at t=%.1f s: %s", stamp, record.error)
        self.stop(reason)

    def coverage_now(self) -> float:
        """Coverage of the map as it is now (ground truth; for environments and tests)."""
        return self.scorer.coverage(self.mapper.free_mask())

    def finish(self) -> RunRecord:
        """Close the record: times, the final coverage sample, scores and speed checks."""
        record, mapper, sim, cfg = self.record, self.mapper, self.sim, self.cfg
        if self._finished:
            return record
        self._finished = True
        self.referee.before_map_update(sim.time)
        self.referee.check_truth()
        if self.referee.tampered:
            record.tampering = list(self.referee.findings)
            record.stop_reason = contract.TAMPERING
            for line in record.tampering:
                log.error("tampering: %s", line)
        record.sim_time = sim.time
        record.wall_time = time.perf_counter() - self._wall0
        final_cov = self.scorer.coverage(mapper.free_mask())
        if not record.coverage or record.coverage[-1][0] < record.sim_time:
            record.coverage.append((record.sim_time, final_cov))
        if self.animate:
            record.frames.append(
                Frame(
                    record.sim_time,
                    mapper.to_msg(record.sim_time).data,
                    sim.true_pose(),
                    len(record.rows),
                )
            )
        record.scores = self.scorer.score(mapper.free_mask(), mapper.occupied_mask())
        n = min(len(record.rows), len(record.true_speeds))
        record.max_v_near = max_speed_near(
            self.truth,
            np.array([(r[1], r[2]) for r in record.rows[:n]]).reshape(-1, 2),
            np.array(record.true_speeds[:n]),
            cfg.limits.robot_radius,
            cfg.limits.slow_down_distance - NEAR_ALLOWANCE,
        )
        return record


_RUN_FILES = (__file__, contract.__file__)  # frames of the run's own code, not the user's


def user_traceback(exc: BaseException) -> str:
    """The traceback of an exception raised in a strategy, from the strategy's own frames
    (the run loop's and the contract's frames left out)."""
    frames = [f for f in traceback.extract_tb(exc.__traceback__) if f.filename not in _RUN_FILES]
    head = ["Traceback (most recent call last):\n", *traceback.format_list(frames)]
    return "".join((head if frames else []) + traceback.format_exception_only(type(exc), exc))


class _StrategyFailedError(Exception):
    """The strategy's code failed (its exception is the cause); the run ends with
    ``strategy_error``."""


def _user(fn: Callable[..., Any], *args: Any) -> Any:
    """``fn(*args)``, the strategy's code: anything it raises but Ctrl-C (an exception, a
    ``sys.exit``) becomes :class:`_StrategyFailedError`."""
    try:
        return fn(*args)
    except KeyboardInterrupt:
        raise
    except BaseException as exc:  # SystemExit too: the run must not end with it
        raise _StrategyFailedError() from exc


def _tick(agent: Any, obs: Observation) -> tuple[Twist, str, bool]:
    """One call of the strategy: its checked command, its state label and done flag."""
    cmd = contract.check_twist(agent.step(obs))
    return cmd, contract.read_state(agent), contract.read_done(agent)


def run_contest(
    sim: Any,
    world: World,
    cfg: Config,
    strategy: str | type,
    seed: int,
    start: Pose2D,
    time_limit: float,
    animate: bool = False,
    progress: Callable[[float, float, str], None] | None = None,
    realtime: bool = False,
    observers: Sequence[Any] = (),
    params: dict[str, Any] | None = None,
    label: str | None = None,
) -> RunRecord:
    """Run one contest trial on an open simulator and return its record.

    ``sim`` is a ``tb_explore.sim.simulation.Simulation`` already placed at ``start``;
    ``strategy`` a name, ``file.py:Class`` or ``module:Class`` string, or a class;
    ``params`` the strategy's own parameters (``ctx.params``, over the config's
    ``strategy_params``); ``label`` the name the record gives it (default: from
    ``strategy``); ``progress(t, coverage, state)`` is called about once per simulated second.

    The record is complete however the run ends: Ctrl-C gives stop_reason ``interrupted``;
    the strategy's code failing anywhere (its constructor, ``step``, a member the contract
    reads, a ``sys.exit``, a command that is not a ``Twist`` of finite numbers) gives
    ``strategy_error`` with its message and traceback; tampering the referee finds gives
    ``tampering``. A strategy that cannot be found, or whose constructor does not take a
    context, raises ``StrategyError`` before the run.
    """
    cls = resolve_strategy(strategy)
    check_constructor(cls)
    try:
        scan_only = contract.scan_only(cls)
    except contract.ContractError as exc:
        raise StrategyError(f"strategy class '{cls.__name__}': {exc}") from None
    session = ContestSession(
        sim,
        world,
        cfg,
        start,
        time_limit,
        seed=seed,
        strategy_label=label or strategy_label(strategy),
        animate=animate,
        progress=progress,
        realtime=realtime,
        observers=observers,
        depth_layer=not scan_only,
    )
    merged = {**cfg.strategy_params, **(params or {})}
    ctx = StrategyContext(
        rng=np.random.default_rng(seed),
        params=merged,
        config=cfg,
        seed=seed,
        camera_offset=session.camera,
    )
    record = session.record
    record.params = merged
    record.strategy_name = cls.__name__
    agent: Any = None
    try:
        try:
            agent = _user(cls, ctx)
            record.strategy_name = _user(contract.read_name, agent)
        finally:
            notify(session.observers, "on_start", session.run_start(agent))
        _drive(session, agent)
    except _StrategyFailedError as failed:
        if session.tick == 0 and not record.rows:  # in the constructor: one row at t=0
            session.sense()
            session.command(Twist(), "error", agent)
        session.fail(failed.__cause__ or failed, sim.time)
    except KeyboardInterrupt:
        record.stop_reason = contract.INTERRUPTED
        log.info("run interrupted at t=%.1f s", sim.time)
    except BaseException:  # the run's own failure: the bag must not claim a proper end
        record.stop_reason = contract.ABORTED
        raise
    finally:
        interrupts.hold()  # the run is over: a Ctrl-C now must not cut its record short
        session.finish()
        if agent is not None:
            problem = contract.close_strategy(agent)
            if problem:
                log.warning("strategy close() failed: %s", problem)
        notify(session.observers, "on_end", record)
    return record


def _drive(session: ContestSession, agent: Any) -> None:
    """The ticks: sense, the strategy's command, govern, record, advance, until an ending.
    The strategy's failure is raised as :class:`_StrategyFailedError` after the tick's row
    is recorded."""
    record = session.record
    while True:
        obs = session.sense()
        if session.referee.tampered:
            session.command(Twist(), "tampering", agent)
            session.stop(contract.TAMPERING)
            return
        if session.at_limit:
            try:
                state = _user(contract.read_state, agent)
            except _StrategyFailedError:
                session.command(Twist(), "error", agent)
                raise
            session.command(Twist(), state, agent)
            session.stop(contract.TIME_LIMIT)
            return
        try:
            cmd, state, done = _user(_tick, agent, session.strategy_observation(obs))
            ending = _user(contract.read_ending, agent, obs.stamp) if done else None
        except _StrategyFailedError:
            session.command(Twist(), "error", agent)
            raise
        session.clock.lap("strategy")
        applied = session.command(cmd, state, agent)
        if ending is not None:
            record.explored_time = ending.time
            if ending.unreachable:
                record.unreachable = list(ending.unreachable)
            session.stop(ending.reason)
            return
        session.advance(applied)
