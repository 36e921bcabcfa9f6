"""Running a sweep's runs on a local process pool or a Ray cluster, with resume.

Each run writes its own folder ``DIR/runs/RUN_ID``; a finished run is one whose
``summary.json`` exists, and re-running the sweep skips it. A failing run leaves
``error.txt`` and a results row with ``status: error`` and does not stop the sweep.
"""

from __future__ import annotations

import csv
import json
import logging
import os
import sys
import traceback
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import asdict
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from tb_explore.cli import bar
from tb_explore.errors import TbExploreError
from tb_explore.run.job import JobSpec, run_job
from tb_explore.sweep.spec import Sweep, SweepRun

log = logging.getLogger(__name__)

# Fields that measure the machine, not the run: they differ between identical runs.
WALL_CLOCK_FIELDS = ("wall_time_s", "real_time_factor")


def execute_run(job: dict[str, Any], out_dir: str) -> dict[str, Any]:
    """Run one job (given as a plain dict, so it pickles anywhere); never raises.

    Returns ``{"status": "ok", "summary": {...}}`` or ``{"status": "error", "error": "..."}``.
    """
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    logging.getLogger().setLevel(logging.ERROR)
    out = Path(out_dir)
    try:
        summary = run_job(JobSpec(**job), out)
        return {"status": "ok", "summary": summary}
    except TbExploreError as exc:
        message = str(exc)
    except Exception as exc:  # a bug in one run must not stop the sweep
        message = f"{type(exc).__name__}: {exc}"
        out.mkdir(parents=True, exist_ok=True)
        (out / "traceback.txt").write_text(traceback.format_exc(), encoding="utf-8")
    out.mkdir(parents=True, exist_ok=True)
    (out / "error.txt").write_text(message + "\n", encoding="utf-8")
    return {"status": "error", "error": message}


def _job_dict(run: SweepRun) -> dict[str, Any]:
    return asdict(run.job)


def finished_summary(run_dir: Path) -> dict[str, Any] | None:
    """The summary of a run that already finished, else None."""
    path = run_dir / "summary.json"
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return None


def result_row(run: SweepRun, param_keys: Iterable[str], outcome: dict[str, Any]) -> dict[str, Any]:
    """One results.csv row: identity, swept parameters, then every summary field."""
    row: dict[str, Any] = {
        "run_id": run.run_id,
        "world": run.world_label,
        "seed": run.job.seed,
        "strategy": run.job.strategy,
    }
    for key in param_keys:
        row[key] = run.job.params.get(key)
    row["status"] = outcome["status"]
    row["error"] = outcome.get("error", "")
    for key, value in (outcome.get("summary") or {}).items():
        if key in ("world", "seed", "strategy"):
            continue
        row[key] = json.dumps(value) if isinstance(value, (list, dict)) else value
    return row


def write_results(path: Path, rows: list[dict[str, Any]]) -> None:
    """Write results.csv atomically (a reader never sees half a file)."""
    columns: list[str] = []
    for row in rows:
        for key in row:
            if key not in columns:
                columns.append(key)
    tmp = path.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: "" if row.get(k) is None else row.get(k) for k in columns})
    os.replace(tmp, path)


class RunCounter:
    """A progress bar counting finished runs (stderr, terminals only)."""

    def __init__(self, total: int, enabled: bool) -> None:
        self.total, self.done, self.failed = total, 0, 0
        self.enabled = enabled and sys.stderr.isatty()

    def update(self, ok: bool) -> None:
        """Count one finished run."""
        self.done += 1
        self.failed += 0 if ok else 1
        if self.enabled:
            sys.stderr.write(
                f"\rsweep {bar(self.done / max(1, self.total), 30)} {self.done}/{self.total} runs"
                f"  ({self.failed} failed) "
            )
            sys.stderr.flush()

    def close(self) -> None:
        """End the bar's line."""
        if self.enabled:
            sys.stderr.write("\n")


def _run_local(
    todo: list[SweepRun], runs_dir: Path, workers: int, on_done: Callable[[SweepRun, dict], None]
) -> None:
    if workers <= 1:
        for run in todo:
            on_done(run, execute_run(_job_dict(run), str(runs_dir / run.run_id)))
        return
    with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
        pending: dict[Future, SweepRun] = {
            pool.submit(execute_run, _job_dict(run), str(runs_dir / run.run_id)): run
            for run in todo
        }
        try:
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    on_done(pending.pop(fut), fut.result())
        except KeyboardInterrupt:
            for fut in pending:
                fut.cancel()
            pool.shutdown(wait=False, cancel_futures=True)
            raise


def _run_ray(
    todo: list[SweepRun],
    runs_dir: Path,
    address: str | None,
    workers: int,
    on_done: Callable[[SweepRun, dict], None],
) -> None:
    try:
        import ray
    except ImportError:
        raise TbExploreError("the Ray backend needs ray: pip install 'tb_explore[ray]'") from None
    if not ray.is_initialized():
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, log_to_driver=False, include_dashboard=False)
    remote = ray.remote(num_cpus=1)(execute_run)
    refs = {remote.remote(_job_dict(run), str(runs_dir / run.run_id)): run for run in todo}
    try:
        while refs:
            ready, _ = ray.wait(list(refs), num_returns=1)
            for ref in ready:
                on_done(refs.pop(ref), ray.get(ref))
    except KeyboardInterrupt:
        for ref in refs:
            ray.cancel(ref, force=True)
        raise


def run_sweep(
    sweep: Sweep,
    out_dir: Path,
    workers: int,
    backend: str = "local",
    address: str | None = None,
    progress: bool = True,
) -> list[dict[str, Any]]:
    """Run every run of ``sweep`` not yet finished; write results.csv as runs finish.

    Returns the result rows in the sweep's run order. Ctrl-C stops the sweep; the rows of
    finished runs are in results.csv either way.
    """
    runs_dir = out_dir / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    results_path = out_dir / "results.csv"
    outcomes: dict[str, dict[str, Any]] = {}
    todo: list[SweepRun] = []
    for run in sweep.runs:
        summary = finished_summary(runs_dir / run.run_id)
        if summary is not None:
            outcomes[run.run_id] = {"status": "ok", "summary": summary}
        else:
            todo.append(run)
    counter = RunCounter(len(sweep.runs), progress)
    counter.done = len(outcomes)

    def rows() -> list[dict[str, Any]]:
        return [
            result_row(r, sweep.param_keys, outcomes[r.run_id])
            for r in sweep.runs
            if r.run_id in outcomes
        ]

    def on_done(run: SweepRun, outcome: dict[str, Any]) -> None:
        outcomes[run.run_id] = outcome
        counter.update(outcome["status"] == "ok")
        if outcome["status"] != "ok":
            log.warning("run %s failed: %s", run.run_id, outcome.get("error"))
        write_results(results_path, rows())

    try:
        if backend == "ray":
            _run_ray(todo, runs_dir, address, workers, on_done)
        elif backend == "local":
            _run_local(todo, runs_dir, workers, on_done)
        else:
            raise TbExploreError(f"unknown backend '{backend}' (choose local or ray)")
    finally:
        counter.close()
        write_results(results_path, rows())
    return rows()
