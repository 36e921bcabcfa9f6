"""Configuration: a tree of frozen dataclasses, defaults declared once, YAML parsed at the edge.

Every constant of the simulation, the sensors, the contest rules, the mapper and the
strategies lives here. ``load_config`` reads a YAML file whose nested keys mirror this tree
(``limits: {max_linear: 0.2}``); an unknown key or a value of the wrong type or range raises
``ConfigError`` naming the key and suggesting the closest valid one. A numeric field's range
is declared with its default (``bounded(default, Bounds)``); without one it must be positive.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from tb_explore.errors import ConfigError
from tb_explore.msgs import CameraInfo


@dataclass(frozen=True)
class Bounds:
    """The values a numeric config key accepts (besides being finite): above ``low`` (or at
    it, when ``low_closed``) and below ``high`` (or at it, when ``high_closed``); ``None`` is
    unbounded. ``rule`` is what a refusal says the value must be."""

    rule: str
    low: float | None = None
    high: float | None = None
    low_closed: bool = False
    high_closed: bool = False

    def admits(self, value: float) -> bool:
        """True when ``value`` lies within these bounds."""
        if self.low is not None and (
            value < self.low or (value == self.low and not self.low_closed)
        ):
            return False
        return self.high is None or value < self.high or (value == self.high and self.high_closed)


POSITIVE = Bounds("must be positive", low=0.0)  # every numeric key without bounds of its own
NON_NEGATIVE = Bounds("must be 0 or more", low=0.0, low_closed=True)
NEGATIVE = Bounds("must be negative", high=0.0)
FINITE = Bounds("must be a finite number")  # any finite value
FRACTION = Bounds("must be above 0 and at most 1", low=0.0, high=1.0, high_closed=True)
SHARE = Bounds("must be between 0 and 1", low=0.0, high=1.0, low_closed=True, high_closed=True)
RIGHT_ANGLE_OPEN = Bounds("must be from 0 up to below 90 deg", low=0.0, high=90.0, low_closed=True)
ACUTE_ANGLE = Bounds("must be above 0 and below 90 deg", low=0.0, high=90.0)

_BOUNDS = "tb_explore.bounds"  # the dataclass field metadata key that holds a field's Bounds


def bounded(default: Any, bounds: Bounds) -> Any:
    """A config field with ``default`` that accepts only values within ``bounds`` (a numeric
    field declared without it must be positive)."""
    return field(default=default, metadata={_BOUNDS: bounds})


@dataclass(frozen=True)
class SimConfig:
    """Physics and sensor rates."""

    physics_hz: float = 240.0  # [Hz] physics step rate
    control_hz: float = 10.0  # [Hz] controller tick (the contest node's loop rate)
    scan_hz: float = 10.0  # [Hz] depth render + scan conversion
    bumper_hz: float = 50.0  # [Hz] bumper sampling (events on change only)
    cmd_timeout: float = 0.6  # [s] commands older than this are zeroed, as on the Kobuki
    wheel_max_force: float = 5.0  # [N*m] motor torque limit for velocity control
    # [s] the wheel motors reach a new target speed linearly over this time (the drive's
    # own acceleration; 0: in one physics step), a bumper stop included
    wheel_ramp: float = bounded(0.1, NON_NEGATIVE)
    bumper_stop: bool = True  # a new bumper press sets the wheels ramping to rest (at the
    # 50 Hz bumper sample), until the next command, as kobuki_safety_controller does on a
    # real TurtleBot; without it the wheels push on for up to a control tick and slip
    solver_iterations: int = 50  # PyBullet constraint solver iterations
    solver_residual: float = 1e-7  # solver stops early below this residual (PyBullet default)


_KINECT = CameraInfo()  # the Kinect's pinhole figures, declared once in msgs.CameraInfo


@dataclass(frozen=True)
class CameraConfig:
    """Kinect depth camera (gazebo_ros_openni_kinect figures)."""

    width: int = _KINECT.width  # [px]
    height: int = _KINECT.height  # [px]
    fx: float = _KINECT.fx  # [px]
    fy: float = _KINECT.fy  # [px]
    cx: float = _KINECT.cx  # [px]
    cy: float = _KINECT.cy  # [px]
    clip_near: float = 0.05  # [m] render near plane
    clip_far: float = 8.0  # [m] render far plane
    min_depth: float = 0.4  # [m] published depth is NaN at or below this
    max_depth: float = 5.0  # [m] published depth is NaN at or above this


@dataclass(frozen=True)
class ScanConfig:
    """depthimage_to_laserscan parameters (TurtleBot launch settings)."""

    scan_height: int = 10  # [rows] around cy
    range_min: float = 0.45  # [m]
    range_max: float = 10.0  # [m]


@dataclass(frozen=True)
class BumperConfig:
    """Kobuki bumper geometry."""

    z_min: float = 0.01  # [m] lowest contact height above base_link that counts
    z_max: float = 0.13  # [m] highest contact height above base_link that counts
    center_half_angle_deg: float = 30.0  # [deg] CENTER covers [-this, +this]
    side_max_angle_deg: float = 90.0  # [deg] LEFT/RIGHT end here; behind is ignored
    release_gap: float = 0.002  # [m] a pressed bumper releases once its contact is this far


@dataclass(frozen=True)
class LimitsConfig:
    """The contest's speed zones and the velocity smoother the governor applies to every
    command (tb_explore/control/governor.py)."""

    max_linear: float = 0.25  # [m/s] free-space linear cap
    slow_linear: float = 0.1  # [m/s] linear cap near an obstacle
    max_angular: float = math.pi / 6  # [rad/s] yaw-rate cap everywhere
    slow_down_distance: float = 0.3  # [m] from the robot's edge to a scan return, an
    # occupied or an unknown map cell: nearer than this is the slow zone
    robot_radius: float = 0.178  # [m] Kobuki base radius (the edge used above)
    contact_linear: float = 0.08  # [m/s] linear cap while a bumper is pressed
    contact_angular: float = 0.42  # [rad/s] yaw-rate cap while a bumper is pressed
    contact_hold: float = 1.0  # [s] the contact caps last this long after the last press
    linear_accel: float = 0.5  # [m/s^2] largest rise of |v| per second
    linear_decel: float = 1.5  # [m/s^2] largest fall of |v| per second the smoother imposes
    angular_accel: float = 1.0  # [rad/s^2] largest rise of |w| per second
    angular_decel: float = 3.2  # [rad/s^2] largest fall of |w| per second the smoother imposes
    linear_deadband: float = bounded(0.001, NON_NEGATIVE)  # [m/s] smaller |v| is sent as 0
    angular_deadband: float = bounded(0.001, NON_NEGATIVE)  # [rad/s] smaller |w| is sent as 0


@dataclass(frozen=True)
class MapperConfig:
    """Log-odds occupancy grid fed by the scan from the odometry pose."""

    resolution: float = 0.05  # [m/cell]
    # [m] side of a square map centred on the start pose; 0 (the default): the map is fitted
    # to the world, its ground-truth extent plus fit_margin on every side
    size: float = bounded(0.0, NON_NEGATIVE)
    fit_margin: float = bounded(1.0, NON_NEGATIVE)  # [m] a fitted map's border beyond the world
    usable_range: float = 6.0  # [m] beams are cut here and then mark no endpoint
    l_free: float = bounded(-0.4, NEGATIVE)  # log-odds added to cells a beam passes through
    l_occ: float = 0.85  # log-odds added to a beam's endpoint cell
    l_bump: float = 3.0  # log-odds added where a bumper hit
    l_min: float = bounded(-4.0, NEGATIVE)  # clamp
    l_max: float = 4.0  # clamp
    occupied_threshold: float = bounded(0.65, FRACTION)  # probability above which: occupied
    free_threshold: float = bounded(0.196, FRACTION)  # probability below which: free
    bump_halfwidth: float = 0.05  # [m] a bump marks this far either side along the edge
    bump_sticky: bool = True  # beams never clear cells a bumper hit (low obstacles)
    hit_push: float = 0.025  # [m] a return's endpoint is marked this far beyond its range
    # [deg] returns meeting a surface at up to this incidence (from the range slope) are
    # pushed hit_push along the surface normal, i.e. hit_push / cos(incidence) along the
    # beam; steeper ones (edges, grazing hits) keep hit_push along the beam. 0 = off.
    push_max_incidence: float = bounded(60.0, RIGHT_ANGLE_OPEN)
    # Center rule: where a return's surface normal is known (a smooth surface, or one side
    # up to push_max_incidence), its endpoint is the first cell along the beam whose centre
    # lies behind the face, searched up to center_walk [m] beyond the return (else the push
    # above): a cell is occupied when its centre is inside the obstacle.
    center_rule: bool = True
    center_walk: float = 0.2
    push_slope_span: int = 4  # [beams] baseline of the range slope, each side
    # Returns meeting a surface at more than grazing_from [deg] add l_occ x cos(incidence) /
    # cos(grazing_from) to their endpoint cell, at least l_occ x grazing_weight (1 = off):
    # one grazing return per scan would otherwise keep the cell in front of a face occupied.
    grazing_from: float = bounded(60.0, RIGHT_ANGLE_OPEN)
    grazing_weight: float = bounded(0.25, FRACTION)


# [m] the depth layer's floor margin: above 0, at most 0.1 m (a taller margin hides the
# low obstacles the layer is for)
FLOOR_MARGIN = Bounds("must be above 0 and at most 0.1 m", low=0.0, high=0.1, high_closed=True)
# [Hz] the depth layer's render rate: above 0, at most the Kinect's 20 Hz
DEPTH_RATE = Bounds("must be above 0 and at most 20 Hz", low=0.0, high=20.0, high_closed=True)


@dataclass(frozen=True)
class DepthLayerConfig:
    """The depth obstacle layer: the depth image's rows below the scan band, rendered at a
    lower resolution and rate, projected to 3-D and marked in the robot's map where they
    lie between the floor margin and the robot's height (on by default; a strategy that
    declares ``scan_only``, as random-walk does, runs without it)."""

    enabled: bool = True  # render the lower rows and mark what they see in the map
    rate_hz: float = bounded(2.0, DEPTH_RATE)  # [Hz] renders per simulated second
    width: int = 80  # [px] image width; must divide camera.width (80: every 8th pixel)
    # [rows] of that image rendered, from the first one wholly below the scan band (23 at
    # 80 px: full rows 248-431; lower, the Kinect sees the robot's own plate)
    rows: int = 23
    floor_margin: float = bounded(0.04, FLOOR_MARGIN)  # [m] points at or below: the floor
    max_height: float = 0.41  # [m] points above (the robot passes under them) are dropped
    max_range: float = 3.0  # [m] points farther from the camera (along the floor) are dropped
    # [m] a point with a scan return at most this far beyond it (same bearing) is the
    # scan's to map (the foot of a wall), not the layer's
    scan_margin: float = 0.1
    l_mark: float = 2.0  # log-odds a depth-marked cell is raised to (at least)
    # free the cells whose floor the image sees (within max_range), as a beam crossing
    # them would (decisions.md D-151)
    free_floor: bool = True


@dataclass(frozen=True)
class DepthImageConfig:
    """The depth image in the strategy's observation (``obs.depth``; the Gymnasium env's
    ``include_depth`` turns it on): the whole camera image, decimated to ``width`` columns,
    rendered ``rate_hz`` times a simulated second, and only when ``enabled``."""

    enabled: bool = False  # render it for the strategy (off: nothing is rendered for it)
    width: int = 160  # [px] must divide camera.width (160: every 4th pixel, 160 x 120)
    rate_hz: float = bounded(5.0, DEPTH_RATE)  # [Hz] renders per simulated second


@dataclass(frozen=True)
class ScanMatchConfig:
    """Scan matching against the run's own returns (core/scanmatch.py): the position, and the
    heading too when the gyro drifts."""

    enabled: bool = True
    gain: float = bounded(0.3, FRACTION)  # share of each scan's least-squares step taken
    max_step: float = 0.005  # [m] largest offset change per scan
    min_count: int = 10  # returns a cell must hold before it is matched against
    max_count: int = 40  # a cell's reference is frozen at this many returns
    settle_residual: float = 0.004  # [m] RMS fit a matched scan needs to join the reference
    min_returns: int = 30  # matched returns (per constrained direction) a step needs
    max_residual: float = 0.12  # [m] returns farther from their paired face are ignored
    huber_residual: float = 0.03  # [m] pairs farther than this weigh this / residual
    search_cells: int = bounded(2, NON_NEGATIVE)  # [cells] faces sought this far along a normal
    max_incidence_deg: float = bounded(70.0, ACUTE_ANGLE)  # [deg] steeper: unreliable normals
    max_range: float = 3.0  # [m] farther returns are not matched
    min_normal_agreement: float = bounded(0.9, FRACTION)  # least mean of a cell's unit normals
    slope_span: int = 4  # [beams] baseline of the range slope, each side
    # with a drifting gyro the heading is matched too: a turn weighs as a shift of this arm
    yaw_lever: float = 1.0  # [m]
    max_yaw_step_deg: float = 0.1  # [deg] largest heading change per scan


@dataclass(frozen=True)
class SlamConfig:
    """Loop closures on a pose graph (core/loopclosure.py, core/posegraph.py; the optional
    ``slam`` extra, GTSAM): keyframes of the scan-matched pose, closures verified by
    matching scans against an old keyframe's, the map moved when they move the poses."""

    # None (the default): on when GTSAM is installed and the heading drifts (a noisy gyro);
    # true without GTSAM is an error naming ``pip install "tb_explore[slam]"``
    loop_closure: bool | None = None
    keyframe_spacing: float = 0.4  # [m] travel that makes a new keyframe
    keyframe_angle_deg: float = 12.0  # [deg] or turn
    map_scan_spacing: float = 0.1  # [m] scans kept for the closure checks: this far apart
    map_scan_angle_deg: float = 4.0  # [deg] or turned this much
    closure_radius: float = 1.0  # [m] old keyframes this close are closure candidates
    closure_max_heading_deg: float = 60.0  # [deg] and facing within this (the Kinect's FOV)
    closure_skip_recent: int = 25  # [keyframes] the latest ones are no candidates
    closure_every: int = 2  # [keyframes] at most one closure attempt this often
    closure_submap: int = 3  # [keyframes] either side of the old one build its reference
    closure_min_inliers: int = 150  # matched returns an accepted closure needs
    closure_max_rms: float = 0.02  # [m] RMS point-to-plane residual it may keep
    # least weight (matched returns) along its weakest direction (x, y, turn x 1 m)
    closure_min_constraint: float = 25.0
    closure_max_correction: float = 0.5  # [m] largest shift a closure may propose
    closure_sigma_xy: float = 0.01  # [m] closure factor sigma
    closure_sigma_yaw_deg: float = 0.3  # [deg]
    closure_huber: float = 1.345  # [sigmas] Huber threshold of the closure factors
    odom_floor_xy: float = 0.002  # [m] smallest between-factor sigma
    odom_floor_yaw_deg: float = 0.2  # [deg]
    rebuild_threshold: float = 0.04  # [m] keyframe moves that rebuild the map
    rebuild_interval: float = 30.0  # [s] simulated, at least between rebuilds


