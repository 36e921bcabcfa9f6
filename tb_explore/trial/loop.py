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
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tb_explore.config import Config
from tb_explore.control.base import Observation
from tb_explore.control.governor import SpeedGovernor
from tb_explore.core.geometry import pose2d_compose, to_world
from tb_explore.core.grid import BUMPER_DIRECTIONS, OccupancyMapper, bump_point
from tb_explore.core.scanmatch import ScanMatcher
from tb_explore.errors import StartPoseError, StrategyError
from tb_explore.msgs import BumperState, Header, Odometry, Pose, Pose2D, Twist
from tb_explore.strategy import StrategyContext, strategy_done, strategy_name, strategy_state
from tb_explore.trial.checks import world_warnings
from tb_explore.trial.hooks import RunStart, TickInfo, notify
from tb_explore.trial.metrics import Scorer, Scores, max_speed_near
from tb_explore.trial.registry import build_strategy, resolve_strategy, strategy_label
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
    strategy_name: str = ""  # the strategy's own name (its ``name``, else its class name)
    params: dict[str, Any] = field(default_factory=dict)  # the strategy's ctx.params
    error: str | None = None  # a strategy failure: "ExceptionType: message"
    error_traceback: str | None = None  # ... and the user's traceback
    # frontiers the strategy found but could not reach: (x [m], y [m], length [m]) each
    unreachable: list[tuple[float, float, float]] | None = None
    world_warnings: list[str] = field(default_factory=list)  # loader, simulator, map size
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


STOP_REASONS_EXPLORED = ("explored", "explored_unreachable_left")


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
        self.mapper = OccupancyMapper(cfg.mapper, center=(start.x, start.y))
        mapper = self.mapper
        self.matcher = ScanMatcher(cfg.scan_match, mapper.origin, mapper.resolution, mapper.shape)
        self.truth = ground_truth(world, resolution=cfg.mapper.resolution)
        xmin, xmax, ymin, ymax = self.truth.extent
        if not (xmin <= start.x <= xmax and ymin <= start.y <= ymax):
            raise StartPoseError(
                f"start pose ({start.x:g}, {start.y:g}) is outside the world "
                f"(x {xmin:.2f}..{xmax:.2f}, y {ymin:.2f}..{ymax:.2f} m)"
            )
        self.scorer = Scorer(
            self.truth, (start.x, start.y), mapper.origin, mapper.resolution, mapper.shape
        )
        self.record = RunRecord(
            world, self.truth, strategy_label, seed, start, time_limit, mapper=mapper
        )
        built = tuple(getattr(getattr(sim, "built", None), "warnings", ()))
        self.record.world_warnings = world_warnings(world, cfg, start, built)
        for line in self.record.world_warnings:
            if line not in world.warnings and line not in built:  # the others are logged
                log.warning("%s", line)
        self.camera = sim.camera_offset()
        self.dt = 1.0 / cfg.sim.control_hz
        self.n_ticks = int(round(time_limit * cfg.sim.control_hz))
        self._cov_every = max(1, int(round(cfg.run.coverage_period * cfg.sim.control_hz)))
        self._anim_every = max(1, int(round(cfg.run.animate_period * cfg.sim.control_hz)))
        self._progress_every = max(1, int(round(cfg.sim.control_hz)))
        self._wall0 = time.perf_counter()
        self._last_true = sim.true_pose()
        self.last_scan = None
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
        if frame.scan is not None:
            self.matcher.update(frame.scan, pose2d_compose(raw, self.camera))
        offset = (float(self.matcher.offset[0]), float(self.matcher.offset[1]))
        odom = odom_in_world(frame.odom, self.start, offset)
        pose = odom.pose2d
        if frame.scan is not None:
            self.last_scan = frame.scan
            mapper.update(frame.scan, pose2d_compose(pose, self.camera))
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
        self._grid_changed = frame.scan is not None or bool(frame.bumper_events)
        if self._grid_changed:
            self.grid_msg = mapper.to_msg(stamp)
        clock.lap("mapping")
        true_pose = sim.true_pose()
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
        clock.lap("metrics")
        self._frame, self._raw, self._odom, self._pose = frame, raw, odom, pose
        self._true_pose = true_pose
        return Observation(
            stamp, self.last_scan, frame.bumper_events, odom, self.grid_msg, self.camera
        )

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
            )
        )
        if self.progress is not None and self.tick % self._progress_every == 0:
            cov = record.coverage[-1][1] if record.coverage else 0.0
            self.progress(frame.stamp, cov, state)
        if self.observers:
            offset = self.matcher.offset
            map_to_odom = Pose2D(
                self.start.x + float(offset[0]), self.start.y + float(offset[1]), self.start.theta
            )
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

    def coverage_now(self) -> float:
        """Coverage of the map as it is now (ground truth; for environments and tests)."""
        return self.scorer.coverage(self.mapper.free_mask())

    def finish(self) -> RunRecord:
        """Close the record: times, the final coverage sample, scores and speed checks."""
        record, mapper, sim, cfg = self.record, self.mapper, self.sim, self.cfg
        if self._finished:
            return record
        self._finished = True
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


