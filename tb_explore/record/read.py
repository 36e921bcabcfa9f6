"""Reading a run back from a bag: one ``ReplayFrame`` per control tick, for the replay.

Ticks are the ``/tf`` messages (map -> odom -> base_footprint gives the robot's map pose);
the other topics attach to the tick at or after their stamp: ``/scan``, ``/map``,
``/cmd_vel``, ``/ground_truth/pose``, ``/strategy/state``, ``/plan``, ``/goal_pose`` and the
bumper events. The camera mount comes from ``/tf_static``. Topics a bag lacks are left out
of its frames (a bag from elsewhere with ``/tf``, ``/scan`` and ``/map`` replays too).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tb_explore.errors import TbExploreError
from tb_explore.msgs import (
    Header,
    LaserScan,
    MapMetaData,
    OccupancyGrid,
    Pose2D,
    Quaternion,
)
from tb_explore.record import messages as ros
from tb_explore.record.bag import START_METADATA

BUMPER_TOPICS = ("/mobile_base/events/bumper", "/events/bumper")
# [rad] where each bumper (LEFT, CENTER, RIGHT) is marked when a bag has no contact point
BUMPER_BEARINGS = (math.radians(60.0), 0.0, math.radians(-60.0))
BASE_RADIUS = 0.178  # [m] Kobuki base


@dataclass
class ReplayFrame:
    """One control tick of a recorded run."""

    t: float  # [s] simulated
    pose: Pose2D  # map-frame pose of base_footprint (what the robot believed)
    true_pose: Pose2D | None = None  # ground truth, when recorded
    v: float = 0.0  # [m/s] command
    w: float = 0.0  # [rad/s] command
    state: str | None = None  # the strategy's state when it changed here
    scan: LaserScan | None = None  # a scan taken at this tick
    grid: OccupancyGrid | None = None  # a map published at this tick
    plan: np.ndarray | None = None  # a new plan (N, 2) [m] at this tick
    goal: tuple[float, float] | None = None  # a new goal [m] at this tick
    bumps: list[tuple[float, float]] = field(default_factory=list)  # [m] world hit points


@dataclass
class RecordedRun:
    """A run read back: its frames, the camera mount and its metadata."""

    frames: list[ReplayFrame]
    camera: Pose2D  # base_footprint -> camera_depth_frame, planar
    meta: dict[str, str]
    source: str
    cut: str | None = None  # why only part of the source was read (a bag cut by a kill)


def _yaw(q: Any) -> float:
    """Yaw [rad] of a decoded geometry_msgs/Quaternion."""
    return Quaternion(float(q.x), float(q.y), float(q.z), float(q.w)).yaw


def _planar(tf: Any) -> Pose2D:
    t = tf.translation
    return Pose2D(float(t.x), float(t.y), _yaw(tf.rotation))


def _compose(a: Pose2D, b: Pose2D) -> Pose2D:
    c, s = math.cos(a.theta), math.sin(a.theta)
    return Pose2D(a.x + c * b.x - s * b.y, a.y + s * b.x + c * b.y, a.theta + b.theta)


def _seconds(stamp: Any, epoch_ns: int) -> float:
    """The simulated time [s] of a builtin_interfaces/Time written with ``epoch_ns``."""
    return ros.simulated_seconds(int(stamp.sec) * ros.NS_PER_S + int(stamp.nanosec), epoch_ns)


def _scan(msg: Any, epoch_ns: int) -> LaserScan:
    return LaserScan(
        header=Header(_seconds(msg.header.stamp, epoch_ns), msg.header.frame_id),
        angle_min=float(msg.angle_min),
        angle_max=float(msg.angle_max),
        angle_increment=float(msg.angle_increment),
        time_increment=float(msg.time_increment),
        scan_time=float(msg.scan_time),
        range_min=float(msg.range_min),
        range_max=float(msg.range_max),
        ranges=np.asarray(msg.ranges, dtype=np.float32),
    )


def _grid(msg: Any, epoch_ns: int) -> OccupancyGrid:
    info = msg.info
    o = info.origin
    origin = Pose2D(float(o.position.x), float(o.position.y), _yaw(o.orientation))
    data = np.asarray(msg.data, dtype=np.int8).reshape(int(info.height), int(info.width))
    meta = MapMetaData(float(info.resolution), int(info.width), int(info.height), origin)
    header = Header(_seconds(msg.header.stamp, epoch_ns), msg.header.frame_id)
    return OccupancyGrid(header, meta, data)


def bag_epoch_ns(meta: dict[str, str]) -> int:
    """[ns] the bag's stamp of simulated time 0 (its metadata's ``epoch_ns``; 0 for bags
    written before there was one)."""
    try:
        return int(meta.get("epoch_ns", "0"))
    except ValueError:
        text = f"{meta['epoch_ns']!r:.40}"
        raise TbExploreError(f"bag metadata epoch_ns is not an integer: {text}") from None


def bag_file(path: Path) -> Path:
    """The MCAP file of a path: the file itself, or the one .mcap file in a folder."""
    if path.is_dir():
        found = sorted(path.glob("*.mcap"))
        if not found:
            raise TbExploreError(f"no .mcap bag in '{path}'")
        return found[0]
    return path


def read_bag(path: str | Path) -> RecordedRun:
    """Read a bag (an .mcap file, or a folder holding one) into per-tick frames.

    A bag cut by a kill (no summary, no footer) is read up to its last complete chunk with
    mcap's stream reader; the run's ``cut`` then says so."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    file = bag_file(Path(path))
    try:
        with open(file, "rb") as fh:
            reader = make_reader(fh)
            meta: dict[str, str] = {}
            for record in reader.iter_metadata():
                if record.name in (START_METADATA, "tb_explore"):
                    meta.update(record.metadata)
            frames, chain = _frames(reader.iter_messages(log_time_order=True), meta)
        cut = None
    except OSError as exc:
        raise TbExploreError(f"cannot read the bag '{file}': {exc.strerror}") from None
    except (McapError, ValueError, KeyError, AssertionError, struct.error) as exc:
        frames, chain, meta, cut = _read_cut(file, exc)
    if not frames:
        raise TbExploreError(f"'{file}' has no /tf map -> odom -> base_footprint to replay")
    scan_frame = next((f.scan.header.frame_id for f in frames if f.scan is not None), "")
    return RecordedRun(frames, _camera(chain, scan_frame), meta, str(file), cut=cut)


