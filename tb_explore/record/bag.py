"""``BagRecorder``: a run observer that writes a ROS 2 bag (one MCAP file, CDR messages).

Topics (REP-105 frames, simulated stamps; each message's log time is its stamp):

==========================  ======================================  ===========================
topic                       type                                    when
==========================  ======================================  ===========================
/scan                       sensor_msgs/msg/LaserScan               each new scan (10 Hz)
/odom                       nav_msgs/msg/Odometry                   each control tick (10 Hz)
/tf                         tf2_msgs/msg/TFMessage                  each tick: map -> odom ->
                                                                    base_footprint
/tf_static                  tf2_msgs/msg/TFMessage                  once: base_footprint ->
                                                                    base_link -> camera frames
/map                        nav_msgs/msg/OccupancyGrid              1 Hz of sim time, and at
                                                                    the end (the saved map)
/cmd_vel                    geometry_msgs/msg/Twist                 each tick (after the
                                                                    governor)
/mobile_base/events/bumper  kobuki_ros_interfaces/msg/BumperEvent   each bumper state change
/ground_truth/pose          geometry_msgs/msg/PoseStamped           each tick (frame map =
                                                                    world)
/plan                       nav_msgs/msg/Path                       when the strategy's plan
                                                                    changes (nav2's topic)
/goal_pose                  geometry_msgs/msg/PoseStamped           when its goal changes
/strategy/state             std_msgs/msg/String                     when its state changes
/camera/depth/image_raw     sensor_msgs/msg/Image (32FC1)           each scan, with depth on
/camera/depth/camera_info   sensor_msgs/msg/CameraInfo              with each image
==========================  ======================================  ===========================

/tf_static and /map are offered as transient-local ("latched") in the channels' QoS
metadata, as ``ros2 bag record`` stores them, so ``ros2 bag play`` latches them too. The
file's metadata record ``tb_explore`` holds the world, the start pose, the strategy (its label
and its own name), the seed and how the run ended (``stop_reason``: the summary's, or
``aborted`` when an error ended the run); ``tb_explore_start``, written as the run starts,
holds the world and the start pose, so that a bag cut by a kill still names its run.
"""

from __future__ import annotations

import contextlib
import logging
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from tb_explore.errors import TbExploreError
from tb_explore.msgs import DepthImage, OccupancyGrid, Pose2D
from tb_explore.record import messages as ros
from tb_explore.record.strategy_info import strategy_plan

log = logging.getLogger(__name__)

OPTICAL_FRAME = "camera_depth_optical_frame"
DEPTH_FRAME = "camera_depth_frame"
# camera_depth_frame -> camera_depth_optical_frame: z along the view, x right, y down
# (the URDF joint rpy = (-pi/2, 0, -pi/2) that every ROS camera description uses)
OPTICAL_RPY = (-math.pi / 2.0, 0.0, -math.pi / 2.0)

TOPICS: dict[str, str] = {
    "/scan": ros.LASER_SCAN,
    "/odom": ros.ODOMETRY,
    "/tf": ros.TF_MESSAGE,
    "/tf_static": ros.TF_MESSAGE,
    "/map": ros.OCCUPANCY_GRID,
    "/cmd_vel": ros.TWIST,
    "/mobile_base/events/bumper": ros.BUMPER_EVENT,
    "/ground_truth/pose": ros.POSE_STAMPED,
    "/plan": ros.PATH,
    "/goal_pose": ros.POSE_STAMPED,
    "/strategy/state": ros.STRING,
}
DEPTH_TOPICS: dict[str, str] = {
    "/camera/depth/image_raw": ros.IMAGE,
    "/camera/depth/camera_info": ros.CAMERA_INFO,
}
LATCHED = ("/tf_static", "/map")
START_METADATA = "tb_explore_start"  # world and start, written when the run starts
ABORTED = "aborted"  # the metadata's stop_reason when an exception ended the run
_MAX = "{sec: 2147483647, nsec: 4294967295}"


def _qos(latched: bool) -> str:
    """rosbag2's ``offered_qos_profiles`` YAML: reliable, keep last, latched or volatile."""
    durability = 1 if latched else 2  # TRANSIENT_LOCAL or VOLATILE
    return (
        f"- history: 1\n  depth: {1 if latched else 10}\n  reliability: 1\n"
        f"  durability: {durability}\n  deadline: {_MAX}\n  lifespan: {_MAX}\n"
        f"  liveliness: 1\n  liveliness_lease_duration: {_MAX}\n"
        "  avoid_ros_namespace_conventions: false\n"
    )


