"""The simulated TurtleBot 2: one PyBullet client, the world, the robot and its sensors.

Rates run on the simulated clock, counted in physics steps (240 Hz by default): bumpers and
odometry are sampled at ``bumper_hz`` (50 Hz), the depth band is rendered and converted to a
LaserScan at ``scan_hz`` (10 Hz), and nothing but ``stepSimulation`` runs between samples.
Wheel motors are set once per command (and once more when a command times out).

Band renders draw only what can reach the band (``tb_explore.sim.culling``; the scan is
bit-identical with ``shortcuts=Shortcuts.none()``). ``timings()`` splits the wall time of
``advance`` into physics, rendering, depth to scan and sensors, timed per block of steps.

Ground truth (``true_pose``, ``true_twist``) is for metrics only; a controller sees
``sense()``: scans, bumper events and wheel/gyro odometry, as the contest's ROS node did.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import math
import time
from dataclasses import dataclass
from fractions import Fraction
from functools import partial
from pathlib import Path

import numpy as np

from tb_explore.config import Config
from tb_explore.core.depth import depth_to_scan
from tb_explore.core.geometry import wrap_angle_lower
from tb_explore.core.noise import DepthNoise, odom_covariance, sensor_noise
from tb_explore.errors import StartPoseError
from tb_explore.msgs import (
    BumperEvent,
    BumperState,
    DepthImage,
    Header,
    LaserScan,
    Odometry,
    Point,
    Pose,
    Pose2D,
    Quaternion,
    Twist,
    Vector3,
)
from tb_explore.sim.bodies import BuiltWorld, build_world
from tb_explore.sim.bumpers import BumperSensor
from tb_explore.sim.camera import DepthCamera, mount_rotation
from tb_explore.sim.culling import BandCuller, CullStats, Shortcuts
from tb_explore.sim.depth_source import DepthSource, lower_rows, whole_image
from tb_explore.sim.drive import WheelDrive
from tb_explore.sim.pybullet_gateway import captured, pybullet
from tb_explore.sim.robot_model import (
    LeanRobot,
    RobotGeometry,
    lean_is_safe,
    lean_robot,
    load_lean_robot,
    read_robot_geometry,
)
from tb_explore.world.model import World

log = logging.getLogger(__name__)

GRAVITY = 9.81  # [m/s^2]
OVERLAP_TOLERANCE = 1e-4  # [m] penetration at the start pose that still counts as touching
FLOOR_FRICTION = 1.0  # lateral friction of the floor (Bullet multiplies the two bodies')


@dataclass(frozen=True, eq=False)
class SensorFrame:
    """What the robot's sensors produced since the previous ``sense()``."""

    stamp: float  # [s] simulated time of this frame
    scan: LaserScan | None  # the newest scan if one was produced since the last sense()
    latest_scan: LaserScan  # always the newest scan
    depth: DepthImage | None  # the depth band behind ``scan`` (None with it)
    bumper_events: tuple[BumperEvent, ...]  # state changes since the last sense(), oldest first
    odom: Odometry  # wheel encoders + gyro, starting at (0, 0, 0) at the start pose


def _ratio(a: float, b: float) -> tuple[int, int]:
    """a / b as an exact (numerator, denominator) of integers."""
    f = Fraction(a).limit_denominator(10**6) / Fraction(b).limit_denominator(10**6)
    return f.numerator, f.denominator