def _read_cut(file: Path, first: BaseException) -> tuple[list, dict, dict[str, str], str]:
    """Frames, static transforms, metadata and a note of a bag the seeking reader refused:
    what mcap's stream reader recovers, in log-time order."""
    from tb_explore.record.recover import salvage

    found = salvage(file)
    if found.complete or not found.messages:  # not a cut bag: a broken one
        raise TbExploreError(f"'{file}' is not a readable MCAP bag ({first})") from None
    meta = {**found.metadata_named(START_METADATA), **found.metadata_named("tb_explore")}
    ordered = sorted(found.messages, key=lambda m: m.log_time)  # stable: file order in ties
    triples = (
        (found.schemas.get(found.channels[m.channel_id].schema_id), found.channels[m.channel_id], m)
        for m in ordered
        if m.channel_id in found.channels
    )
    try:
        frames, chain = _frames(triples, meta)
    except (ValueError, KeyError, AssertionError, struct.error) as exc:
        raise TbExploreError(f"'{file}' is not a readable MCAP bag ({exc})") from None
    return frames, chain, meta, found.describe_cut()


def _frames(
    messages: Iterable[tuple[Any, Any, Any]], meta: dict[str, str]
) -> tuple[list[ReplayFrame], dict[tuple[str, str], Pose2D]]:
    """Per-tick frames and the static transforms from (schema, channel, message) triples
    in log-time order."""
    frames: list[ReplayFrame] = []
    pending_scans: list[LaserScan] = []
    pending_bumps: list[int] = []
    camera_chain: dict[tuple[str, str], Pose2D] = {}
    map_to_odom: Pose2D | None = None  # from /tf; the metadata's start pose without it
    current: ReplayFrame | None = None
    epoch_ns = bag_epoch_ns(meta)
    for schema, channel, message in messages:
        topic = channel.topic
        if schema is None or schema.encoding != "ros2msg":
            continue
        if topic not in _WANTED and topic not in BUMPER_TOPICS:
            continue
        msg = ros.deserialize(message.data, schema.name)
        t = ros.simulated_seconds(message.log_time, epoch_ns)
        if topic == "/tf_static":
            for tf in msg.transforms:
                key = (tf.header.frame_id, tf.child_frame_id)
                camera_chain[key] = _planar(tf.transform)
        elif topic == "/tf":
            base = None
            for tf in msg.transforms:
                parent, child = tf.header.frame_id, tf.child_frame_id
                if (parent, child) == ("map", "odom"):
                    map_to_odom = _planar(tf.transform)
                elif parent == "odom" and child.startswith("base_"):
                    base = _planar(tf.transform)
            if base is None:
                continue
            if map_to_odom is None:
                map_to_odom = _start_pose(meta)
            current = ReplayFrame(t, _compose(map_to_odom, base))
            if pending_scans:
                current.scan = pending_scans[-1]
                pending_scans.clear()
            for which in pending_bumps:
                current.bumps.append(_bump_point(current.pose, which))
            pending_bumps.clear()
            frames.append(current)
        elif topic == "/scan":
            pending_scans.append(_scan(msg, epoch_ns))
        elif topic in BUMPER_TOPICS:
            if int(msg.state) == 1:
                pending_bumps.append(int(msg.bumper))
        elif current is None:
            continue
        elif topic == "/map":
            current.grid = _grid(msg, epoch_ns)
        elif topic == "/cmd_vel":
            current.v, current.w = float(msg.linear.x), float(msg.angular.z)
        elif topic == "/ground_truth/pose":
            p = msg.pose
            current.true_pose = Pose2D(p.position.x, p.position.y, _yaw(p.orientation))
        elif topic == "/strategy/state":
            current.state = str(msg.data)
        elif topic == "/plan":
            pts = [(p.pose.position.x, p.pose.position.y) for p in msg.poses]
            current.plan = np.array(pts, dtype=float).reshape(-1, 2)
        elif topic == "/goal_pose":
            current.goal = (float(msg.pose.position.x), float(msg.pose.position.y))
    return frames, camera_chain