def user_traceback(exc: BaseException) -> str:
    """The traceback of an exception raised in a strategy, from the strategy's own frames."""
    tb = exc.__traceback__
    while tb is not None and tb.tb_frame.f_code.co_filename == __file__:
        tb = tb.tb_next  # drop the run loop's frames
    return "".join(traceback.format_exception(type(exc), exc, tb))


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
    Ctrl-C ends the run early with stop_reason ``interrupted``; an exception in the strategy
    ends it with ``strategy_error``; the record is complete either way. A strategy
    that cannot be found or built, or whose ``step`` returns something other than a
    ``Twist``, raises ``StrategyError``.
    """
    cls = resolve_strategy(strategy)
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
    )
    merged = {**cfg.strategy_params, **(params or {})}
    ctx = StrategyContext(
        rng=np.random.default_rng(seed),
        params=merged,
        config=cfg,
        seed=seed,
        camera_offset=session.camera,
    )
    agent = build_strategy(cls, ctx)
    record = session.record
    record.strategy_name = strategy_name(agent)
    record.params = merged
    notify(session.observers, "on_start", session.run_start(agent))
    try:
        while True:
            obs = session.sense()
            if session.at_limit:
                session.command(Twist(), strategy_state(agent), agent)
                session.stop("time_limit")
                break
            try:
                cmd = agent.step(obs)
            except Exception as exc:  # the user's bug: end the run, keep what it has
                record.error = f"{type(exc).__name__}: {exc}"
                record.error_traceback = user_traceback(exc)
                session.command(Twist(), "error", agent)
                session.stop("strategy_error")
                log.error("strategy failed at t=%.1f s: %s", obs.stamp, record.error)
                break
            session.clock.lap("strategy")
            if not isinstance(cmd, Twist):
                raise StrategyError(
                    f"strategy '{record.strategy_name}': step() returned "
                    f"{type(cmd).__name__}, expected a tb_explore.Twist (at t={obs.stamp:.1f} s)"
                )
            applied = session.command(cmd, strategy_state(agent), agent)
            if strategy_done(agent):
                reason = getattr(agent, "stop_reason", "explored")
                record.explored_time = getattr(agent, "done_time", None) or obs.stamp
                unreachable = getattr(agent, "unreachable", None)
                if unreachable:
                    record.unreachable = [tuple(map(float, u)) for u in unreachable]
                session.stop(reason if reason in STOP_REASONS_EXPLORED else "explored")
                break
            session.advance(applied)
    except KeyboardInterrupt:
        record.stop_reason = "interrupted"
        log.info("run interrupted at t=%.1f s", sim.time)
    finally:
        session.finish()
        close = getattr(agent, "close", None)
        if callable(close):
            try:
                close()
            except Exception as exc:
                log.warning("strategy close() failed: %s: %s", type(exc).__name__, exc)
        notify(session.observers, "on_end", record)
    return record
