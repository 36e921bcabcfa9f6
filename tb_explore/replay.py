"""``python -m tb_explore replay RUN_DIR_OR_BAG``: play a recorded run back in the live view.

A source is a bag (an ``.mcap`` file, or a folder holding one: scans, the growing map, the
plan, ground truth) or a run's output folder (``trajectory.csv`` with the final map
``map.yaml``: the robot's paths over the map it ended with). In a window, playback runs at
``--speed`` times simulated time (default 1), space pauses and resumes, closing the window
ends it. ``--gif OUT.gif`` (Pillow) or ``--video OUT.mp4`` (needs ffmpeg) renders the
replay to a file instead, at ``--fps`` frames per second of output and ``--speed`` (default
20) simulated seconds per second.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import shutil
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from tb_explore.cli import OneLineParser, positive_number
from tb_explore.core.geometry import pose2d_compose
from tb_explore.errors import TbExploreError
from tb_explore.msgs import Header, MapMetaData, OccupancyGrid, Pose2D

PROG = "tb-explore replay"
DEFAULT_FILE_SPEED = 20.0  # [sim s / s] for --gif and --video
VIDEO_SUFFIXES = (".mp4", ".mkv", ".mov", ".avi")  # containers that take H.264 from ffmpeg
WINDOW_FPS = 30.0  # [frames/s] redraws of the replay window at most


def build_parser() -> argparse.ArgumentParser:
    """The replay command's parser."""
    p = OneLineParser(
        prog=PROG,
        description="Play a recorded run (a ROS 2 bag or a run folder) back in the live view "
        "(space pauses), or render it to a GIF or a video.",
    )
    p.add_argument("source", type=Path, help="a bag (.mcap or a folder with one) or a run folder")
    p.add_argument(
        "--speed",
        type=positive_number,
        default=None,
        metavar="X",
        help=f"simulated seconds per second (window: 1, files: {DEFAULT_FILE_SPEED:g})",
    )
    out = p.add_mutually_exclusive_group()
    out.add_argument("--gif", type=Path, metavar="OUT.gif", help="render to a GIF (Pillow)")
    out.add_argument("--video", type=Path, metavar="OUT.mp4", help="render to a video (ffmpeg)")
    p.add_argument("--fps", type=positive_number, default=10.0, help="frames per second of a file")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


# ---------------------------------------------------------------------- sources
def load_run_dir(folder: Path):
    """A run folder's trajectory.csv and final map as replay frames (no scans)."""
    from tb_explore.core.mapserver import read_map
    from tb_explore.record.read import RecordedRun, ReplayFrame

    traj = folder / "trajectory.csv"
    try:
        text = traj.read_text(encoding="utf-8")
    except OSError as exc:
        raise TbExploreError(f"cannot read '{traj}': {exc.strerror}") from None
    except UnicodeDecodeError:
        raise TbExploreError(f"'{traj}' is not a tb_explore trajectory (not UTF-8 text)") from None
    cut = None
    if text and not text.endswith("\n"):  # a run killed while writing: drop the cut line
        text = text[: text.rfind("\n") + 1]
        cut = f"'{traj}' ends in a cut line: replaying its complete rows"
    rows = list(csv.DictReader(io.StringIO(text, newline="")))
    meta: dict[str, str] = {}
    summary = folder / "summary.json"
    if summary.exists():
        try:
            s = json.loads(summary.read_text(encoding="utf-8"))
            meta = {k: str(s[k]) for k in ("world", "strategy", "seed") if k in s}
        except (OSError, ValueError, TypeError):
            meta = {}
    grid = None
    if (folder / "map.yaml").exists():
        loaded = read_map(folder / "map.yaml")
        h, w = loaded.classes.shape
        info = MapMetaData(loaded.resolution, w, h, Pose2D(*loaded.origin))
        grid = OccupancyGrid(Header(0.0, "map"), info, loaded.classes)
    frames = []
    last_state = None
    try:
        for row in rows:
            yaw = float(row["odom_yaw"])  # scan matching moves x, y only: map yaw = odom yaw
            true = (float(row["true_x"]), float(row["true_y"]), float(row["true_yaw"]))
            frame = ReplayFrame(
                t=float(row["t"]),
                pose=Pose2D(float(row["map_x"]), float(row["map_y"]), yaw),
                true_pose=Pose2D(*true),
                v=float(row["cmd_v"]),
                w=float(row["cmd_w"]),
            )
            if row["state"] != last_state:
                frame.state = last_state = row["state"]
            frames.append(frame)
    except (KeyError, ValueError, TypeError) as exc:  # TypeError: a row with missing fields
        line = len(frames) + 2
        raise TbExploreError(
            f"'{traj}' is not a tb_explore trajectory (line {line}: {exc})"
        ) from None
    if not frames:
        raise TbExploreError(f"'{traj}' has no rows to replay")
    frames[0].grid = grid
    return RecordedRun(frames, Pose2D(), meta, str(folder), cut=cut)