@dataclass(frozen=True)
class RandomWalkConfig:
    """The seed team's weighted random walk (their globals.h / explore.cpp constants)."""

    explore_step: float = 0.75  # [m] longest forward step
    wall_clearance: float = 0.1  # [m] kept from the nearest return
    slow_down_dist: float = 0.3  # [m] below this remaining, explore slowly
    fast_move: float = 0.25  # [m/s]
    slow_move: float = 0.1  # [m/s]
    fast_spin: float = math.pi / 6  # [rad/s]
    scan_chance: float = bounded(0.3, FRACTION)  # probability of a 360 deg scan after a step
    min_deflection_deg: float = bounded(50.0, FINITE)  # [deg] smallest random turn when blocked
    max_deflection_deg: float = 135.0  # [deg] largest random turn
    deflection_weight: float = bounded(3.0, FINITE)  # power skewing random turns to the low end
    scan_steps: int = 12  # stops in a full scan turn
    laser_window_deg: float = 10.0  # [deg] half-width of the window for the nearest range
    bumper_retreat_dist: float = 0.1  # [m]
    bumper_retreat_speed: float = 0.25  # [m/s]
    bumper_side_turn: float = math.pi / 4  # [rad] after a LEFT or RIGHT hit
    bumper_center_turn: float = math.pi / 2  # [rad] after a CENTER hit
    laser_dead_zone: float = 0.46  # [m] a nearest range below this counts as a contact
    laser_far_border: float = 1.5  # [m] a NaN run whose valid neighbours are all this far is free
    far_range: float = 5.0  # [m] distance scored for a window with nothing in range
    range_from_front: bool = True  # measure free distance from the front edge (seed: camera)
    bumper_repeat_while_held: bool = True  # redo the bumper move if still pressed after it
    stall_timeout: float = 5.0  # [s] commanded motion without odometry progress -> back off


