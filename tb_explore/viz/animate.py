"""map.gif: the map growing and the robot moving, one frame every few simulated seconds."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from PIL import Image

from tb_explore.viz.plots import draw_map, draw_robot

if TYPE_CHECKING:
    from tb_explore.trial.loop import RunRecord


def render_frames(record: RunRecord, size_px: int = 360) -> list[Image.Image]:
    """One small palette image per recorded frame."""
    assert record.mapper is not None
    images: list[Image.Image] = []
    traj = np.array([(r[1], r[2]) for r in record.rows]) if record.rows else np.zeros((0, 2))
    dpi = 90
    for frame in record.frames:
        fig = Figure(figsize=(size_px / dpi, size_px / dpi), dpi=dpi)
        canvas = FigureCanvasAgg(fig)
        ax = fig.add_axes((0.02, 0.02, 0.96, 0.9))
        draw_map(ax, frame.grid, record.mapper.origin, record.mapper.resolution, record.truth)
        ax.set_axis_off()
        if frame.n_traj:
            ax.plot(traj[: frame.n_traj, 0], traj[: frame.n_traj, 1], color="tab:red", lw=0.7)
        draw_robot(ax, frame.pose.x, frame.pose.y, frame.pose.theta)
        ax.set_title(f"{record.world.name} | {record.strategy} | t = {frame.t:.0f} s", fontsize=7)
        canvas.draw()
        rgba = np.asarray(canvas.buffer_rgba())
        images.append(Image.fromarray(rgba[..., :3]).quantize(colors=32))
    return images


def save_map_gif(record: RunRecord, path: Path, frame_ms: int = 120) -> None:
    """Write the animation as a looping GIF."""
    images = render_frames(record)
    if not images:
        return
    images[0].save(
        path, save_all=True, append_images=images[1:], duration=frame_ms, loop=0, optimize=True
    )