def require_record_extra() -> None:
    """Raise a one-line TbExploreError when the ``record`` extra is not installed."""
    import importlib.util

    for module in ("mcap", "rosbags"):
        if importlib.util.find_spec(module) is None:
            raise TbExploreError(
                f"recording bags needs the '{module}' package: pip install 'tb_explore[record]'"
            )


def check_bag_path(bag: Path, out_dir: Path) -> None:
    """Refuse (one line) a bag path that is one of the run's own outputs in ``out_dir``
    (``summary.json``, ``map.pgm``, ...): the outputs would overwrite the bag."""
    from tb_explore.trial.outputs import OUTPUT_FILES

    try:
        inside = bag.resolve().parent == out_dir.resolve()
    except OSError:
        return
    if inside and bag.name in OUTPUT_FILES:
        raise TbExploreError(
            f"--record '{bag}' is one of the run's own outputs in '{out_dir}': "
            "name the bag otherwise (e.g. run.mcap)"
        )
    if bag.resolve() == out_dir.resolve():
        raise TbExploreError(f"--record '{bag}' is the output folder: name a file in it")


class BagRecorder:
    """Writes what a run's robot sensed and did to ``path`` as an MCAP ROS 2 bag.

    Use as a run observer (``on_start``, ``on_tick``, ``on_end``). With ``record_depth`` it
    also writes the full depth image at each scan; it needs ``depth_source``, a callable that
    renders the full image at the current pose (``lambda: sim.render_depth(full=True)``),
    set before the first tick (or a ``render_depth`` callable on the RunStart). ``urdf_path``
    names the robot whose camera mount the static transforms use (the bundled TurtleBot 2
    when None). ``map_tf=False`` leaves map -> odom out of /tf: a bag to feed a SLAM node
    (slam_toolbox, gmapping), which publishes its own. Recording never changes the run.
    """

    def __init__(
        self,
        path: str | Path,
        record_depth: bool = False,
        depth_source: Callable[[], DepthImage] | None = None,
        urdf_path: str | Path | None = None,
        map_tf: bool = True,
    ) -> None:
        require_record_extra()
        self.path = Path(path)
        self.record_depth = record_depth
        self.depth_source = depth_source
        self.urdf_path = urdf_path
        self.map_tf = map_tf
        self.counts: dict[str, int] = {}  # messages written per topic
        self.write_time = 0.0  # [s] wall time spent converting and writing (benchmarks)
        self.error: str | None = None  # why the recording stopped early, if it did
        self._fh: BinaryIO | None = None
        self._writer: Any = None
        self._channels: dict[str, int] = {}
        self._next_map = 0.0  # [s] simulated time of the next 1 Hz /map
        self._last_grid: OccupancyGrid | None = None
        self._last_stamp = 0.0
        self._epoch_ns = 0  # [ns] record.epoch: bag stamps are simulated time + this
        self._meta: dict[str, str] = {}
        self._warned_depth = False
        self._state: str | None = None
        self._plan = np.zeros((0, 2))
        self._goal: tuple[float, float] | None = None
        self._in_flight: BaseException | None = None
        existed = self.path.exists()
        try:  # refuse an unusable output path before the run, not after it
            self.path.parent.mkdir(parents=True, exist_ok=True)
            with open(self.path, "ab"):
                pass
        except OSError as exc:
            raise TbExploreError(f"cannot write the bag '{self.path}': {exc.strerror}") from None
        if not existed:  # created by the check: the run creates it again (a run that never
            self.path.unlink()  # starts leaves no empty bag behind)

    # ------------------------------------------------------------------ observer
    def on_start(self, run: Any) -> None:
        """Open the MCAP writer, register the topics and write /tf_static."""
        from mcap.writer import CompressionType, Writer

        self._in_flight = sys.exc_info()[1]  # an exception a caller is handling already
        try:
            self._fh = open(self.path, "wb")  # noqa: SIM115 (closed in close())
        except OSError as exc:
            raise TbExploreError(f"cannot write the bag '{self.path}': {exc.strerror}") from None
        if self.depth_source is None:
            self.depth_source = getattr(run, "render_depth", None)
        config = getattr(run, "config", None)
        epoch_s = config.record.epoch if config is not None else 0.0
        self._epoch_ns = int(round(epoch_s * ros.NS_PER_S))
        try:
            with ros.epoch(self._epoch_ns):
                self._start(run, Writer(self._fh, compression=CompressionType.ZSTD))
        except Exception as exc:  # a full disk at the first write: the run goes on
            self.error = f"{type(exc).__name__}: {exc} (at the start)"
            log.error("recording stopped: %s", self.error)

    def _start(self, run: Any, writer: Any) -> None:
        """Start ``writer``: the topics, the start metadata and /tf_static, flushed."""
        assert self._fh is not None
        self._writer = writer
        self._writer.start(profile="ros2", library="tb_explore")
        topics = dict(TOPICS)
        if self.record_depth:
            topics.update(DEPTH_TOPICS)
        schemas: dict[str, int] = {}
        for topic, typename in topics.items():
            if typename not in schemas:
                schemas[typename] = self._writer.register_schema(
                    name=typename, encoding="ros2msg", data=ros.schema_text(typename).encode()
                )
            self._channels[topic] = self._writer.register_channel(
                topic=topic,
                message_encoding="cdr",
                schema_id=schemas[typename],
                metadata={"offered_qos_profiles": _qos(topic in LATCHED)},
            )
            self.counts[topic] = 0
        self._meta = {
            "world": str(run.world),
            "start": f"{run.start.x!r} {run.start.y!r} {run.start.theta!r}",
            "map_origin": f"{run.map_origin[0]!r} {run.map_origin[1]!r}",
            "map_resolution": repr(run.map_resolution),
            "map_shape": f"{run.map_shape[0]} {run.map_shape[1]}",
            "epoch_ns": str(self._epoch_ns),  # bag stamps = simulated time + this [ns]
        }
        # written at once (outside the chunks): a bag cut by a kill still names its run
        self._writer.add_metadata(START_METADATA, self._meta)
        self._write("/tf_static", 0.0, ros.tf_message(self._static_transforms(run.camera_offset)))
        self._fh.flush()

    def on_tick(self, tick: Any) -> None:
        """Write this tick's messages. A failure (a full disk) stops the recording with one
        logged error, not the run; ``error`` says what happened."""
        if self._writer is None or self.error is not None:
            return
        t0 = time.perf_counter()
        try:
            with ros.epoch(self._epoch_ns):
                self._tick(tick)
        except Exception as exc:
            self.error = f"{type(exc).__name__}: {exc} (at t={tick.stamp:.1f} s)"
            log.error("recording stopped: %s", self.error)
        self.write_time += time.perf_counter() - t0

    def _tick(self, tick: Any) -> None:
        s = tick.stamp
        self._last_stamp = s
        for event in tick.bumper_events:
            self._write("/mobile_base/events/bumper", event.stamp, ros.bumper_event(event))
        if tick.scan is not None:
            self._write("/scan", tick.scan.header.stamp, ros.laser_scan(tick.scan))
            if self.record_depth:
                self._write_depth(tick)
        odom = tick.odom
        self._write("/odom", odom.header.stamp, ros.odometry(odom))
        transforms = [ros.planar_transform(s, "odom", odom.child_frame_id, odom.pose2d)]
        if self.map_tf:
            transforms.insert(0, ros.planar_transform(s, "map", "odom", tick.map_to_odom))
        self._write("/tf", s, ros.tf_message(transforms))
        self._write("/cmd_vel", s, ros.twist(tick.cmd))
        self._write("/ground_truth/pose", s, ros.pose_stamped(s, "map", tick.true_pose))
        self._write_strategy(s, tick)
        self._last_grid = tick.grid
        if s >= self._next_map - 1e-9:
            self._write("/map", s, ros.occupancy_grid(tick.grid, s))
            self._next_map = math.floor(s + 1e-9) + 1.0

    def on_end(self, record: Any) -> None:
        """Write the final map (the one saved as map.pgm) and the run's metadata; close.

        The metadata's ``stop_reason`` is the record's, except while an exception ends the
        run (the run is discarded): then it is ``aborted``, whatever the record says. A bag
        that stopped early (``error``) is closed with what it has (cut, when the disk is
        full: ``tb_explore bag recover`` and the replay read it); ``raise_if_failed`` then
        tells the run."""
        t0 = time.perf_counter()
        try:
            if self._writer is not None and self.error is None:
                with ros.epoch(self._epoch_ns):
                    self._finish(record)
            self.close()  # a bag that stopped early is closed with what it has
        except Exception as exc:  # a failed bag must not fail the run's other outputs
            if self.error is None:
                self.error = f"{type(exc).__name__}: {exc}"
                log.error("the bag '%s' could not be finished: %s", self.path, self.error)
            self._writer = None
            if self._fh is not None:
                with contextlib.suppress(OSError):
                    self._fh.close()
                self._fh = None
        self.write_time += time.perf_counter() - t0

    def _finish(self, record: Any) -> None:
        """The final /map and the run's metadata."""
        stamp = float(getattr(record, "sim_time", self._last_stamp))
        mapper = getattr(record, "mapper", None)
        grid = mapper.to_msg(stamp) if mapper is not None else self._last_grid
        if grid is not None:
            self._write("/map", stamp, ros.occupancy_grid(grid, stamp))
        self._meta["strategy"] = str(getattr(record, "strategy", ""))
        self._meta["strategy_name"] = str(getattr(record, "strategy_name", "") or "")
        self._meta["seed"] = str(getattr(record, "seed", ""))
        self._meta.update(self._ending(record))
        self._meta["sim_time"] = repr(stamp)
        self._writer.add_metadata("tb_explore", self._meta)

    def _ending(self, record: Any) -> dict[str, str]:
        """The stop reason for the metadata (and what aborted the run, if something did)."""
        reason = str(getattr(record, "stop_reason", "") or "")
        exc = sys.exc_info()[1]
        if exc is None or exc is self._in_flight:
            return {"stop_reason": reason}
        first = (str(exc).strip().splitlines() or [""])[0][:300]
        return {"stop_reason": ABORTED, "aborted_by": f"{type(exc).__name__}: {first}".strip()}

    def raise_if_failed(self) -> None:
        """Raise an :class:`OutputError` (one line, the output error's exit code) when the
        bag could not be written whole (a full disk): the run's other outputs are kept."""
        if self.error is not None:
            from tb_explore.trial.outputs import OutputError

            raise OutputError(
                f"the bag '{self.path}' is incomplete: {self.error}; the run's other outputs "
                "are written, and the bag's complete chunks can be read (tb_explore bag recover)"
            )

    # ------------------------------------------------------------------ writing
    def close(self) -> None:
        """Finish the MCAP file (summary and index) and close it (safe to call twice)."""
        if self._writer is not None:
            self._writer.finish()
            self._writer = None
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def _write(self, topic: str, stamp: float, msg: Any) -> None:
        ns = ros.stamp_ns(stamp)
        n = self.counts[topic]
        self._writer.add_message(self._channels[topic], ns, ros.serialize(msg), ns, sequence=n)
        self.counts[topic] = n + 1

    def _write_strategy(self, s: float, tick: Any) -> None:
        """The strategy's state label, plan and goal, each when it changes."""
        if tick.state != self._state:
            self._state = tick.state
            self._write("/strategy/state", s, ros.string(str(tick.state)))
        plan, goal = strategy_plan(tick.strategy)
        if plan is None:
            plan = np.zeros((0, 2))
        if not np.array_equal(plan, self._plan):
            self._plan = plan.copy()
            self._write("/plan", s, ros.path(s, "map", plan))
        if goal != self._goal and goal is not None:
            yaw = math.atan2(goal[1] - tick.pose.y, goal[0] - tick.pose.x)
            self._write("/goal_pose", s, ros.pose_stamped(s, "map", Pose2D(*goal, yaw)))
        self._goal = goal

    def _write_depth(self, tick: Any) -> None:
        depth = getattr(tick, "depth", None)
        if depth is None and self.depth_source is not None:
            depth = self.depth_source()
        if depth is None:
            if not self._warned_depth:
                log.warning("--record-depth: no full depth image is available; none recorded")
                self._warned_depth = True
            return
        s = tick.scan.header.stamp
        info = depth.info
        self._write("/camera/depth/image_raw", s, ros.depth_image(depth, OPTICAL_FRAME))
        self._write(
            "/camera/depth/camera_info",
            s,
            ros.camera_info(
                s, OPTICAL_FRAME, info.width, info.height, info.fx, info.fy, info.cx, info.cy
            ),
        )

    def _static_transforms(self, camera: Pose2D) -> list[Any]:
        """base_footprint -> base_link -> camera_depth_frame -> camera_depth_optical_frame."""
        from tb_explore.sim.robot_model import read_robot_geometry

        geo = read_robot_geometry(self.urdf_path)
        base_z = geo.base_link_height  # [m] base_link above base_footprint
        identity = (0.0, 0.0, 0.0, 1.0)
        cam_q = ros.quaternion_xyzw(0.0, geo.camera_pitch, camera.theta)
        return [
            ros.transform(0.0, geo.root_link, geo.base_link, (0.0, 0.0, base_z), identity),
            ros.transform(
                0.0,
                geo.base_link,
                geo.camera_frame,
                (camera.x, camera.y, geo.camera_z - base_z),
                cam_q,
            ),
            ros.transform(
                0.0, geo.camera_frame, OPTICAL_FRAME, (0.0,) * 3, ros.quaternion_xyzw(*OPTICAL_RPY)
            ),
        ]