@dataclass(frozen=True)
class CostmapConfig:
    """The Navigator's costmap (``nav.costmap``): obstacle memory, bump marks and inflation
    (the occupancy thresholds are the map's, ``mapper.*``)."""

    obstacle_memory: float = 1.0  # log-odds kept above which cells stay obstacles
    lethal_padding: float = 0.03  # [m] added to the robot radius around bump marks, and to
    # the window around the robot where an escape from lethal cells is planned
    bump_mark_halfwidth: float = 0.2  # [m] virtual wall either side of a bumper hit
    bump_mark_depth: float = 0.1  # [m] and this deep beyond the robot's edge
    inflation_margin: float = 0.07  # [m] added to the robot radius in the costmap
    # [m] beyond the margin, plans pay less the farther from walls (0.3: the penalty reaches
    # past the governor's 0.1 m/s zone, 0.3 m from the robot's edge, so plans keep to the
    # 0.25 m/s lane where there is room)
    wall_falloff: float = 0.3
    unknown_cost: float = 4.0  # extra cost per unknown cell crossed by a plan
    escape_cost: float = 40.0  # cost of lethal cells around the robot, so it can plan out


@dataclass(frozen=True)
class PlannerConfig:
    """The Navigator's planning (``nav.planner``)."""

    replan_period: float = 1.0  # [s] go_to replans (and the frontier search runs) this often
    path_check_distance: float = 0.6  # [m] path ahead re-checked for obstacles every tick


@dataclass(frozen=True)
class FollowerConfig:
    """The Navigator's path follower (``nav.follower``); speeds and radius are ``limits.*``."""

    lookahead: float = 0.35  # [m] pure-pursuit lookahead
    turn_in_place_deg: float = 60.0  # [deg] heading error above which the robot turns in place
    arc_check_time: float = 0.6  # [s] the followed arc is checked this far ahead (0: off)
    arc_clearance: float = 0.02  # [m] gap to a remembered obstacle the arc must keep
    contact_turn_timeout: float = 4.0  # [s] a held bumper stops forward driving this long
    approach_gain: float = 0.8  # [1/s] speed = gain * remaining distance near the goal
    min_approach_speed: float = 0.08  # [m/s] the approach slow-down never goes below this

    @property
    def turn_in_place(self) -> float:
        """``turn_in_place_deg`` in [rad]."""
        return math.radians(self.turn_in_place_deg)