def _nth(n: int, period: tuple[int, int]) -> int:
    """The step of the n-th sample of a schedule: ceil(n * num / den)."""
    return -((-n * period[0]) // period[1])


class Simulation:
    """One simulated TurtleBot 2 in one world, on its own PyBullet client.

    Use as a context manager (or call ``close()``): the client is always disconnected.
    ``shortcuts`` chooses the render shortcuts (default: all on; all off with ``gui``).
    ``seed`` seeds the sensor noise (``config.noise``; none under the ideal profile).
    """

    def __init__(
        self,
        world: World,
        config: Config,
        start: Pose2D | None = None,
        gui: bool = False,
        urdf_path: Path | None = None,
        verbose: bool = False,
        shortcuts: Shortcuts | None = None,
        seed: int = 0,
    ) -> None:
        self.config = config
        # sensor noise (config noise), from the run's seed; None: exact sensors, nothing drawn
        self._noise = sensor_noise(config.noise, seed, config.camera.fx)
        self._scan_noise = self._noise.depth("depth_scan") if self._noise else None
        self._full_noise = self._noise.depth("depth_full") if self._noise else None
        # visibility toggles would show in the GUI: shortcuts are off there unless asked for
        if shortcuts is None:
            shortcuts = Shortcuts.none() if gui else Shortcuts()
        self.shortcuts = shortcuts
        self._t_physics = 0.0  # [s] wall time of stepSimulation blocks
        self._t_render = 0.0  # [s] wall time of band renders (culling included)
        self._t_scan = 0.0  # [s] depth buffer -> depth image -> LaserScan
        self._t_sensors = 0.0  # [s] bumpers and odometry
        self._culler: BandCuller | None = None
        self._depth_source: DepthSource | None = None  # built when first asked for
        self._image_source: DepthSource | None = None  # the observation's, likewise
        self.world = world
        self.robot: RobotGeometry = read_robot_geometry(urdf_path)
        self.verbose = verbose
        self.start = start if start is not None else (world.start or Pose2D())
        if not all(math.isfinite(v) for v in (self.start.x, self.start.y, self.start.theta)):
            raise StartPoseError(f"start pose {self.start} has non-finite numbers")
        sim = config.sim
        self._hz = float(sim.physics_hz)
        # [steps] between bumper / odometry samples and between scans, as exact fractions
        self._bumper_period = _ratio(sim.physics_hz, sim.bumper_hz)
        self._scan_period = _ratio(sim.physics_hz, sim.scan_hz)
        self._timeout_steps = int(round(sim.cmd_timeout * self._hz))
        self._client = -1
        with captured(verbose):
            self._client = pybullet.connect(pybullet.GUI if gui else pybullet.DIRECT)
        if self._client < 0:
            raise RuntimeError("cannot connect to PyBullet")
        try:
            with captured(verbose):
                self._setup(world)
        except BaseException:
            self.close()
            raise

    # ------------------------------------------------------------------ setup
    def _setup(self, world: World) -> None:
        c = self._client
        p = pybullet
        cfg = self.config
        p.resetSimulation(physicsClientId=c)
        p.setGravity(0.0, 0.0, -GRAVITY, physicsClientId=c)
        p.setPhysicsEngineParameter(
            fixedTimeStep=1.0 / self._hz,
            numSolverIterations=cfg.sim.solver_iterations,
            numSubSteps=0,
            deterministicOverlappingPairs=1,
            solverResidualThreshold=cfg.sim.solver_residual,
            physicsClientId=c,
        )
        self.built: BuiltWorld = build_world(world, c)
        for bid in self.built.floor:
            p.changeDynamics(bid, -1, lateralFriction=FLOOR_FRICTION, physicsClientId=c)
        flags = p.URDF_USE_INERTIA_FROM_FILE | p.URDF_MERGE_FIXED_LINKS
        self.lean: LeanRobot | None = None
        if self.shortcuts.lean_robot:
            lean = lean_robot(self.robot.urdf_path)
            if lean is not None and lean_is_safe(world, lean, self.robot):
                self.lean = lean
        if self.lean is not None:
            self.body = load_lean_robot(self.lean, flags, c)
        else:
            self.body = p.loadURDF(self.robot.urdf_path, [0, 0, 0], flags=flags, physicsClientId=c)
        joints = {
            p.getJointInfo(self.body, j, physicsClientId=c)[1].decode(): j
            for j in range(p.getNumJoints(self.body, physicsClientId=c))
        }
        try:
            self._wheels = [joints[name] for name in self.robot.wheel_joints]
        except KeyError as exc:
            raise RuntimeError(f"URDF has no wheel joint {exc}") from None
        # Wheels grip (sphere contacts), everything else on the base (casters) slides.
        for j in self._wheels:
            p.changeDynamics(
                self.body,
                j,
                lateralFriction=1.0,
                rollingFriction=0.0,
                spinningFriction=0.0,
                physicsClientId=c,
            )
        p.changeDynamics(
            self.body,
            -1,
            lateralFriction=0.0,
            rollingFriction=0.0,
            spinningFriction=0.0,
            physicsClientId=c,
        )
        info = p.getDynamicsInfo(self.body, -1, physicsClientId=c)
        self._inertial = (tuple(info[3]), tuple(info[4]))  # base_footprint -> CoM frame
        self._inertial_inv = p.invertTransform(*self._inertial)
        self._inertial_turned = self._inertial[1] != (0.0, 0.0, 0.0, 1.0)
        self._camera = DepthCamera(c, cfg.camera, cfg.scan)
        self._cam_pos = np.array([self.robot.camera_x, self.robot.camera_y, self.robot.camera_z])
        self._cam_rot = mount_rotation(self.robot.camera_yaw, self.robot.camera_pitch)
        self._place(self.start)
        self._check_start()
        if self.shortcuts.any:
            self._culler = BandCuller(c, self.built, self.body, self._camera, self.shortcuts)
            self._culler.check_robot(*self._camera_pose())
        # State on the simulated clock.
        self._step = 0
        self._drive = WheelDrive(
            c,
            self.body,
            self._wheels,
            self.robot.wheel_radius,
            self.robot.wheel_separation,
            cfg.sim.wheel_max_force,
            int(round(cfg.sim.wheel_ramp * self._hz)),
        )
        self._drive.send((0.0, 0.0))
        self._cmd_step = 0
        self._cmd_active = False
        self._bumper_n = 0
        self._scan_n = 0
        box = partial(self.built.shape_aabb, c)  # one obstacle's box, merged bodies too
        self._bumpers = BumperSensor(c, self.body, self.built.floor, self.robot, cfg.bumper, box)
        self._events: list[BumperEvent] = []
        self._new_press = False  # a PRESSED event since the last bumper sample
        self._touched = False  # the base touched an obstacle since take_touched()
        self._odom_init()
        self._new_scan: tuple[LaserScan, DepthImage] | None = None
        self._latest_scan: LaserScan | None = None
        self._sample_bumpers()
        self._take_scan()
        self._bumper_n = 1
        self._scan_n = 1
        self._t_physics = self._t_render = self._t_scan = self._t_sensors = 0.0  # from here on

    def _place(self, pose: Pose2D) -> None:
        """Put base_footprint on the floor at ``pose``, at rest."""
        p = pybullet
        quat = p.getQuaternionFromEuler([0.0, 0.0, pose.theta])
        pos, orn = p.multiplyTransforms([pose.x, pose.y, 0.0], quat, *self._inertial)
        p.resetBasePositionAndOrientation(self.body, pos, orn, physicsClientId=self._client)
        p.resetBaseVelocity(self.body, [0, 0, 0], [0, 0, 0], physicsClientId=self._client)

    def _check_start(self) -> None:
        """Raise StartPoseError when the robot at its start overlaps a non-floor body."""
        p = pybullet
        c = self._client
        p.performCollisionDetection(physicsClientId=c)
        for bid in self.built.bodies:
            if bid in self.built.floor:
                continue
            pts = p.getClosestPoints(self.body, bid, 0.0, physicsClientId=c)
            inside = [pt for pt in pts if pt[8] < -OVERLAP_TOLERANCE]
            if inside:
                s = self.start
                name = self.built.name_at(bid, inside[0][6])
                raise StartPoseError(
                    f"start pose ({s.x:.3f}, {s.y:.3f}, {s.theta:.3f}) puts the robot inside "
                    f"'{name}'"
                )

    # ------------------------------------------------------------------ lifecycle
    def close(self) -> None:
        """Disconnect the PyBullet client (safe to call twice)."""
        if self._client >= 0:
            try:
                with captured(self.verbose):
                    pybullet.disconnect(physicsClientId=self._client)
            except pybullet.error:
                pass
            self._client = -1

    def __enter__(self) -> Simulation:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:  # last resort; close() is the contract
        with contextlib.suppress(Exception):
            self.close()

    @property
    def client(self) -> int:
        """The PyBullet client id (for tools and tests)."""
        return self._client

    @property
    def step_count(self) -> int:
        """Physics steps taken since the start."""
        return self._step

    @property
    def time(self) -> float:
        """Simulated time [s] since the start."""
        return self._step / self._hz

    # ------------------------------------------------------------------ commands
    def apply(self, cmd: Twist) -> None:
        """Command a velocity (v [m/s], w [rad/s]); it lapses after ``cmd_timeout``."""
        v, w = float(cmd.v), float(cmd.w)
        if not (math.isfinite(v) and math.isfinite(w)):
            raise ValueError(f"velocity command must be finite, got v={v}, w={w}")
        self._cmd_step = self._step
        self._cmd_active = True
        self._drive.command(v, w)

    @property
    def wheel_targets(self) -> tuple[float, float]:
        """The wheel speeds (left, right) [rad/s] the drive is commanded to (the end of a
        ramp in progress)."""
        return self._drive.target

    def send_wheels(self, target: tuple[float, float]) -> None:
        """Set the wheel motors' target speeds (left, right) [rad/s] as they are."""
        self._drive.send(target)

    # ------------------------------------------------------------------ stepping
    def advance(self, duration: float) -> None:
        """Run the simulation for ``duration`` [s] (rounded to whole physics steps)."""
        n = int(round(duration * self._hz))
        if n <= 0:
            return
        target = self._step + n
        step = pybullet.stepSimulation
        c = self._client
        clock = time.perf_counter
        physics = 0.0
        sensors = 0.0
        next_bumper = _nth(self._bumper_n, self._bumper_period)
        next_scan = _nth(self._scan_n, self._scan_period)
        with captured(self.verbose):
            while self._step < target:
                stop = min(target, next_bumper, next_scan)
                timeout = self._cmd_step + self._timeout_steps + 1 if self._cmd_active else -1
                if 0 <= timeout < stop:
                    stop = timeout
                t0 = clock()
                n = stop - self._step
                if self._drive.ramping and n > 0:
                    n = self._drive.run_ramp(n)
                for _ in range(n):
                    step(c)
                physics += clock() - t0
                self._step = stop
                if stop == timeout:
                    self._cmd_active = False
                    self._drive.command(0.0, 0.0)
                if stop == next_bumper:
                    t0 = clock()
                    self._bumper_n += 1
                    next_bumper = _nth(self._bumper_n, self._bumper_period)
                    self._update_odom()
                    self._sample_bumpers()
                    if self._new_press:
                        self._new_press = False
                        if self.config.sim.bumper_stop:
                            self._drive.command(0.0, 0.0)  # ramped, until the next command
                    sensors += clock() - t0
                if stop == next_scan:
                    self._scan_n += 1
                    next_scan = _nth(self._scan_n, self._scan_period)
                    self._take_scan()
            if self._odom_step != self._step:
                self._update_odom()
        self._t_physics += physics
        self._t_sensors += sensors

    def timings(self) -> dict[str, float]:
        """Wall time [s] spent so far in physics, rendering, depth to scan and sensors."""
        return {
            "physics": self._t_physics,
            "rendering": self._t_render,
            "depth_to_scan": self._t_scan,
            "sensors": self._t_sensors,
        }

    @property
    def cull_stats(self) -> CullStats | None:
        """The culler's counters (None when all shortcuts are off)."""
        return self._culler.stats if self._culler is not None else None

    # ------------------------------------------------------------------ ground truth
    def _footprint(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """World pose (position, quaternion) of base_footprint."""
        pos, orn = pybullet.getBasePositionAndOrientation(self.body, physicsClientId=self._client)
        return pybullet.multiplyTransforms(pos, orn, *self._inertial_inv)

    def true_pose(self) -> Pose2D:
        """Ground-truth planar pose of base_footprint (not the centre of mass)."""
        pos, orn = self._footprint()
        return Pose2D(float(pos[0]), float(pos[1]), Quaternion(*orn).yaw)

    def true_twist(self) -> tuple[float, float]:
        """Ground truth (forward speed of base_footprint [m/s], yaw rate [rad/s])."""
        p = pybullet
        lin, ang = p.getBaseVelocity(self.body, physicsClientId=self._client)
        com, com_orn = p.getBasePositionAndOrientation(self.body, physicsClientId=self._client)
        pos, orn = p.multiplyTransforms(com, com_orn, *self._inertial_inv)  # = _footprint()
        ax, ay, az = pos[0] - com[0], pos[1] - com[1], pos[2] - com[2]  # [m] CoM -> footprint
        vx = lin[0] + (ang[1] * az - ang[2] * ay)  # lin + ang x arm, as np.cross does it
        vy = lin[1] + (ang[2] * ax - ang[0] * az)
        yaw = Quaternion(*orn).yaw
        return float(vx * math.cos(yaw) + vy * math.sin(yaw)), float(ang[2])

    def take_touched(self) -> bool:
        """Ground truth: whether the base touched an obstacle (anywhere around it, within
        ``bumper.release_gap``) at a bumper sample since the previous call. For the scores
        only: a collision's push is not the robot's own driving."""
        touched, self._touched = self._touched, False
        return touched

    # ------------------------------------------------------------------ odometry
    def _read_encoders(self) -> tuple[float, float, float, float]:
        states = pybullet.getJointStates(self.body, self._wheels, physicsClientId=self._client)
        return states[0][0], states[1][0], states[0][1], states[1][1]

    def _odom_init(self) -> None:
        ql, qr, _, _ = self._read_encoders()
        self._enc = (ql, qr)
        _, orn = self._footprint()
        self._gyro_yaw = Quaternion(*orn).yaw
        self._odom_xy = [0.0, 0.0]
        self._odom_theta = 0.0
        self._odom_v = 0.0
        self._odom_step = 0
        self._wheel_odom = self._gyro = None
        if self._noise is not None and self._noise.params.odometry_on:
            self._wheel_odom = self._noise.wheels(
                self.robot.wheel_radius, self.robot.wheel_separation
            )
            self._wheel_odom.reset(ql, qr)
            self._gyro = self._noise.gyro()
            self._odom_distance = 0.0  # [m] rolled, as the odometry measures it

    def _update_odom(self) -> None:
        """Integrate wheel encoder deltas; heading from the gyro (as the Kobuki plugin does)."""
        ql, qr, wl, wr = self._read_encoders()
        if self._wheel_odom is not None:
            self._update_noisy_odom(ql, qr, wl, wr)
            return
        r = self.robot.wheel_radius
        ds = r * ((ql - self._enc[0]) + (qr - self._enc[1])) / 2.0
        self._enc = (ql, qr)
        if self._inertial_turned:
            _, orn = self._footprint()
        else:  # the CoM frame is parallel to base_footprint: one call fewer
            _, orn = pybullet.getBasePositionAndOrientation(self.body, physicsClientId=self._client)
        yaw = Quaternion(*orn).yaw
        dtheta = wrap_angle_lower(yaw - self._gyro_yaw)
        self._gyro_yaw = yaw
        mid = self._odom_theta + dtheta / 2.0
        self._odom_xy[0] += ds * math.cos(mid)
        self._odom_xy[1] += ds * math.sin(mid)
        self._odom_theta = wrap_angle_lower(self._odom_theta + dtheta)
        self._odom_v = r * (wl + wr) / 2.0
        self._odom_step = self._step

    def _update_noisy_odom(self, ql: float, qr: float, wl: float, wr: float) -> None:
        """The odometry through the noise models (``config.noise``), as kobuki_node forms
        it: each wheel's distance from its encoder ticks and the odometry's own radius, plus
        slip; the position advanced along the arc the wheels describe (their heading change
        over the odometry's track), from the gyro's heading, which is reported."""
        assert self._wheel_odom is not None and self._gyro is not None
        dl, dr = self._wheel_odom.update(ql, qr)
        ds = (dl + dr) / 2.0
        dtheta_wheels = (dr - dl) / self._wheel_odom.track
        if self._inertial_turned:
            _, orn = self._footprint()
        else:  # the CoM frame is parallel to base_footprint: one call fewer
            _, orn = pybullet.getBasePositionAndOrientation(self.body, physicsClientId=self._client)
        yaw = Quaternion(*orn).yaw
        dt = (self._step - self._odom_step) / self._hz  # [s] since the last sample
        dtheta = self._gyro.integrate(wrap_angle_lower(yaw - self._gyro_yaw), dt)
        self._gyro_yaw = yaw
        mid = self._odom_theta + dtheta_wheels / 2.0
        self._odom_xy[0] += ds * math.cos(mid)
        self._odom_xy[1] += ds * math.sin(mid)
        self._odom_theta = wrap_angle_lower(self._odom_theta + dtheta)
        self._odom_distance += abs(ds)
        self._odom_v = self._wheel_odom.speed(wl, wr)
        self._odom_step = self._step

    def _odometry(self) -> Odometry:
        x, y = self._odom_xy
        v = self._odom_v
        _, ang = pybullet.getBaseVelocity(self.body, physicsClientId=self._client)
        w = float(ang[2])  # the gyro rate, read when the message is made
        if self._gyro is None:
            return Odometry(
                header=Header(stamp=self._odom_step / self._hz, frame_id="odom"),
                child_frame_id="base_footprint",
                pose=Pose(Point(x, y, 0.0), Quaternion.from_yaw(self._odom_theta)),
                twist=Twist(Vector3(x=v), Vector3(z=w)),
            )
        assert self._noise is not None
        w += self._gyro.rate_error
        pose_cov, twist_cov = odom_covariance(
            self._noise.params,
            self._odom_distance,
            self._odom_step / self._hz,
            v,
            self._bumper_period[0] / (self._bumper_period[1] * self._hz),
        )
        return Odometry(
            header=Header(stamp=self._odom_step / self._hz, frame_id="odom"),
            child_frame_id="base_footprint",
            pose=Pose(Point(x, y, 0.0), Quaternion.from_yaw(self._odom_theta)),
            twist=Twist(Vector3(x=v), Vector3(z=w)),
            pose_covariance=pose_cov,
            twist_covariance=twist_cov,
        )

    # ------------------------------------------------------------------ bumpers
    def _sample_bumpers(self) -> None:
        """Sample the bumpers now (:class:`BumperSensor`) and keep their events."""
        events, touched = self._bumpers.sample(self.time, self._footprint)
        if touched:
            self._touched = True
        for event in events:
            self._events.append(event)
            if event.state == BumperState.PRESSED:
                self._new_press = True

    # ------------------------------------------------------------------ camera
    def camera_offset(self) -> Pose2D:
        """The static planar transform base_footprint -> camera_depth_frame."""
        return Pose2D(self.robot.camera_x, self.robot.camera_y, self.robot.camera_yaw)

    def _camera_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """World position and rotation (columns forward/left/up) of the depth camera.

        The camera rides on the base's planar pose (x, y, yaw) and the URDF mount, level:
        the simulated base leans 0.98 deg back onto its rear caster (the casters sit
        2.5 mm above the floor so they never carry weight) and rocks forward when braking,
        which would put the camera 4.8 mm behind its URDF position (10 mm ahead at a
        stop) and make every range that much longer than the static tf says. A real
        TurtleBot rests on both casters, level.
        """
        pos, orn = self._footprint()
        level = mount_rotation(Quaternion(*orn).yaw, 0.0)  # the base's heading only
        return np.asarray(pos) + level @ self._cam_pos, level @ self._cam_rot

    def render_depth(self, full: bool = False) -> DepthImage:
        """A depth image from the current pose: the scan band, or all rows with ``full``."""
        pos, rot = self._camera_pose()
        with captured(self.verbose):
            if full:
                if self._culler is not None:
                    self._culler.show_all()
                image = self._camera.render(pos, rot, self.time, full=True)
            else:
                image = self._camera.to_depth(self._band_buffer(pos, rot), self.time)
        return self._noisy(image, self._full_noise)

    def _noisy(self, image: DepthImage, noise: DepthNoise | None) -> DepthImage:
        """``image`` with the depth noise of ``noise`` (itself when None)."""
        if noise is None:
            return image
        cam = self.config.camera
        data = noise.apply(image.data, image.info, image.row_offset, cam.min_depth, cam.max_depth)
        return dataclasses.replace(image, data=data)

    def depth_source(self) -> DepthSource:
        """The source of the depth image's lower rows (``depth_layer`` config), built on
        first use: nothing is rendered until something asks it for an image."""
        if self._depth_source is None:
            self._depth_source = lower_rows(
                self._client,
                self.config.camera,
                self.config.depth_layer,
                self.config.scan,
                self._camera_pose,
                self._culler,
                self.verbose,
                noise=self._noise.depth("depth_lower") if self._noise else None,
            )
        return self._depth_source

    def depth_image_source(self) -> DepthSource:
        """The source of the observation's depth image (``depth_image`` config: the whole
        image, decimated), built on first use."""
        if self._image_source is None:
            self._image_source = whole_image(
                self._client,
                self.config.camera,
                self.config.depth_image.width,
                self._camera_pose,
                self._culler,
                self.verbose,
                noise=self._noise.depth("depth_observation") if self._noise else None,
            )
        return self._image_source

    def _band_buffer(self, pos: np.ndarray, rot: np.ndarray) -> np.ndarray:
        """The band's raw depth buffer, drawing only what can reach it."""
        cull = self._culler
        if cull is None:
            return self._camera.render_buffer(pos, rot)
        clock = time.perf_counter
        cull.before(pos, rot)
        t0 = clock()
        buf = self._camera.render_buffer(pos, rot)
        raw = clock() - t0
        while cull.after(buf):
            t0 = clock()
            buf = self._camera.render_buffer(pos, rot)
            raw += clock() - t0
        cull.stats.raw_render += raw
        return buf

    def scan_now(self) -> tuple[LaserScan, DepthImage]:
        """Render the band and convert it at the current pose (for tools and benchmarks).

        The 10 Hz sensor schedule and ``sense()`` are not affected.
        """
        t0 = time.perf_counter()
        pos, rot = self._camera_pose()
        buf = self._band_buffer(pos, rot)
        t1 = time.perf_counter()
        depth = self._noisy(self._camera.to_depth(buf, self.time), self._scan_noise)
        scan = depth_to_scan(depth, self.config.scan, self.time, 1.0 / self.config.sim.scan_hz)
        self._t_render += t1 - t0
        self._t_scan += time.perf_counter() - t1
        return scan, depth

    def _take_scan(self) -> None:
        scan, depth = self.scan_now()
        self._latest_scan = scan
        self._new_scan = (scan, depth)

    # ------------------------------------------------------------------ sensing
    def sense(self) -> SensorFrame:
        """Sensor outputs since the previous call (scan, bumper events, odometry)."""
        new = self._new_scan
        self._new_scan = None
        events = tuple(self._events)
        self._events.clear()
        assert self._latest_scan is not None
        return SensorFrame(
            stamp=self.time,
            scan=new[0] if new else None,
            latest_scan=self._latest_scan,
            depth=new[1] if new else None,
            bumper_events=events,
            odom=self._odometry(),
        )
