"""Render the Kinect depth image at a pose in a world and show the laser scan made from it.

    tools/depth_to_scan --world W --pose X Y YAW [--json] [--plot FILE.png] [--verbose]

Prints a summary of the LaserScan (beam count, finite beams, ranges, angles); with --json
prints the whole LaserScan as JSON (NaN ranges as null) and nothing else on stdout; with
--plot writes the depth image (scan rows marked) and the scan over the world's ground truth.
A world or pose error, or a --plot file whose folder is missing or not writable, prints
one line and exits with code 2 (before anything is simulated).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
from pathlib import Path

from tb_explore.errors import TbExploreError
from tb_explore.msgs import LaserScan


def scan_to_dict(scan: LaserScan) -> dict:
    """The LaserScan as JSON-ready data (NaN -> None, +/-Inf -> "inf"/"-inf" strings)."""

    def value(r: float) -> float | str | None:
        if math.isnan(r):
            return None
        if math.isinf(r):
            return "inf" if r > 0 else "-inf"
        return float(r)

    return {
        "header": {"stamp": scan.header.stamp, "frame_id": scan.header.frame_id},
        "angle_min": scan.angle_min,
        "angle_max": scan.angle_max,
        "angle_increment": scan.angle_increment,
        "time_increment": scan.time_increment,
        "scan_time": scan.scan_time,
        "range_min": scan.range_min,
        "range_max": scan.range_max,
        "ranges": [value(float(r)) for r in scan.ranges],
    }


def summary(scan: LaserScan) -> str:
    """A few lines describing the scan."""
    import numpy as np

    finite = np.isfinite(scan.ranges)
    lines = [
        f"beams {len(scan.ranges)}, finite {int(finite.sum())}, "
        f"NaN {int(np.isnan(scan.ranges).sum())}, Inf {int(np.isinf(scan.ranges).sum())}",
        f"angle_min {scan.angle_min:+.6f} rad, angle_max {scan.angle_max:+.6f} rad, "
        f"angle_increment {scan.angle_increment:.8f} rad",
        f"range_min {scan.range_min:g} m, range_max {scan.range_max:g} m",
    ]
    if finite.any():
        r = scan.ranges[finite]
        a = scan.angles[finite]
        i, j = int(np.argmin(r)), int(np.argmax(r))
        lines.append(
            f"nearest {r[i]:.3f} m at {math.degrees(a[i]):+.1f} deg, "
            f"farthest {r[j]:.3f} m at {math.degrees(a[j]):+.1f} deg "
            "(angles CCW from the camera axis; ranges[0] is the robot's right)"
        )
    else:
        lines.append("no finite beam")
    return "\n".join(lines)


def plot_path_problem(plot: str) -> str | None:
    """Why the picture cannot be written to ``plot``, or None."""
    import os

    path = Path(plot).expanduser()
    folder = path.parent
    if path.is_dir():
        return f"'{plot}' is a folder, not a picture file"
    if not folder.is_dir():
        what = "is not a folder" if folder.exists() else "does not exist"
        return f"cannot write the plot to '{plot}': the folder '{folder}' {what}"
    if not os.access(folder, os.W_OK):
        return f"cannot write the plot to '{plot}': the folder '{folder}' is not writable"
    return None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="depth_to_scan", description=__doc__.splitlines()[0])
    ap.add_argument("--world", required=True, help="world file or bundled world name")
    ap.add_argument(
        "--pose",
        nargs=3,
        type=float,
        metavar=("X", "Y", "YAW"),
        help="robot pose [m m rad] (default: the world's start)",
    )
    ap.add_argument("--json", action="store_true", help="print the LaserScan as JSON only")
    ap.add_argument("--plot", metavar="FILE.png", help="write the depth image and scan plot")
    ap.add_argument("--verbose", action="store_true", help="show PyBullet's own output too")
    args = ap.parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )

    if args.plot and (problem := plot_path_problem(args.plot)):
        print(f"depth_to_scan: {problem}", file=sys.stderr)
        return 2

    from tb_explore.config import Config
    from tb_explore.core.depth import depth_to_scan, scan_rows
    from tb_explore.msgs import Pose2D
    from tb_explore.sim.simulation import Simulation
    from tb_explore.world.loader import load

    cfg = Config()
    try:
        world = load(args.world)
        start = Pose2D(*args.pose) if args.pose else (world.start or Pose2D())
        with Simulation(world, cfg, start=start, verbose=args.verbose) as sim:
            full = sim.render_depth(full=True)
            camera = sim.camera_offset()
            radius = sim.robot.base_radius
    except TbExploreError as exc:
        print(f"depth_to_scan: {exc}", file=sys.stderr)
        return 2
    scan = depth_to_scan(full, cfg.scan, full.header.stamp, 1.0 / cfg.sim.scan_hz)
    if args.json:
        print(json.dumps(scan_to_dict(scan)))
    else:
        print(f"world {world.name}, robot at ({start.x:.3f}, {start.y:.3f}, {start.theta:.3f})")
        print(summary(scan))
    if args.plot:
        from tb_explore.viz.scan_plot import save_scan_figure, scan_figure

        try:
            from tb_explore.world.truth import ground_truth

            truth = ground_truth(world, resolution=cfg.mapper.resolution)
        except ImportError:  # older checkouts without the ground-truth module
            truth = None
        first, last = scan_rows(full.info, cfg.scan)
        title = f"{world.name} at ({start.x:.2f}, {start.y:.2f}, {start.theta:.2f})"
        fig = scan_figure(full, scan, start, camera, first, last, truth, radius, title)
        try:
            out = save_scan_figure(fig, args.plot)
        except OSError as exc:
            print(f"depth_to_scan: cannot write the plot to '{args.plot}': {exc}", file=sys.stderr)
            return 1
        if not args.json:
            print(f"plot written to {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