def load_source(source: Path):
    """The recorded run at ``source``: a bag file, a folder with a bag, or a run folder."""
    from tb_explore.record.read import read_bag

    if not source.exists():
        raise TbExploreError(f"'{source}' does not exist")
    if source.is_file() or any(source.glob("*.mcap")):
        from tb_explore.record.bag import require_record_extra

        require_record_extra()
        return read_bag(source)
    if (source / "trajectory.csv").exists():
        return load_run_dir(source)
    raise TbExploreError(f"'{source}' is neither a bag (.mcap) nor a run folder (trajectory.csv)")


# ---------------------------------------------------------------------- playing
class Player:
    """Feeds a recorded run's frames into a ``LiveView`` up to a simulated time."""

    def __init__(self, run, view) -> None:
        self.run = run
        self.view = view
        self.index = 0
        self.t0 = run.frames[0].t
        self.t_end = run.frames[-1].t
        view.title = run.meta.get("world", Path(run.source).stem)
        view.camera = run.camera

    @property
    def done(self) -> bool:
        """True once every frame was shown."""
        return self.index >= len(self.run.frames)

    def advance_to(self, t: float) -> None:
        """Apply every frame stamped at or before ``t`` [s]."""
        view, st, frames = self.view, self.view.view_state, self.run.frames
        while self.index < len(frames) and frames[self.index].t <= t + 1e-9:
            f = frames[self.index]
            self.index += 1
            st.stamp, st.pose, st.v, st.w = f.t, f.pose, f.v, f.w
            view.path.add(f.pose.x, f.pose.y)
            if f.true_pose is not None:
                st.true_pose = f.true_pose
                view.true_path.add(f.true_pose.x, f.true_pose.y)
            if f.state is not None:
                st.state = f.state
            if f.scan is not None:
                st.scan, st.scan_pose = f.scan, pose2d_compose(f.pose, self.run.camera)
            if f.grid is not None:
                st.grid = f.grid
            if f.plan is not None:
                st.plan = f.plan if len(f.plan) else None
                if not len(f.plan):
                    st.goal = None
            if f.goal is not None:
                st.goal = f.goal
            st.bumps.extend(f.bumps)


def play_window(run, speed: float) -> None:
    """Play in a window at ``speed`` until the end (then hold the last frame) or closed."""
    from tb_explore.viz.live import LiveView

    view = LiveView(refresh_hz=WINDOW_FPS, window=True, budget=1.0)
    player = Player(run, view)
    play_t = 0.0  # [s] simulated time since the first frame
    last = time.perf_counter()
    while view.has_window and not player.done:
        now = time.perf_counter()
        if not view.paused:
            play_t += (now - last) * speed
        last = now
        player.advance_to(player.t0 + play_t)
        view.draw()
        view.pump(1.0 / WINDOW_FPS)
    view.wait_closed()


def frame_times(run, speed: float, fps: float) -> list[float]:
    """Simulated times [s] of a file's frames: every speed/fps seconds, and the last."""
    t0, t1 = run.frames[0].t, run.frames[-1].t
    step = speed / fps
    n = int(math.floor((t1 - t0) / step + 1e-9))
    times = [t0 + k * step for k in range(n + 1)]
    if times[-1] < t1 - 1e-9:
        times.append(t1)
    return times


def render_frames(run, speed: float, fps: float, progress=None):
    """Yield (H, W, 3) uint8 frames of the replay, ``speed`` sim s per second of output."""
    from tb_explore.viz.live import LiveView

    view = LiveView(window=False, size_in=5.0, dpi=90)
    player = Player(run, view)
    for t in frame_times(run, speed, fps):
        player.advance_to(t)
        if progress is not None:
            progress(t - player.t0, 0.0, view.view_state.state)
        yield view.rgb()


