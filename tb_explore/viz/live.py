"""The live 2-D view: the robot's map, the latest scan, the robot, its paths, the goal and plan.

``LiveView`` is a run observer. Each control tick it only keeps the latest data (a few
references and one path point); it redraws when a refresh is due on the WALL clock, a few
times a second, so the simulation keeps running as fast as it can. The wall clock paces
the drawing only: nothing the view does reaches the run (same seed, same run, with or
without the view).

Drawing cost is bounded: at most ``refresh_hz`` redraws a second, and the drawing after the
first frame (fonts, the window: set-up, counted apart in ``setup_time``) never takes more
than ``budget`` (0.08) of the wall time since that frame: on a slow or busy machine the view
refreshes less often instead of slowing the run. Redraws blit: the axes, ticks and legend are
drawn once into a cached background and only the moving parts over it.

Window or not: with an interactive matplotlib backend and a display, the view opens a
window (pyplot only creates and pumps that window; all drawing uses the Figure API).
Closing it stops the drawing, nothing else: the run goes on and writes all its outputs.
Without a display the view draws off-screen into an Agg canvas, only when asked
(``draw()``, ``save_png``) unless ``offscreen=True`` (benchmarks, tests).

The strategy's plan and goal are read as ``tb_explore.record.strategy_info`` describes
(``strategy.plan`` / ``strategy.goal``, or its navigator's ``path`` / ``goal``).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from tb_explore.core.geometry import pose2d_compose
from tb_explore.msgs import LaserScan, OccupancyGrid, Pose2D
from tb_explore.record.strategy_info import strategy_plan

log = logging.getLogger(__name__)

_NON_WINDOW_BACKENDS = ("agg", "pdf", "svg", "ps", "cairo", "pgf", "template")
_UNKNOWN_GREY = 205.0 / 255.0  # map_server's unknown shade
MIN_HALF_VIEW = 3.0  # [m] the view starts this far around the start pose
PUMP_HZ = 10.0  # [1/s] a window's events are processed this often between redraws


def window_available() -> bool:
    """True when matplotlib's backend can open a window (an interactive backend, a display)."""
    import matplotlib

    backend = matplotlib.get_backend().lower()
    return not (backend.startswith("module://") or any(backend == b for b in _NON_WINDOW_BACKENDS))


class _Track:
    """A growing (N, 2) buffer of path points [m], one kept every ``spacing`` [m] moved."""

    def __init__(self, spacing: float = 0.03) -> None:
        self._xy = np.empty((1024, 2))
        self.n = 0
        self.spacing = spacing

    def add(self, x: float, y: float) -> None:
        if self.n:
            lx, ly = self._xy[self.n - 1]
            if (x - lx) ** 2 + (y - ly) ** 2 < self.spacing**2:
                return
        if self.n == len(self._xy):
            self._xy = np.concatenate([self._xy, np.empty_like(self._xy)])
        self._xy[self.n] = (x, y)
        self.n += 1

    def clear(self) -> None:
        self.n = 0

    @property
    def xy(self) -> np.ndarray:
        return self._xy[: self.n]


@dataclass
class ViewState:
    """What the view shows; ``LiveView.update`` sets it, ``draw`` draws it."""

    stamp: float = 0.0  # [s] simulated
    pose: Pose2D | None = None  # the robot's map-frame pose
    true_pose: Pose2D | None = None  # ground truth
    scan: LaserScan | None = None  # the latest scan
    scan_pose: Pose2D | None = None  # the camera's map pose when the scan was taken
    grid: OccupancyGrid | None = None
    state: str = ""
    v: float = 0.0  # [m/s] command
    w: float = 0.0  # [rad/s] command
    plan: np.ndarray | None = None
    goal: tuple[float, float] | None = None
    bumps: list[tuple[float, float]] = field(default_factory=list)  # [m] world hit points


