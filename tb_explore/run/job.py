"""One ordinary main-job run from its description: load, simulate, score, write outputs.

The CLI's main job and every sweep run go through ``run_job`` so they behave the same.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tb_explore.config import Config, load_config, with_overrides
from tb_explore.errors import TbExploreError
from tb_explore.msgs import Pose2D


@dataclass(frozen=True)
class JobSpec:
    """What defines a run (everything else is a default)."""

    world: str  # file or bundled name
    strategy: str = "frontier"
    seed: int = 0
    time_limit: float | None = None  # [s] None: the config's run.time_limit
    start: tuple[float, float, float] | None = None  # (x [m], y [m], yaw [rad])
    config_file: str | None = None
    params: dict[str, Any] = field(default_factory=dict)  # dotted config keys -> values


@dataclass(frozen=True)
class JobOptions:
    """How to run it (not part of the result)."""

    gui: bool = False
    animate: bool = False
    verbose: bool = False


def job_config(spec: JobSpec) -> Config:
    """The validated config of a job: file, then dotted overrides."""
    cfg = load_config(spec.config_file)
    return with_overrides(cfg, spec.params) if spec.params else cfg


def run_job(
    spec: JobSpec,
    out_dir: Path,
    options: JobOptions = JobOptions(),
    progress_factory: Callable[[str, float], Callable[[float, float, str], None]] | None = None,
) -> dict[str, Any]:
    """Run one trial, write its outputs into ``out_dir`` and return its summary."""
    from tb_explore.run.loop import run_contest
    from tb_explore.run.outputs import summary_dict, write_outputs
    from tb_explore.sim.simulation import Simulation
    from tb_explore.world.sdf import load_world

    cfg = job_config(spec)
    world = load_world(spec.world)
    try:  # refuse an unusable output folder before simulating, not after
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise TbExploreError(f"cannot write outputs to '{out_dir}': {exc.strerror}") from None
    time_limit = spec.time_limit if spec.time_limit is not None else cfg.run.time_limit
    start = Pose2D(*spec.start) if spec.start else (world.start or Pose2D())
    progress = (
        progress_factory(f"{world.name}/{spec.strategy}", time_limit) if progress_factory else None
    )
    with Simulation(world, cfg, start=start, gui=options.gui, verbose=options.verbose) as sim:
        record = run_contest(
            sim,
            world,
            cfg,
            spec.strategy,
            spec.seed,
            start,
            time_limit,
            animate=options.animate,
            progress=progress,
            realtime=options.gui,
        )
    if progress is not None and hasattr(progress, "close"):
        progress.close()
    write_outputs(record, cfg, out_dir, animate=options.animate)
    return summary_dict(record)