@dataclass(frozen=True)
class RecoveryConfig:
    """The Navigator's recovery behaviours (``nav.recovery``): the back-off after a bump and
    the recovery manoeuvre (back off farther, then turn)."""

    backoff_distance: float = 0.15  # [m] reverse this far after a bumper hit
    backoff_speed: float = 0.1  # [m/s]
    backoff_timeout: float = 3.0  # [s] give up reversing after this long
    bump_turn_deg: float = 45.0  # [deg] turn away from a hit when there is no room behind
    recovery_turn_deg: float = 90.0  # [deg] turn after a stuck back-off
    recovery_extra: float = 0.05  # [m] a recovery backs off this much more than a bump's
    turn_tolerance_deg: float = 5.0  # [deg] a recovery turn this close to its target is done

    @property
    def bump_turn(self) -> float:
        """``bump_turn_deg`` in [rad]."""
        return math.radians(self.bump_turn_deg)

    @property
    def recovery_turn(self) -> float:
        """``recovery_turn_deg`` in [rad]."""
        return math.radians(self.recovery_turn_deg)

    @property
    def turn_tolerance(self) -> float:
        """``turn_tolerance_deg`` in [rad]."""
        return math.radians(self.turn_tolerance_deg)


@dataclass(frozen=True)
class GoalConfig:
    """The Navigator's go_to task (``nav.goal``): arrival and facing."""

    goal_tolerance: float = 0.25  # [m] go_to arrives this close
    face_tolerance_deg: float = 10.0  # [deg] facing this well is enough

    @property
    def face_tolerance(self) -> float:
        """``face_tolerance_deg`` in [rad]."""
        return math.radians(self.face_tolerance_deg)


@dataclass(frozen=True)
class ProgressConfig:
    """The Navigator's progress monitor (``nav.progress``): whether the robot moves when told
    to (else a recovery), and whether a go_to / follow_path task gets on (else it fails)."""

    stuck_timeout: float = 8.0  # [s] no motion while commanding motion: recover
    stuck_distance: float = 0.05  # [m] less motion than this ...
    stuck_rotation: float = 0.15  # [rad] ... and less rotation than this counts as stuck
    commanding_linear: float = 0.02  # [m/s] commands above these count as asking for motion
    commanding_angular: float = 0.05  # [rad/s]
    no_progress_timeout: float = 20.0  # [s] a task without progress fails ("no progress")
    progress_distance: float = 0.1  # [m] the path left this much shorter than at the last progress
    progress_cells: int = 20  # newly known map cells that count as progress towards a goal