class LiveView:
    """The live 2-D view of a run (a run observer); see the module docstring."""

    def __init__(
        self,
        refresh_hz: float = 4.0,
        window: bool | None = None,
        offscreen: bool = False,
        budget: float = 0.08,
        size_in: float = 6.0,
        dpi: int = 100,
        title: str = "",
    ) -> None:
        if not refresh_hz > 0:
            raise ValueError(f"refresh_hz must be positive, got {refresh_hz}")
        self.refresh_hz = float(refresh_hz)
        self.budget = float(budget)
        self.want_window = window_available() if window is None else bool(window)
        if window is None and not self.want_window and not offscreen:
            import matplotlib

            log.warning(
                "live view: no window with matplotlib's '%s' backend (no display?); nothing "
                "is shown: record a bag (--record) and replay it with --gif",
                matplotlib.get_backend(),
            )
        self.offscreen = offscreen
        self.title = title
        self.closed = False  # the window was closed: no more drawing
        self.paused = False  # space toggles it (replay pauses on it)
        self.draw_time = 0.0  # [s] wall time spent drawing, after the first frame
        self.setup_time = 0.0  # [s] wall time of the first frame (fonts, window)
        self.draws = 0
        self.view_state = ViewState()
        self.camera = Pose2D()
        self.radius = 0.178  # [m] footprint
        self.path = _Track()  # the robot's map-frame path
        self.true_path = _Track()
        self._next_draw = 0.0  # [s] wall clock
        self._first_draw: float | None = None  # [s] wall clock
        self._next_pump = 0.0  # [s] wall clock
        self._grid_drawn: OccupancyGrid | None = None
        self._bounds: list[float] | None = None  # [xmin, xmax, ymin, ymax] shown
        self._window_open = False
        self._size = (size_in, dpi)
        self._build_figure()

    # ------------------------------------------------------------------ figure
    def _build_figure(self) -> None:
        size_in, dpi = self._size
        fig = None
        if self.want_window:
            try:
                import matplotlib.pyplot as plt  # the window's manager and event loop only

                fig = plt.figure(figsize=(size_in, size_in), dpi=dpi)
                fig.canvas.mpl_connect("close_event", self._on_close)
                fig.canvas.mpl_connect("key_press_event", self._on_key)
                fig.show()
                self._window_open = True
            except Exception as exc:  # no usable display: draw off-screen instead
                log.warning("live view: cannot open a window (%s); drawing off-screen", exc)
                fig = None
        if fig is None:
            fig = Figure(figsize=(size_in, size_in), dpi=dpi)
            FigureCanvasAgg(fig)
        self.figure = fig
        ax = fig.add_axes((0.1, 0.19, 0.86, 0.74))
        self.ax = ax
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]", labelpad=1)
        ax.set_ylabel("y [m]", labelpad=1)
        ax.set_facecolor((_UNKNOWN_GREY,) * 3)
        self._image = ax.imshow(
            np.full((2, 2), _UNKNOWN_GREY, np.float32),
            cmap="gray",
            vmin=0.0,
            vmax=1.0,
            origin="lower",
            extent=(0, 1, 0, 1),
            interpolation="nearest",
        )
        (self._true_line,) = ax.plot(
            [], [], color="tab:green", lw=0.8, alpha=0.8, label="true path"
        )
        (self._path_line,) = ax.plot([], [], color="tab:blue", lw=1.0, label="estimated path")
        (self._plan_line,) = ax.plot([], [], color="tab:orange", lw=1.4, label="plan")
        (self._goal_dot,) = ax.plot([], [], "*", color="tab:orange", ms=12, label="goal")
        (self._scan_dots,) = ax.plot([], [], ".", color="tab:red", ms=2.0, label="scan")
        (self._bump_marks,) = ax.plot([], [], "x", color="magenta", ms=6, label="bumper hit")
        self._robot = Circle((0, 0), self.radius, fill=False, color="tab:blue", lw=1.5)
        ax.add_patch(self._robot)
        (self._heading,) = ax.plot([], [], color="tab:blue", lw=1.5)
        fig.legend(loc="lower center", ncol=3, fontsize=7, frameon=False, handlelength=1.5)
        self._status = fig.text(0.5, 0.965, "", ha="center", va="center", fontsize=9)
        # blitting: the axes, ticks and legend are drawn once into a background, then only
        # these are drawn over it at each refresh (a full redraw when the limits change)
        self._animated = [
            self._image,
            self._true_line,
            self._path_line,
            self._plan_line,
            self._goal_dot,
            self._scan_dots,
            self._bump_marks,
            self._robot,
            self._heading,
        ]
        for artist in [*self._animated, self._status]:
            artist.set_animated(True)
        self._background: Any = None
        self._limits: tuple[float, float, float, float] | None = None
        # any full redraw (a resize, the toolbar's zoom) makes the cached background stale
        fig.canvas.mpl_connect("draw_event", self._on_full_draw)

    def _on_full_draw(self, _event: Any) -> None:
        self._background = None

    def _on_close(self, _event: Any) -> None:
        self.closed = True
        self._window_open = False

    def _on_key(self, event: Any) -> None:
        if event.key == " ":
            self.paused = not self.paused

    @property
    def has_window(self) -> bool:
        """True while the view's window is open."""
        return self._window_open and not self.closed

    # ------------------------------------------------------------------ observer
    def on_start(self, run: Any) -> None:
        """Set the world's name, the camera mount, the footprint and the map's frame."""
        self.camera = run.camera_offset
        cfg = getattr(run, "config", None)
        if cfg is not None:
            self.radius = float(cfg.limits.robot_radius)
            self._robot.set_radius(self.radius)
        self.title = self.title or str(run.world)
        self.path.clear()
        self.true_path.clear()
        self.view_state = ViewState(pose=run.start, true_pose=run.start)
        self._next_draw = 0.0
        s = MIN_HALF_VIEW  # the contest arena is 6 x 6 m: start with room for it
        self._grow_bounds(run.start.x - s, run.start.x + s, run.start.y - s, run.start.y + s)

    def on_tick(self, tick: Any) -> None:
        """Keep this tick's data; redraw if a refresh is due on the wall clock."""
        if self.closed:
            return
        st = self.view_state
        st.stamp = tick.stamp
        st.pose = tick.pose
        st.true_pose = tick.true_pose
        st.grid = tick.grid
        st.state = tick.state
        st.v, st.w = tick.cmd.v, tick.cmd.w
        if tick.scan is not None:
            st.scan = tick.scan
            st.scan_pose = pose2d_compose(tick.pose, self.camera)
        for event in tick.bumper_events:
            if int(event.state) == 1 and event.contact is not None:
                st.bumps.append(_to_world(tick.pose, *event.contact))
        self.path.add(tick.pose.x, tick.pose.y)
        self.true_path.add(tick.true_pose.x, tick.true_pose.y)
        if self.has_window or self.offscreen:
            now = time.perf_counter()
            if now >= self._next_draw:
                st.plan, st.goal = strategy_plan(tick.strategy)
                self._safe_draw()
            elif self._window_open and now >= self._next_pump:
                self._next_pump = now + 1.0 / PUMP_HZ  # the window answers between redraws
                self.pump()

    def on_end(self, record: Any) -> None:
        """Draw the final state (the run's last map) once more."""
        mapper = getattr(record, "mapper", None)
        if mapper is not None:
            self.view_state.grid = mapper.to_msg(float(getattr(record, "sim_time", 0.0)))
        if self.has_window or self.offscreen:
            self._safe_draw()

    def _safe_draw(self) -> None:
        """Draw; a drawing failure (a window backend's) stops the view, never the run."""
        try:
            self.draw()
        except Exception as exc:
            log.error("live view stopped: %s: %s", type(exc).__name__, exc)
            self.closed = True

    # ------------------------------------------------------------------ drawing
    def update(self, **fields: Any) -> None:
        """Set fields of the view's state (``ViewState`` names), e.g. from a replay."""
        for name, value in fields.items():
            if not hasattr(self.view_state, name):
                raise AttributeError(f"ViewState has no field '{name}'")
            setattr(self.view_state, name, value)

    def draw(self) -> None:
        """Redraw now (and pump the window's events); schedules the next refresh."""
        if self.closed:
            return
        t0 = time.perf_counter()
        self._render()
        if self._window_open:
            self.figure.canvas.blit(self.figure.bbox)
            self.figure.canvas.flush_events()
        spent = time.perf_counter() - t0
        now = time.perf_counter()
        if self._first_draw is None:
            # the first frame loads fonts and maps the window: a one-off setup cost, kept
            # apart so it does not hold back the refreshes after it
            self._first_draw = now
            self.setup_time = spent
        else:
            self.draw_time += spent
        self.draws += 1
        # at most refresh_hz, and drawing never more than ``budget`` of the wall time since
        # the first frame (a slow redraw is paid back by waiting longer afterwards)
        self._next_draw = max(
            now + 1.0 / self.refresh_hz, self._first_draw + self.draw_time / self.budget
        )

    def _render(self) -> None:
        """Bring the canvas up to date: background (when stale), then the moving parts."""
        self._update_artists()
        canvas = self.figure.canvas
        if self._background is None:
            canvas.draw()  # everything but the animated artists
            self._background = canvas.copy_from_bbox(self.figure.bbox)
        else:
            canvas.restore_region(self._background)
        for artist in self._animated:
            self.ax.draw_artist(artist)
        self.figure.draw_artist(self._status)

    def pump(self, seconds: float = 0.0) -> None:
        """Process the window's events (key presses, closing) for about ``seconds`` [s]."""
        if not self.has_window:
            return
        canvas = self.figure.canvas
        if seconds > 0:
            canvas.start_event_loop(seconds)
        else:
            canvas.flush_events()

    def wait_closed(self) -> None:
        """Keep the window open, answering events, until the user closes it."""
        while self.has_window:
            self.pump(0.1)

    def rgb(self) -> np.ndarray:
        """The current frame as an (H, W, 3) uint8 array (drawn now)."""
        self._render()
        return np.asarray(self.figure.canvas.buffer_rgba())[..., :3].copy()

    def save_png(self, path: str | Path) -> None:
        """Draw the current state and write it as a PNG."""
        from PIL import Image

        Image.fromarray(self.rgb()).save(path)

    def close(self) -> None:
        """Close the window, if any (the figure stays usable off-screen)."""
        if self._window_open:
            import matplotlib.pyplot as plt

            plt.close(self.figure)
        self._window_open = False

    def _update_artists(self) -> None:
        st = self.view_state
        grid = st.grid
        if grid is not None and grid is not self._grid_drawn:
            self._set_map(grid)
        self._path_line.set_data(self.path.xy[:, 0], self.path.xy[:, 1])
        self._true_line.set_data(self.true_path.xy[:, 0], self.true_path.xy[:, 1])
        if st.plan is not None:
            self._plan_line.set_data(st.plan[:, 0], st.plan[:, 1])
        else:
            self._plan_line.set_data([], [])
        self._goal_dot.set_data(*(([st.goal[0]], [st.goal[1]]) if st.goal else ([], [])))
        if st.scan is not None and st.scan_pose is not None:
            xy = scan_points(st.scan, st.scan_pose)
            self._scan_dots.set_data(xy[:, 0], xy[:, 1])
        if st.bumps:
            b = np.asarray(st.bumps)
            self._bump_marks.set_data(b[:, 0], b[:, 1])
        else:
            self._bump_marks.set_data([], [])
        if st.pose is not None:
            p = st.pose
            self._robot.center = (p.x, p.y)
            r = self.radius
            self._heading.set_data(
                [p.x, p.x + r * math.cos(p.theta)], [p.y, p.y + r * math.sin(p.theta)]
            )
        self._fit_view()
        label = f"{self.title} | t = {st.stamp:.1f} s | {st.state}"
        label += f" | v {st.v:+.2f} m/s  w {st.w:+.2f} rad/s"
        if self.paused:
            label += " | paused"
        self._status.set_text(label)

    def _set_map(self, grid: OccupancyGrid) -> None:
        data = grid.data
        img = 1.0 - data.astype(np.float32) / 100.0
        img[data < 0] = _UNKNOWN_GREY
        info = grid.info
        h, w = data.shape
        x0, y0 = info.origin.x, info.origin.y
        res = info.resolution
        self._image.set_data(img)
        self._image.set_extent((x0, x0 + w * res, y0, y0 + h * res))
        self._grid_drawn = grid
        known = data >= 0
        rows = np.flatnonzero(known.any(axis=1))
        cols = np.flatnonzero(known.any(axis=0))
        if len(rows):
            self._grow_bounds(
                x0 + cols[0] * res,
                x0 + (cols[-1] + 1) * res,
                y0 + rows[0] * res,
                y0 + (rows[-1] + 1) * res,
            )

    def _grow_bounds(self, xmin: float, xmax: float, ymin: float, ymax: float) -> None:
        """Widen the shown region (never shrink it, so the view does not jump)."""
        if self._bounds is None:
            self._bounds = [xmin, xmax, ymin, ymax]
        else:
            b = self._bounds
            self._bounds = [min(b[0], xmin), max(b[1], xmax), min(b[2], ymin), max(b[3], ymax)]

    def _fit_view(self) -> None:
        """Square limits around what is known, in whole metres (they change rarely)."""
        st = self.view_state
        if st.pose is not None:
            m = 3.0 * self.radius
            self._grow_bounds(st.pose.x - m, st.pose.x + m, st.pose.y - m, st.pose.y + m)
        if self._bounds is None:
            return
        xmin, xmax, ymin, ymax = self._bounds
        cx, cy = (xmin + xmax) / 2, (ymin + ymax) / 2
        half = math.ceil(max(xmax - xmin, ymax - ymin) / 2 + 0.3)  # [m]
        limits = (
            math.floor(cx - half),
            math.floor(cx - half) + 2 * half,
            math.floor(cy - half),
            math.floor(cy - half) + 2 * half,
        )
        if (
            self._limits is not None
            and all(a <= b for a, b in zip(self._limits[::2], limits[::2], strict=True))
            and all(a >= b for a, b in zip(self._limits[1::2], limits[1::2], strict=True))
        ):
            return  # the limits shown already hold it all
        self._limits = limits
        self.ax.set_xlim(limits[0], limits[1])
        self.ax.set_ylim(limits[2], limits[3])
        self._background = None


def _to_world(pose: Pose2D, x: float, y: float) -> tuple[float, float]:
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    return (pose.x + c * x - s * y, pose.y + s * x + c * y)


def scan_points(scan: LaserScan, sensor: Pose2D) -> np.ndarray:
    """(N, 2) world points [m] of a scan's finite returns from the sensor's map pose."""
    ranges = np.asarray(scan.ranges, dtype=np.float64)
    angles = sensor.theta + scan.angle_min + scan.angle_increment * np.arange(len(ranges))
    ok = np.isfinite(ranges)
    r, a = ranges[ok], angles[ok]
    return np.column_stack([sensor.x + r * np.cos(a), sensor.y + r * np.sin(a)])