def write_gif(run, out: Path, speed: float, fps: float, progress=None) -> int:
    """Render the replay to a looping GIF; returns the number of frames."""
    from PIL import Image

    images = [
        Image.fromarray(rgb).quantize(colors=64) for rgb in render_frames(run, speed, fps, progress)
    ]
    try:
        images[0].save(
            out,
            save_all=True,
            append_images=images[1:],
            duration=int(round(1000.0 / fps)),
            loop=0,
            optimize=True,
        )
    except (OSError, ValueError) as exc:  # ValueError: a format Pillow cannot write
        raise TbExploreError(
            f"cannot write '{out}': {getattr(exc, 'strerror', None) or exc}"
        ) from None
    return len(images)


def write_video(run, out: Path, speed: float, fps: float, progress=None) -> int:
    """Render the replay to an H.264 video through ffmpeg; returns the number of frames."""
    ffmpeg = shutil.which("ffmpeg")
    if ffmpeg is None:
        raise TbExploreError("--video needs ffmpeg on PATH, and it is not there (try --gif)")
    frames = render_frames(run, speed, fps, progress)
    first = next(frames)
    h, w = first.shape[:2]
    cmd = [
        ffmpeg, "-loglevel", "error", "-y", "-f", "rawvideo", "-pix_fmt", "rgb24",
        "-s", f"{w}x{h}", "-r", f"{fps:g}", "-i", "-",
        "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-pix_fmt", "yuv420p", "-c:v", "libx264",
        str(out),
    ]  # fmt: skip
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE)
    assert proc.stdin is not None
    n = 0
    try:
        for rgb in _chain(first, frames):
            proc.stdin.write(np.ascontiguousarray(rgb).tobytes())
            n += 1
    except BrokenPipeError:
        pass
    finally:
        proc.stdin.close()
        code = proc.wait()
    if code != 0:
        raise TbExploreError(f"ffmpeg failed to write '{out}' (exit code {code})")
    return n


def _chain(first, rest):
    """``first``, then everything in ``rest``."""
    yield first
    yield from rest


# ---------------------------------------------------------------------- command
def check_output(gif: Path | None, video: Path | None) -> None:
    """Refuse an output file whose suffix does not name its format, or whose folder is
    missing, before anything is read or rendered."""
    if gif is not None and gif.suffix.lower() != ".gif":
        raise TbExploreError(f"--gif writes a GIF: name the file OUT.gif, not '{gif}'")
    if video is not None and video.suffix.lower() not in VIDEO_SUFFIXES:
        raise TbExploreError(
            f"--video writes H.264: name the file with one of {', '.join(VIDEO_SUFFIXES)}, "
            f"not '{video}'"
        )
    out = gif or video
    if out is not None and not out.parent.is_dir():
        raise TbExploreError(f"cannot write '{out}': no such folder")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``tb-explore replay``; returns the exit code."""
    args = build_parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    try:
        check_output(args.gif, args.video)
        run = load_source(args.source)
        if run.cut:
            sys.stderr.write(f"{PROG}: warning: {run.cut}\n")
        to_file = args.gif or args.video
        speed = args.speed if args.speed is not None else (DEFAULT_FILE_SPEED if to_file else 1.0)
        if to_file is None:
            from tb_explore.viz.live import window_available

            if not window_available():
                raise TbExploreError(
                    "no display for the replay window: render it with --gif OUT.gif or "
                    "--video OUT.mp4"
                )
            play_window(run, speed)
            return 0
        if args.video is not None and shutil.which("ffmpeg") is None:
            raise TbExploreError("--video needs ffmpeg on PATH, and it is not there (try --gif)")
        from tb_explore.progress import RunProgress

        span = run.frames[-1].t - run.frames[0].t
        bar = RunProgress(span, f"replay {Path(run.source).name}", enabled=not args.quiet)
        try:
            writer = write_gif if args.gif is not None else write_video
            n = writer(run, to_file, speed, args.fps, bar)
        finally:
            bar.close()
        if not args.quiet:
            print(f"{to_file}: {n} frames, {span:.0f} s of run at {speed:g}x, {args.fps:g} fps")
        return 0
    except TbExploreError as exc:
        sys.stderr.write(f"{PROG}: error: {exc}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write(f"\n{PROG}: interrupted\n")
        return 130


if __name__ == "__main__":
    sys.exit(main())