@dataclass(frozen=True)
class NavConfig:
    """The Navigator's sections (tb_explore/control/nav)."""

    costmap: CostmapConfig = field(default_factory=CostmapConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    follower: FollowerConfig = field(default_factory=FollowerConfig)
    recovery: RecoveryConfig = field(default_factory=RecoveryConfig)
    goal: GoalConfig = field(default_factory=GoalConfig)
    progress: ProgressConfig = field(default_factory=ProgressConfig)


@dataclass(frozen=True)
class ExploreConfig:
    """The frontier goal choice (``explore``, tb_explore/control/explore): which frontier to
    drive to, when to switch, what to blacklist."""

    min_frontier_size: float = 0.15  # [m] frontiers shorter than this are dropped
    goal_radius: float = 0.35  # [m] a frontier's goal cell lies at most this far from it
    distance_weight: float = 1.0  # cost per metre of path
    gain_weight: float = 0.6  # reward per metre of frontier
    turn_weight: float = 0.3  # cost per radian of initial turn
    max_gain: float = 3.0  # [m] frontier length counted at most in the goal cost
    commit_ratio: float = bounded(0.7, FRACTION)  # a new goal's cost must be below this share
    switch_margin: float = 0.3  # [m] a new goal must also beat the current one by this
    candidates_planned: int = 3  # best frontiers given an A* plan per replan
    blacklist_radius: float = 0.5  # [m]
    blacklist_change_cells: int = 15  # map cells changing class that lift a blacklist entry
    max_bumps_per_goal: int = 2  # bumper hits before a goal is blacklisted
    max_arrivals_per_goal: int = 2  # arrivals at one frontier before it is blacklisted
    goal_match: float = 0.3  # [m] beyond goal_radius, a frontier this near a goal is the same
    # [m] frontiers are sought in the window of this half-side around the robot first, over
    # the whole map only when none is reachable there (0: always the whole map)
    search_radius: float = bounded(10.0, NON_NEGATIVE)
    interior_clearance: float = 0.3  # [m] unknown cells this near obstacles are "inside" them
    interior_depth: float = 0.5  # [m] how far behind a frontier the unknown space is examined
    interior_penalty: float = 8.0  # [m] cost added to a frontier leading only inside obstacles
    # ... and obstacles make at least this share of the known cells around that space (0: the
    # share is not required)
    interior_share: float = bounded(0.0, SHARE)
    # [s] interior frontiers are given up (until a sound frontier is reached again) when
    # chasing them grew the known map by less than interior_min_growth over this long
    # (0: never)
    interior_patience: float = bounded(120.0, NON_NEGATIVE)
    interior_min_growth: float = bounded(0.0005, SHARE)  # share of the known map's cells


@dataclass(frozen=True)
class FrontierConfig:
    """The frontier strategy's own keys (``frontier``): its opportunistic spins and facing.
    Its goal choice is ``explore``, its Navigator's keys are ``nav``."""

    spin_unknown_fraction: float = 0.3  # unknown share near the robot that pays for a spin
    spin_radius: float = 1.5  # [m] disc in which that share is measured
    spin_min_interval: float = 30.0  # [s] between opportunistic spins
    spin_min_distance: float = 1.0  # [m] from the last spin's place for another one
    face_min_distance: float = 0.15  # [m] a frontier centroid nearer than this is not faced


# Keys that moved out of ``frontier`` into the sections above (issue 30, decisions.md
# D-133): old dotted key -> new one, so that the refusal names the new key exactly
MOVED_KEYS: dict[str, str] = {
    "frontier.obstacle_memory": "nav.costmap.obstacle_memory",
    "frontier.lethal_padding": "nav.costmap.lethal_padding",
    "frontier.bump_mark_halfwidth": "nav.costmap.bump_mark_halfwidth",
    "frontier.bump_mark_depth": "nav.costmap.bump_mark_depth",
    "frontier.inflation_margin": "nav.costmap.inflation_margin",
    "frontier.wall_falloff": "nav.costmap.wall_falloff",
    "frontier.unknown_cost": "nav.costmap.unknown_cost",
    "frontier.replan_period": "nav.planner.replan_period",
    "frontier.path_check_distance": "nav.planner.path_check_distance",
    "frontier.lookahead": "nav.follower.lookahead",
    "frontier.turn_in_place_deg": "nav.follower.turn_in_place_deg",
    "frontier.arc_check_time": "nav.follower.arc_check_time",
    "frontier.arc_clearance": "nav.follower.arc_clearance",
    "frontier.contact_turn_timeout": "nav.follower.contact_turn_timeout",
    "frontier.backoff_distance": "nav.recovery.backoff_distance",
    "frontier.backoff_speed": "nav.recovery.backoff_speed",
    "frontier.backoff_timeout": "nav.recovery.backoff_timeout",
    "frontier.bump_turn_deg": "nav.recovery.bump_turn_deg",
    "frontier.recovery_turn_deg": "nav.recovery.recovery_turn_deg",
    "frontier.stuck_timeout": "nav.progress.stuck_timeout",
    "frontier.stuck_distance": "nav.progress.stuck_distance",
    "frontier.stuck_rotation": "nav.progress.stuck_rotation",
    "frontier.goal_tolerance": "nav.goal.goal_tolerance",
    "frontier.face_tolerance_deg": "nav.goal.face_tolerance_deg",
    "frontier.no_progress_timeout": "nav.progress.no_progress_timeout",
    "frontier.min_frontier_size": "explore.min_frontier_size",
    "frontier.goal_radius": "explore.goal_radius",
    "frontier.distance_weight": "explore.distance_weight",
    "frontier.gain_weight": "explore.gain_weight",
    "frontier.turn_weight": "explore.turn_weight",
    "frontier.max_gain": "explore.max_gain",
    "frontier.commit_ratio": "explore.commit_ratio",
    "frontier.switch_margin": "explore.switch_margin",
    "frontier.candidates_planned": "explore.candidates_planned",
    "frontier.blacklist_radius": "explore.blacklist_radius",
    "frontier.blacklist_change_cells": "explore.blacklist_change_cells",
    "frontier.max_bumps_per_goal": "explore.max_bumps_per_goal",
    "frontier.max_arrivals_per_goal": "explore.max_arrivals_per_goal",
    "frontier.interior_clearance": "explore.interior_clearance",
    "frontier.interior_depth": "explore.interior_depth",
    "frontier.interior_penalty": "explore.interior_penalty",
    "frontier.interior_share": "explore.interior_share",
    # the progress monitor's keys, gathered into nav.progress (D-136)
    "nav.recovery.stuck_timeout": "nav.progress.stuck_timeout",
    "nav.recovery.stuck_distance": "nav.progress.stuck_distance",
    "nav.recovery.stuck_rotation": "nav.progress.stuck_rotation",
    "nav.recovery.commanding_linear": "nav.progress.commanding_linear",
    "nav.recovery.commanding_angular": "nav.progress.commanding_angular",
    "nav.goal.no_progress_timeout": "nav.progress.no_progress_timeout",
    "nav.goal.progress_distance": "nav.progress.progress_distance",
    "nav.goal.progress_cells": "nav.progress.progress_cells",
}

# Keys that are gone, with what does their job now (the refusal says it)
REMOVED_KEYS: dict[str, str] = {
    key: "the watchdog is gone; nav.progress.no_progress_timeout ends a task that gets nowhere"
    for key in (
        "frontier.watchdog_timeout",
        "frontier.watchdog_distance",
        "nav.recovery.watchdog_timeout",
        "nav.recovery.watchdog_distance",
    )
}


@dataclass(frozen=True)
class WorldConfig:
    """How a world is loaded and when a world that lost geometry is refused."""

    strict: bool = False  # a world loaded with warnings (geometry skipped, nothing in the
    # map ...) is refused with a one-line error (exit 2) instead of scored with a warning

    # [m] height of the walls a floor-plan world (--world map.yaml) extrudes from the
    # map's occupied cells
    floorplan_wall_height: float = bounded(1.0, POSITIVE)


@dataclass(frozen=True)
class RunConfig:
    """The contest run."""

    time_limit: float = 900.0  # [s] simulated
    coverage_period: float = 5.0  # [s] between coverage samples
    animate_period: float = 10.0  # [s] between animation frames
    # frames an --animate run keeps at most: when full, every other one is dropped and the
    # period doubles, so a long run's animation stays this big, evenly spaced
    animate_max_frames: int = 200
    # [s] wall clock an isolated strategy's step() may take (--isolate) before the run ends
    # as strategy_timeout; its start (process, imports, __init__) may take the second
    strategy_step_timeout: float = 5.0
    strategy_start_timeout: float = 60.0


# [s] the ROS clock's "0" for a bag: 2000-01-01T00:00:00Z. tf and rosbag tools read a stamp of
# 0 as "unset"; ROS 2's Time.sec is a 32-bit integer, hence the upper bound (2038)
_BAG_EPOCH = Bounds(
    "must be from 0 up to 2**31 - 1e6 s", low=0.0, high=2**31 - 1e6, low_closed=True
)


@dataclass(frozen=True)
class RecordConfig:
    """ROS 2 bags (``--record``)."""

    epoch: float = bounded(946684800.0, _BAG_EPOCH)  # [s] Unix time of simulated time 0


# Noise profiles (docs/noise.md gives each figure's source): the value every ``noise`` key
# takes when it is not set on its own; "ideal" switches every term off (no noise is drawn).
NOISE_PROFILES: dict[str, dict[str, float]] = {
    "ideal": {
        "depth_sigma_base": 0.0,
        "depth_sigma_quadratic": 0.0,
        "depth_sigma_grazing": 0.0,
        "lateral_sigma_px": 0.0,
        "lateral_grazing_px": 0.0,
        "disparity_step": 0.0,
        "grazing_dropout_deg": 90.0,
        "encoder_ticks_per_rev": 0.0,
        "wheel_radius_sigma": 0.0,
        "track_sigma": 0.0,
        "slip_sigma": 0.0,
        "gyro_noise_density": 0.0,
        "gyro_bias_sigma": 0.0,
        "gyro_bias_walk": 0.0,
    },
    "realistic": {
        "depth_sigma_base": 0.0012,  # Nguyen, Izadi, Lovell 2012, eq. 2
        "depth_sigma_quadratic": 0.0019,
        "depth_sigma_grazing": 0.0001,
        "lateral_sigma_px": 0.8,  # Nguyen et al. 2012, eq. 1
        "lateral_grazing_px": 0.035,
        "disparity_step": 0.125,  # Khoshelham, Elberink 2012: 1/8 px disparity steps
        "grazing_dropout_deg": 80.0,  # chosen (docs/noise.md)
        "encoder_ticks_per_rev": 2578.33,  # kobuki_driver: 52 ticks x 6545/132 gears
        "wheel_radius_sigma": 0.003,  # chosen: Kinetic's two radii differ by 0.57 %
        "track_sigma": 0.02,  # chosen: the 21 mm tread over the 230 mm track
        "slip_sigma": 0.005,  # chosen (docs/noise.md)
        "gyro_noise_density": 0.03,  # L3G4200D datasheet, rate noise density
        "gyro_bias_sigma": 0.02,  # chosen: factory-calibrated residual (docs/noise.md)
        "gyro_bias_walk": 0.0012,  # chosen: 0.03 dps/degC over 1 degC per 10 min
    },
}

_DROPOUT_ANGLE = Bounds("must be above 0 and at most 90 deg", low=0.0, high=90.0, high_closed=True)


def _noise_term(bounds: Bounds = NON_NEGATIVE) -> Any:
    """A ``noise`` key: ``None`` (the default) takes the profile's value."""
    return bounded(None, bounds)


@dataclass(frozen=True)
class NoiseConfig:
    """Sensor noise (tb_explore/core/noise.py, docs/noise.md): ``profile`` sets every term
    ("ideal": none, today's perfect sensors; "realistic": the published Kinect and Kobuki
    figures); a term set on its own overrides the profile's value. Noise is drawn from
    streams of its own, seeded by the run's seed."""

    profile: str = "ideal"  # "ideal" or "realistic" (NOISE_PROFILES)
    # Depth, axial (Nguyen et al. 2012): sigma_z = base + quadratic (z - 0.4)^2
    # + grazing / sqrt(z) * theta^2 / (pi/2 - theta)^2, theta the surface's incidence angle
    depth_sigma_base: float | None = _noise_term()  # [m]
    depth_sigma_quadratic: float | None = _noise_term()  # [1/m]
    depth_sigma_grazing: float | None = _noise_term()  # [m^1.5]
    # Depth, lateral (Nguyen et al. 2012): sigma_L = px + grazing_px theta / (pi/2 - theta)
    lateral_sigma_px: float | None = _noise_term()  # [px] of the full 640 px image
    lateral_grazing_px: float | None = _noise_term()  # [px]
    # Disparity quantisation (Khoshelham, Elberink 2012): depth is rounded to steps of this
    # disparity, i.e. dz = step z^2 / (disparity_focal disparity_baseline); 0: off
    disparity_step: float | None = _noise_term()  # [px]
    disparity_focal: float = 580.0  # [px] the Kinect IR camera's focal length
    disparity_baseline: float = 0.075  # [m] IR projector to IR camera
    # returns meeting their surface beyond this incidence are dropped (NaN); 90: never
    grazing_dropout_deg: float | None = _noise_term(_DROPOUT_ANGLE)  # [deg]
    # Odometry: encoder counts per wheel turn (0: exact angles), the odometry's wheel radius
    # and track errors (relative, drawn once per run), slip (sigma grows with sqrt(distance))
    encoder_ticks_per_rev: float | None = _noise_term()  # [ticks/rev]
    wheel_radius_sigma: float | None = _noise_term()  # [1] relative, per wheel
    track_sigma: float | None = _noise_term()  # [1] relative
    slip_sigma: float | None = _noise_term()  # [m/sqrt(m)] per wheel
    # Gyro (the odometry's heading): white noise, a bias drawn once per run and its drift
    gyro_noise_density: float | None = _noise_term()  # [deg/s/sqrt(Hz)]
    gyro_bias_sigma: float | None = _noise_term()  # [deg/s]
    gyro_bias_walk: float | None = _noise_term()  # [deg/s/sqrt(s)]

    def value(self, name: str) -> float:
        """The term ``name`` as the run uses it: set on its own, else the profile's."""
        own = getattr(self, name)
        return float(NOISE_PROFILES[self.profile][name] if own is None else own)


@dataclass(frozen=True)
class Config:
    """Everything a run needs to know beyond the world, seed and start pose."""

    sim: SimConfig = field(default_factory=SimConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    scan: ScanConfig = field(default_factory=ScanConfig)
    bumper: BumperConfig = field(default_factory=BumperConfig)
    limits: LimitsConfig = field(default_factory=LimitsConfig)
    mapper: MapperConfig = field(default_factory=MapperConfig)
    scan_match: ScanMatchConfig = field(default_factory=ScanMatchConfig)
    depth_layer: DepthLayerConfig = field(default_factory=DepthLayerConfig)
    depth_image: DepthImageConfig = field(default_factory=DepthImageConfig)
    random_walk: RandomWalkConfig = field(default_factory=RandomWalkConfig)
    nav: NavConfig = field(default_factory=NavConfig)
    explore: ExploreConfig = field(default_factory=ExploreConfig)
    frontier: FrontierConfig = field(default_factory=FrontierConfig)
    run: RunConfig = field(default_factory=RunConfig)
    world: WorldConfig = field(default_factory=WorldConfig)
    record: RecordConfig = field(default_factory=RecordConfig)
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    slam: SlamConfig = field(default_factory=SlamConfig)
    # a user strategy's own parameters (ctx.params): names and values are the strategy's
    strategy_params: dict[str, Any] = field(default_factory=dict)


# A number in exponent notation without a dot (1e-9, 3E4), which YAML 1.1 leaves a string.
_FLOAT_TEXT = re.compile(r"[-+]?\d+(\.\d*)?[eE][-+]?\d+")


def _suggest(key: str, valid: list[str], prefix: str = "") -> str:
    """'; did you mean ...' with the closest valid key (dotted like the user's), or the list."""
    close = difflib.get_close_matches(key, valid, n=1, cutoff=0.5)
    if close:
        return f"; did you mean '{prefix}{close[0]}'?"
    return f"; valid keys: {', '.join(prefix + v for v in valid)}"


def _moved(path: str) -> str:
    """'; did you mean ...' with the new name of a key that moved (``MOVED_KEYS``), or why a
    removed one is gone (``REMOVED_KEYS``), else ''."""
    if path in REMOVED_KEYS:
        return f"; removed: {REMOVED_KEYS[path]}"
    return f"; did you mean '{MOVED_KEYS[path]}'?" if path in MOVED_KEYS else ""


_OPTIONAL_FLOAT = (float | None, "float | None")  # annotations of optional numbers
_OPTIONAL_BOOL = (bool | None, "bool | None")  # annotations of optional switches


def _coerce(path: str, value: Any, annotation: Any, bounds: Bounds) -> Any:
    """Check one leaf value against its declared type and ``bounds``; return it converted."""
    if annotation in _OPTIONAL_FLOAT:  # a number, or None: the default's meaning
        if value is None:
            return None
        annotation = float
    if annotation in _OPTIONAL_BOOL:  # a switch, or None: decided by the run
        if value is None:
            return None
        annotation = bool
    if annotation in (float, "float"):
        if isinstance(value, str) and _FLOAT_TEXT.fullmatch(value.strip()):
            value = float(value)  # YAML 1.1 reads 1e-9 (no dot) as a string
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"config key '{path}': expected a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"config key '{path}': expected a finite number, got {value!r}")
    elif annotation in (int, "int"):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"config key '{path}': expected an integer, got {value!r}")
    elif annotation in (str, "str"):
        if not isinstance(value, str):
            raise ConfigError(f"config key '{path}': expected a string, got {value!r}")
        return value
    elif annotation in (bool, "bool"):
        if not isinstance(value, bool):
            raise ConfigError(f"config key '{path}': expected true or false, got {value!r}")
        return value
    if not bounds.admits(value):
        raise ConfigError(f"config key '{path}': {bounds.rule}, got {value!r}")
    return value


def _strategy_params(path: str, value: Any) -> dict[str, Any]:
    """A ``strategy_params`` mapping: string keys, any YAML values (the strategy's to check)."""
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ConfigError(f"config key '{path}': expected a mapping of names to values")
    for name in value:
        if not isinstance(name, str) or not name:
            raise ConfigError(f"config key '{path}': parameter names must be strings")
    return dict(value)


def field_bounds(f: dataclasses.Field[Any]) -> Bounds:
    """The bounds a numeric config field accepts: its declared ones, else ``POSITIVE``."""
    bounds = f.metadata.get(_BOUNDS, POSITIVE)
    assert isinstance(bounds, Bounds)
    return bounds


def key_bounds(dotted: str) -> Bounds:
    """The bounds of the numeric config key ``dotted`` (``'mapper.l_free'``,
    ``'nav.follower.lookahead'``)."""
    *sections, name = dotted.split(".")
    cls: Any = Config
    for section in sections:
        cls = typing.get_type_hints(cls).get(section) if dataclasses.is_dataclass(cls) else None
    fields = {f.name: f for f in dataclasses.fields(cls)} if dataclasses.is_dataclass(cls) else {}
    if not sections or name not in fields or typing.get_type_hints(cls)[name] not in (float, int):
        raise ConfigError(f"no numeric config key '{dotted}'{_moved(dotted)}")
    return field_bounds(fields[name])


def _build(cls: type, data: Any, prefix: str) -> Any:
    if not isinstance(data, dict):
        where = f"'{prefix}'" if prefix else "the top level"
        raise ConfigError(f"config {where}: expected a mapping of keys, got {data!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        path = f"{prefix}.{key}" if prefix else str(key)
        if key not in fields:
            hint = _suggest(str(key), sorted(fields), f"{prefix}." if prefix else "")
            raise ConfigError(f"unknown config key '{path}'{_moved(path) or hint}")
        hint = hints[key]
        if typing.get_origin(hint) is dict:
            kwargs[key] = _strategy_params(path, value)
        elif dataclasses.is_dataclass(hint):
            kwargs[key] = _build(hint, value, path)
        else:
            kwargs[key] = _coerce(path, value, hint, field_bounds(fields[key]))
    return cls(**kwargs)


_MAX_RUN_BYTES = 4 * 2**30  # [bytes] memory the arrays sized by the config may take
# [bytes] estimated per map cell: the mapper's log-odds, masks and scratch arrays, the scan
# matcher's sums and the strategy's costmap, distance and search arrays over the same grid
_BYTES_PER_MAP_CELL = 160
_BYTES_PER_PIXEL = 32  # [bytes] per camera pixel: PyBullet's RGBA, depth and mask buffers


def _gigabytes(n: float) -> str:
    return f"{n / 2**30:.3g} GB" if n < 2**40 else f"{n / 2**40:.3g} TB"


def check_map_memory(cfg: Config, rows: int, cols: int) -> None:
    """Refuse, in one line with the memory it would take, a map of ``rows`` x ``cols`` cells
    that would need more than ``_MAX_RUN_BYTES`` (before anything is allocated)."""
    map_bytes = float(rows) * cols * _BYTES_PER_MAP_CELL
    if map_bytes > _MAX_RUN_BYTES:
        size = f"'mapper.size' {cfg.mapper.size:g} m" if cfg.mapper.size > 0 else "the world"
        raise ConfigError(
            f"config key 'mapper.resolution' {cfg.mapper.resolution:g} m and {size}: a "
            f"{rows} x {cols} cell map needs about {_gigabytes(map_bytes)} of memory "
            f"(at most {_gigabytes(_MAX_RUN_BYTES)})"
        )


def _check_memory(cfg: Config) -> None:
    """Refuse, in one line with the memory it would take, a config whose map (of a set
    ``mapper.size``; a fitted one is checked with its world, :func:`check_map_memory`) or
    camera image would need more than ``_MAX_RUN_BYTES`` (before anything is allocated)."""
    side = math.ceil(cfg.mapper.size / cfg.mapper.resolution)
    check_map_memory(cfg, side, side)
    pixels = float(cfg.camera.width) * cfg.camera.height
    if pixels * _BYTES_PER_PIXEL > _MAX_RUN_BYTES:
        raise ConfigError(
            f"config keys 'camera.width' and 'camera.height': a {cfg.camera.width} x "
            f"{cfg.camera.height} image needs about {_gigabytes(pixels * _BYTES_PER_PIXEL)} "
            f"of memory (at most {_gigabytes(_MAX_RUN_BYTES)})"
        )


def _check_consistency(cfg: Config) -> None:
    """The rules that tie keys to each other (each key's own range is its ``Bounds``)."""
    _check_memory(cfg)
    if cfg.limits.slow_linear > cfg.limits.max_linear:
        raise ConfigError("config key 'limits.slow_linear': must not exceed limits.max_linear")
    if cfg.mapper.free_threshold >= cfg.mapper.occupied_threshold:
        raise ConfigError("config key 'mapper.free_threshold': must be below occupied_threshold")
    if cfg.random_walk.min_deflection_deg >= cfg.random_walk.max_deflection_deg:
        raise ConfigError(
            "config key 'random_walk.min_deflection_deg': must be below max_deflection_deg"
        )
    if cfg.sim.physics_hz % cfg.sim.control_hz != 0:
        raise ConfigError("config key 'sim.control_hz': must divide sim.physics_hz")
    _check_depth_layer(cfg)
    _check_noise(cfg)


def _check_noise(cfg: Config) -> None:
    """``noise.profile`` names one of ``NOISE_PROFILES``."""
    profile = cfg.noise.profile
    if profile not in NOISE_PROFILES:
        names = sorted(NOISE_PROFILES)
        close = difflib.get_close_matches(profile, names, n=1, cutoff=0.5)
        hint = f"; did you mean '{close[0]}'?" if close else ""
        raise ConfigError(
            f"config key 'noise.profile': must be one of {', '.join(names)}, got {profile!r}{hint}"
        )


def _check_decimation(cfg: Config, key: str, width: int) -> None:
    """A depth image ``width`` px wide must be a whole decimation of the camera's."""
    cam = cfg.camera
    if cam.width % width or cam.height % (cam.width // width):
        raise ConfigError(
            f"config key '{key}': {width} must divide camera.width "
            f"{cam.width} (and the factor camera.height {cam.height})"
        )


def _check_depth_layer(cfg: Config) -> None:
    """The depth layer's and the observation's images must be whole decimations of the
    camera's, the layer's rows below the top."""
    layer, cam = cfg.depth_layer, cfg.camera
    _check_decimation(cfg, "depth_layer.width", layer.width)
    _check_decimation(cfg, "depth_image.width", cfg.depth_image.width)
    height = cam.height // (cam.width // layer.width)
    if layer.rows > height:
        raise ConfigError(
            f"config key 'depth_layer.rows': {layer.rows} is more than the {height} rows of a "
            f"{layer.width} px wide image"
        )
    if layer.floor_margin >= layer.max_height:
        raise ConfigError("config key 'depth_layer.floor_margin': must be below max_height")


def config_from_dict(data: dict[str, Any] | None) -> Config:
    """Build a ``Config`` from nested dictionaries, validating every key and value."""
    cfg = _build(Config, data or {}, "")
    _check_consistency(cfg)
    return cfg


_MAX_YAML_BYTES = 1_000_000  # config and sweep files larger than this are refused
_MAX_YAML_ITEMS = 100_000  # values a YAML file may expand to (aliases counted each time)
_MAX_MESSAGE = 1000  # [characters] of an error message (a key list fits; a huge value not)


def shorten(text: str, limit: int = _MAX_MESSAGE) -> str:
    """``text`` on one line, cut to ``limit`` characters."""
    line = " ".join(text.split())
    return line if len(line) <= limit else line[: limit - 3] + "..."


def _expanded_items(root: Any, limit: int) -> int:
    """How many values ``root`` holds with every shared (aliased) list or mapping counted
    each time it appears; stops above ``limit`` (a cycle counts as more than any limit).

    Linear in the distinct values: YAML aliases share objects, so an alias bomb of a few
    hundred bytes is cheap to load but would take gigabytes to copy or print.
    """
    memo: dict[int, int] = {}
    active: set[int] = set()
    stack: list[tuple[Any, bool]] = [(root, False)]
    while stack:
        node, closing = stack.pop()
        if not isinstance(node, (list, dict)):
            continue
        key = id(node)
        children = list(node.values()) if isinstance(node, dict) else node
        if closing:
            active.discard(key)
            total = 1 + sum(memo.get(id(c), 1) for c in children)
            memo[key] = total
            if total > limit:
                return total
            continue
        if key in memo:
            continue
        if key in active:
            return limit + 1  # a value that contains itself
        active.add(key)
        stack.append((node, True))
        for child in children:
            if isinstance(child, (list, dict)) and id(child) not in memo:
                if id(child) in active:
                    return limit + 1
                stack.append((child, False))
    return memo.get(id(root), 1)


def read_yaml_file(path: str | Path, what: str) -> Any:
    """The data of a small YAML file (``what``: "config file", "sweep file"), checked cheaply
    before use: at most 1 MB, at most 100000 values once aliases are expanded; every problem
    a one-line ConfigError that never prints the values."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"{what} '{p}' not found")
    try:
        with open(p, "rb") as fh:
            raw = fh.read(_MAX_YAML_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"{what} '{p}' cannot be read: {exc.strerror}") from None
    if len(raw) > _MAX_YAML_BYTES:
        raise ConfigError(f"{what} '{p}' is larger than {_MAX_YAML_BYTES // 1_000_000} MB")
    try:
        data = yaml.safe_load(raw.decode("utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ConfigError(f"{what} '{p}' is not valid YAML: {shorten(first)}") from None
    except RecursionError:
        raise ConfigError(f"{what} '{p}' is nested too deeply") from None
    if _expanded_items(data, _MAX_YAML_ITEMS) > _MAX_YAML_ITEMS:
        raise ConfigError(
            f"{what} '{p}': its values expand to more than {_MAX_YAML_ITEMS} items "
            "(YAML aliases repeated too often, or a value that contains itself)"
        )
    return data


def load_config(path: str | Path | None) -> Config:
    """Read a YAML config file (``None`` gives the defaults): at most 1 MB and 100000
    values; an error message never quotes more than a few hundred characters of a value."""
    if path is None:
        return Config()
    data = read_yaml_file(path, "config file")
    try:
        return config_from_dict(data)
    except ConfigError as exc:
        raise ConfigError(shorten(str(exc))) from None


def config_to_dict(cfg: Any) -> dict[str, Any]:
    """The config as plain nested dictionaries (for summaries and sweeps)."""
    return dataclasses.asdict(cfg)


def with_overrides(cfg: Config, overrides: dict[str, Any]) -> Config:
    """A copy of ``cfg`` with dotted keys (``'limits.max_linear'``) replaced, validated."""
    data = config_to_dict(cfg)
    for dotted, value in overrides.items():
        node = data
        parts = dotted.split(".")
        if parts[0] == "strategy_params" and len(parts) == 2 and parts[1]:
            data["strategy_params"][parts[1]] = value  # the strategy's own names
            continue
        for part in parts[:-1]:
            if part not in node or not isinstance(node[part], dict):
                raise ConfigError(f"unknown config key '{dotted}'{_moved(dotted)}")
            node = node[part]
        if parts[-1] not in node:
            hint = _suggest(parts[-1], sorted(node), ".".join(parts[:-1]) + ".")
            raise ConfigError(f"unknown config key '{dotted}'{_moved(dotted) or hint}")
        node[parts[-1]] = value
    return config_from_dict(data)
