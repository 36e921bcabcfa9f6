"""Compiling numba's kernels in the sweep process before workers start.

numba compiles a kernel on its first call and writes it to its on-disk cache; several
processes that compile the same kernel at once write the same cache files at once, a race
numba does not guard against. A sweep therefore runs a short trial on its first run's world
and configuration in its own process before it starts workers: the kernels the runs call
(mapper, planner, culler) are compiled once and the workers find them in the cache. The
trial drives the built-in frontier strategy, never the sweep's own: a user's strategy runs
only in a worker, where a crash in it (native code, ``os.kill``) fails its run alone.
"""

from __future__ import annotations

import logging
import shutil
import tempfile
from collections.abc import Sequence
from pathlib import Path

from tb_explore.sweep.spec import SweepRun

WARM_UP_TIME = 3.0  # [s] simulated: long enough for the mapper, planner and culler to run
WARM_UP_STRATEGY = "frontier"  # built in, and it calls every kind of kernel
MAX_TRIES = 3  # runs tried when the first ones cannot even start (a missing world)

log = logging.getLogger(__name__)


def kernels_cached() -> bool:
    """Whether numba's cache holds every compiled kernel of the core for its current
    source (then nothing needs warming)."""
    from tb_explore.core import cached_kernel_counts, core_kernel_modules

    counts = cached_kernel_counts(core_kernel_modules())
    return counts is not None and counts[0] == counts[1]


def warm_up_kernels(runs: Sequence[SweepRun]) -> str | None:
    """Run a short trial (``WARM_UP_TIME``) of the built-in frontier strategy on the world,
    configuration, seed and start of the first of ``runs`` that starts, in this process, so
    numba compiles and caches the kernels; return that run's id (None when none started).
    Nothing is written but numba's cache; an error only means the workers compile for
    themselves."""
    from tb_explore.sweep.runner import materialise
    from tb_explore.trial.job import job_config, simulate

    for run in runs[:MAX_TRIES]:
        scratch = Path(tempfile.mkdtemp(prefix="tb_explore_warmup_"))
        try:
            spec, _ = materialise(run.task(), scratch)
            limit = WARM_UP_TIME
            if spec.time_limit is not None:
                limit = min(limit, spec.time_limit)
            simulate(
                spec.world,
                job_config(spec),
                WARM_UP_STRATEGY,
                seed=spec.seed,
                time_limit=limit,
                start=spec.start,
            )
            return run.run_id
        except Exception as exc:  # the run itself will report what is wrong
            log.debug("kernel warm-up with %s failed: %s", run.run_id, exc)
        finally:
            shutil.rmtree(scratch, ignore_errors=True)
    return None
