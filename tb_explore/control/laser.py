"""The seed's ``laserCallback``: nearest and average range in a window around the scan centre.

The seed team took the minimum and the mean of the beams within +/- ``desiredAngle``
(10 deg) of the scan centre, and treated a minimum inside the Kinect's dead zone
(nothing closer than ~0.45 m returns a range) as a contact: ``nearest = 0``.

In this simulator an invalid beam is NaN, and NaN has three causes (see REFERENCE.md):

1. about 24 *fixed* beams that never receive a pixel -- each one isolated (a NaN run of
   length 1 between valid beams);
2. the dead zone: the surface is closer than ``range_min`` (0.45 m) or its depth is
   below the camera's 0.4 m -- a run of NaN whose finite neighbours are *near*
   (a surface running into the dead zone is continuous, so its edge reads ~0.45-0.6 m),
   or a scan that is NaN everywhere (a wall right in front of the camera);
3. far returns beyond the 5 m depth limit -- a run of NaN whose finite neighbours are
   all *far* (a continuous surface leaving the depth range reads ~5 m at the edge).

Decision (documented, tested): NaN runs of length 1 are ignored (cause 1). A longer run
is *near* unless every finite neighbour of it (looked up in the whole scan, not only in
the window) is at least ``far_border`` [m] away (1.5 m: well beyond the ~0.45-0.6 m edge
of a surface entering the dead zone); a run with no finite neighbour at all is near too.
If any near run overlaps the window the window is BLOCKED and ``nearest = 0`` (the seed's
"dead zone counts as a contact"). A far run is free space: it does not lower ``nearest``;
a window made only of far NaN reads ``nearest = inf``. A border of 4.5 m (a continuous
surface leaving the depth range) was tried first: in a 6 x 6 m arena the view from a
corner across the room is NaN beyond 5 m between obstacles 2-4 m away, every such run
read as near, and the walk stayed trapped in the corner for minutes. What 1.5 m can
miss is a thin object inside the dead zone in front of a background farther than 1.5 m;
the bumpers catch that.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tb_explore.msgs import LaserScan


@dataclass(frozen=True)
class LaserWindow:
    """Summary of the beams in the forward window.

    ``nearest`` [m] is the seed's ``minLaserDist`` (camera range, 0 when blocked, inf when
    nothing valid is in view); ``average`` [m] is its ``aveLaserDist`` (mean of the finite
    positive readings, NaN if none).
    """

    nearest: float  # [m] from the camera; 0.0 when blocked
    average: float  # [m] mean of finite readings in the window, NaN if none
    blocked: bool  # a near NaN run or a reading inside the dead zone is in the window
    nan_share: float  # share of the window's beams that are NaN, 0..1
    n_beams: int  # beams in the window


BLOCKED_UNKNOWN = LaserWindow(nearest=0.0, average=math.nan, blocked=True, nan_share=1.0, n_beams=0)


def window_indices(scan: LaserScan, half_width: float) -> tuple[int, int]:
    """Index range [start, end) of the beams within +/- half_width [rad] of angle 0.

    If the scan does not reach that far on both sides, the whole scan is used (as the
    seed did).
    """
    n = len(scan.ranges)
    if n == 0:
        return 0, 0
    if not (half_width < scan.angle_max and -half_width > scan.angle_min):
        return 0, n
    inc = scan.angle_increment
    start = math.ceil((-half_width - scan.angle_min) / inc - 1e-9)
    end = math.floor((half_width - scan.angle_min) / inc + 1e-9) + 1
    return max(0, start), min(n, end)


def _near_nan_mask(ranges: np.ndarray, far_border: float, min_run: int) -> np.ndarray:
    """True for beams in NaN runs (length >= min_run) classed as near (see module doc)."""
    nan = np.isnan(ranges)
    near = np.zeros(len(ranges), dtype=bool)
    if not nan.any():
        return near
    # Run boundaries of the NaN mask.
    padded = np.concatenate(([False], nan, [False]))
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    starts, ends = edges[0::2], edges[1::2]  # [start, end)
    finite = np.isfinite(ranges)
    for s, e in zip(starts, ends, strict=True):
        if e - s < min_run:
            continue
        borders = []
        if s > 0 and finite[s - 1]:
            borders.append(ranges[s - 1])
        if e < len(ranges) and finite[e]:
            borders.append(ranges[e])
        if not borders or min(borders) < far_border:
            near[s:e] = True
    return near


def summarize_window(
    scan: LaserScan | None,
    half_width: float,
    dead_zone: float = 0.46,
    far_border: float = 1.5,
    min_nan_run: int = 2,
) -> LaserWindow:
    """The nearest / average range in +/- half_width [rad] of the scan centre.

    ``dead_zone`` [m]: a finite minimum below it counts as a contact (seed: 0.46 m).
    ``far_border`` [m] and ``min_nan_run`` [beams] classify NaN runs (module doc).
    ``scan=None`` (no scan yet) gives ``BLOCKED_UNKNOWN``.
    """
    if scan is None or len(scan.ranges) == 0:
        return BLOCKED_UNKNOWN
    ranges = np.asarray(scan.ranges, dtype=np.float64)
    start, end = window_indices(scan, half_width)
    win = ranges[start:end]
    n = len(win)
    if n == 0:
        return BLOCKED_UNKNOWN
    nan = np.isnan(win)
    nan_share = float(nan.mean())
    valid = win[np.isfinite(win) & (win > 0.0)]
    average = float(valid.mean()) if len(valid) else math.nan
    non_nan = win[~nan]
    nearest = float(non_nan.min()) if len(non_nan) else math.inf
    near_nan = _near_nan_mask(ranges, far_border, min_nan_run)[start:end]
    blocked = bool(near_nan.any()) or nearest < dead_zone
    if blocked:
        nearest = 0.0
    return LaserWindow(nearest, average, blocked, nan_share, n)