_WANTED = (
    "/tf",
    "/tf_static",
    "/scan",
    "/map",
    "/cmd_vel",
    "/ground_truth/pose",
    "/strategy/state",
    "/plan",
    "/goal_pose",
)


def _start_pose(meta: dict[str, str]) -> Pose2D:
    """The run's start pose from the bag's metadata (the odom frame's pose in the map)."""
    try:
        x, y, yaw = (float(v) for v in meta.get("start", "0 0 0").split())
    except ValueError:
        return Pose2D()
    return Pose2D(x, y, yaw)


def _bump_point(pose: Pose2D, which: int) -> tuple[float, float]:
    """Where a bumper touched, on the base edge in the bumper's direction (world [m])."""
    a = pose.theta + BUMPER_BEARINGS[which if 0 <= which < 3 else 1]
    return (pose.x + BASE_RADIUS * math.cos(a), pose.y + BASE_RADIUS * math.sin(a))


def _camera(chain: dict[tuple[str, str], Pose2D], target: str) -> Pose2D:
    """base_footprint -> ``target`` (the scan's frame) from the static transforms, planar;
    the identity when the chain does not reach it."""
    pose = Pose2D()
    frame = "base_footprint"
    for _ in range(len(chain)):
        if frame == target:
            return pose
        step = next(((p, c) for p, c in chain if p == frame and _leads_to(chain, c, target)), None)
        if step is None:
            break
        pose = _compose(pose, chain[step])
        frame = step[1]
    return pose if frame == target else Pose2D()


def _leads_to(chain: dict[tuple[str, str], Pose2D], frame: str, target: str) -> bool:
    """True when ``target`` is ``frame`` or below it in the static tree."""
    seen = {frame}
    todo = [frame]
    while todo:
        f = todo.pop()
        if f == target:
            return True
        for p, c in chain:
            if p == f and c not in seen:
                seen.add(c)
                todo.append(c)
    return False
