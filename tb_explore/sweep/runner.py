"""Running a sweep's runs on a local process pool or a Ray cluster, with honest resume.

Each run writes its outputs into a hidden staging folder ``DIR/runs/.RUN_ID.tmp-*`` that is
renamed to ``DIR/runs/RUN_ID`` only when the run has ended and every file is written, with
``spec.json`` (the hash of what defines the run) beside its outputs. A run counts as
finished, and is skipped on the next invocation, only when its folder holds a complete
``summary.json`` that ended by the run's own stop reason (``time_limit``, ``explored``,
``explored_unreachable_left``) and a ``spec.json`` whose hash matches the run as the sweep
file now defines it: a changed world file, strategy file, time limit, config or parameter
runs again. Interrupted runs leave nothing; a failing run leaves ``error.txt`` and a results
row with ``status: error`` and does not stop the sweep.

One process owns a sweep folder at a time (``sweep.lock``, held with ``flock`` and naming
the owner's pid and host; the lock of a process that died is taken over with a warning), and
a folder holds one sweep (``sweep.json`` names its sweep file). Ctrl-C stops every run at
once, queued ones included, on both backends. Before workers start, numba's kernels are
compiled in the sweep's own process (``tb_explore.sweep.warmup``) when several workers of
this machine would otherwise compile them at once.
"""

from __future__ import annotations

import contextlib
import csv
import json
import logging
import os
import shutil
import signal
import socket
import sys
import tempfile
import time
import traceback
import uuid
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from tb_explore.errors import ConfigError, TbExploreError
from tb_explore.progress import SweepProgress
from tb_explore.sweep.spec import Sweep, SweepRun
from tb_explore.sweep.warmup import kernels_cached, warm_up_kernels
from tb_explore.trial.job import JobOptions, JobSpec, run_job
from tb_explore.trial.outputs import SUMMARY, OutputError

BAG_FILE = "run.mcap"  # a run's ROS 2 bag, with the sweep file's record: true

log = logging.getLogger(__name__)

# Fields that measure the machine, not the run: they differ between identical runs.
WALL_CLOCK_FIELDS = ("wall_time_s", "real_time_factor")
# A run ended by one of these finished; any other stop reason is not a result to keep.
FINISHED_STOP_REASONS = ("time_limit", "explored", "explored_unreachable_left")
SPEC_FILE = "spec.json"  # beside a run's outputs: its spec hash (written after them)
LOCK_FILE = "sweep.lock"
SWEEP_FILE = "sweep.json"
_STAGING = ".tmp-"  # staging folders: runs/.RUN_ID.tmp-XXXX
_OLD = ".old-"  # a replaced run folder on its way out: runs/.RUN_ID.old-XXXX
MAX_CRASHES = 2  # a run whose worker process dies this often is recorded as failed
DEATH_WAIT = 5.0  # [s, wall] how long a broken pool is given to report how its worker died
RAY_PROBE_TIMEOUT = 10.0  # [s] wait for a TCP connection to a Ray address before ray.init


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _umask()  # temporary files get the modes ordinary files and folders would have


# --------------------------------------------------------------------------- worker side


def _outcome_of(summary: dict[str, Any]) -> dict[str, Any]:
    """ok / error / interrupted from a run's summary."""
    reason = summary.get("stop_reason")
    if reason in FINISHED_STOP_REASONS:
        return {"status": "ok", "summary": summary}
    if reason in ("strategy_error", "strategy_timeout"):
        return {
            "status": "error",
            "error": f"{reason.replace('_', ' ')}: {summary.get('strategy_error')}",
            "summary": summary,
        }
    return {"status": "interrupted"}


def materialise(task: dict[str, Any], scratch: Path) -> tuple[JobSpec, str | None]:
    """The JobSpec to run: the strategy class built from the source the task carries (with
    ``isolate``, its isolated stand-in: the file's code then runs only in the strategy's own
    process), the world file rewritten from its text into ``scratch`` when this machine
    lacks it (or has another version). Returns the spec and the original world path when
    rewritten."""
    from tb_explore.trial.isolation import isolated_from_source
    from tb_explore.trial.registry import load_class_from_source

    job = dict(task["job"])
    if job.get("start") is not None:
        job["start"] = tuple(job["start"])
    source = task.get("strategy_source")
    if source:
        load = isolated_from_source if task.get("isolate") else load_class_from_source
        job["strategy"] = load(source["text"], source["path"], source["class_name"])
    text = task.get("world_text")
    world = Path(job["world"])
    original = None
    if text is not None and world.is_absolute():
        try:
            same = world.read_text(encoding="utf-8") == text
        except (OSError, UnicodeDecodeError):
            same = False
        if not same:
            local = scratch / world.name
            local.write_text(text, encoding="utf-8")
            job["world"], original = str(local), str(world)
    return JobSpec(**job), original


def _write_json(path: Path, data: dict[str, Any]) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}-{uuid.uuid4().hex[:8]}")
    tmp.write_text(json.dumps(data, indent=2, default=repr) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def execute_run(task: dict[str, Any], out_dir: str) -> dict[str, Any]:
    """Run one task (a ``SweepRun.task()`` dict) into ``out_dir``; never raises.

    Returns ``{"status": "ok", "summary": {...}}``, ``{"status": "error", "error": "..."}``
    or ``{"status": "interrupted"}`` (Ctrl-C: nothing worth keeping). ``spec.json`` is the
    last file written.
    """
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    root = logging.getLogger()
    level = root.level
    root.setLevel(logging.ERROR)
    out = Path(out_dir)
    scratch = Path(tempfile.mkdtemp(prefix="tb_explore_task_"))
    try:
        try:
            spec, original_world = materialise(task, scratch)
            options = JobOptions(
                record=str(out / BAG_FILE) if task.get("record") else None,
                isolate=bool(task.get("isolate")),
            )
            summary = run_job(spec, out, options)
            if original_world is not None:
                summary["world_file"] = original_world
                _write_json(out / SUMMARY, summary)
            outcome = _outcome_of(summary)
        except KeyboardInterrupt:
            return {"status": "interrupted"}
        except OutputError as exc:  # the disk failed: every later run would fail too
            return {"status": "error", "error": str(exc), "fatal": True}
        except TbExploreError as exc:
            outcome = {"status": "error", "error": str(exc)}
        except Exception as exc:  # a bug in one run must not stop the sweep
            outcome = {"status": "error", "error": f"{type(exc).__name__}: {exc}"}
            with contextlib.suppress(OSError):
                out.mkdir(parents=True, exist_ok=True)
                (out / "traceback.txt").write_text(traceback.format_exc(), encoding="utf-8")
        if outcome["status"] == "interrupted":
            return outcome
        with contextlib.suppress(OSError):
            out.mkdir(parents=True, exist_ok=True)
            if outcome["status"] == "error":
                (out / "error.txt").write_text(outcome["error"] + "\n", encoding="utf-8")
            record = {
                "run_id": task["run_id"],
                "spec_hash": task["spec_hash"],
                "status": outcome["status"],
                "job": task["job"],
            }
            _write_json(out / SPEC_FILE, record)
        return outcome
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
        root.setLevel(level)


def write_failure(folder: Path, run: SweepRun, error: str) -> None:
    """Give a failed run's folder its ``error.txt`` and ``spec.json`` when the run could not
    write them itself (its worker process died: a segfault, the OOM killer, a lost Ray
    node). A disk error is an OutputError."""
    task = run.task()
    try:
        if not (folder / "error.txt").is_file():
            (folder / "error.txt").write_text(error + "\n", encoding="utf-8")
        if not (folder / SPEC_FILE).is_file():
            record = {
                "run_id": run.run_id,
                "spec_hash": run.spec_hash,
                "status": "error",
                "job": task["job"],
            }
            _write_json(folder / SPEC_FILE, record)
    except OSError as exc:
        raise OutputError(f"cannot write to '{folder}': {exc.strerror}") from None


def _death(pool: ProcessPoolExecutor, wait_s: float = DEATH_WAIT) -> str:
    """How a broken pool's workers died: ' (SIGSEGV)', ' (exit code 3)', or ''. A worker
    killed by a signal may not be reaped yet when the pool reports the break (the kernel
    is still writing its core dump): wait up to ``wait_s`` [s, wall] for one exit code."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    causes: list[str] = []
    deadline = time.monotonic() + wait_s
    while True:
        for proc in processes:
            code = getattr(proc, "exitcode", None)
            if code is None or code == 0:
                continue
            try:
                causes.append(signal.Signals(-code).name if code < 0 else f"exit code {code}")
            except ValueError:
                causes.append(f"signal {-code}")
        if causes or not processes or time.monotonic() >= deadline:
            break
        time.sleep(0.05)
    return f" ({', '.join(sorted(set(causes)))})" if causes else ""


def execute_remote(task: dict[str, Any]) -> dict[str, Any]:
    """A Ray task: run into a folder of the worker's machine and return the outcome with
    every output file's bytes (``files``), so the driver's disk receives them."""
    text = task.get("world_text")
    if text is not None and not isinstance(text, str):  # a Ray object ref, put once per world
        import ray

        task = {**task, "world_text": ray.get(text)}
    with tempfile.TemporaryDirectory(prefix="tb_explore_run_") as tmp:
        outcome = execute_run(task, tmp)
        if outcome["status"] != "interrupted":
            outcome["files"] = {
                p.name: p.read_bytes() for p in sorted(Path(tmp).iterdir()) if p.is_file()
            }
    return outcome


def _worker_init() -> None:
    """Pool workers leave Ctrl-C to the sweep process, which stops them itself, and (on
    Linux) die with it if it is killed, rather than finish a run nobody will keep."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            import ctypes

            pr_set_pdeathsig = 1
            ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, signal.SIGKILL)


# --------------------------------------------------------------------------- the folder


def _owner() -> dict[str, Any]:
    return {"pid": os.getpid(), "host": socket.gethostname()}


def _describe(text: str) -> str:
    try:
        data = json.loads(text)
        return f"pid {data['pid']} on host {data['host']}"
    except (ValueError, KeyError, TypeError):
        return "an unknown process"


_HELD: dict[str, int] = {}  # lock paths this process holds -> how many times entered


class SweepLock:
    """Exclusive ownership of a sweep folder for one process (re-entrant within it).

    ``sweep.lock`` is held with ``flock`` (released by the kernel when the owner dies) and
    names the owner's pid and host. A lock file left by a process that no longer holds it is
    taken over with a warning; one held by a live process is a one-line error.
    """

    def __init__(self, out_dir: Path) -> None:
        self.out_dir = out_dir
        self.path = out_dir / LOCK_FILE
        self._fd: int | None = None
        self._key = ""

    def __enter__(self) -> SweepLock:
        try:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            self._key = str(self.path.resolve())
        except OSError as exc:
            raise TbExploreError(
                f"cannot use '{self.out_dir}' as the sweep folder: {exc.strerror}"
            ) from None
        if self._key in _HELD:
            _HELD[self._key] += 1
            return self
        try:
            import fcntl
        except ImportError:  # no flock (Windows): a file created exclusively
            return self._enter_exclusive()
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as exc:
                raise TbExploreError(
                    f"cannot lock the sweep folder '{self.out_dir}': {exc.strerror}"
                ) from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                text = os.pread(fd, 4096, 0).decode("utf-8", "replace")
                os.close(fd)
                raise TbExploreError(
                    f"the sweep folder '{self.out_dir}' is in use by another sweep "
                    f"({_describe(text)}); wait for it to end or choose another --out"
                ) from None
            except OSError as exc:  # a file system without locks
                os.close(fd)
                raise TbExploreError(
                    f"cannot lock the sweep folder '{self.out_dir}': {exc.strerror}"
                ) from None
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)  # the owner removed the file as we opened it: try again
        previous = os.pread(fd, 4096, 0).decode("utf-8", "replace").strip()
        if previous:
            log.warning(
                "took over the lock of '%s' from a sweep that is no longer running (%s)",
                self.out_dir,
                _describe(previous),
            )
        os.ftruncate(fd, 0)
        os.pwrite(fd, (json.dumps(_owner()) + "\n").encode(), 0)
        self._fd = fd
        _HELD[self._key] = 1
        return self

    def _enter_exclusive(self) -> SweepLock:
        """The lock where flock is missing: the file's existence is the lock, so a lock left
        by a process that died must be removed by hand (the message says so)."""
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            text = self.path.read_text(encoding="utf-8", errors="replace")
            raise TbExploreError(
                f"the sweep folder '{self.out_dir}' is locked by {_describe(text)}; if that "
                f"sweep no longer runs, delete '{self.path}'"
            ) from None
        except OSError as exc:
            raise TbExploreError(
                f"cannot lock the sweep folder '{self.out_dir}': {exc.strerror}"
            ) from None
        os.write(fd, (json.dumps(_owner()) + "\n").encode())
        self._fd = fd
        _HELD[self._key] = 1
        return self

    def __exit__(self, *exc: object) -> None:
        if self._key not in _HELD:
            return
        _HELD[self._key] -= 1
        if _HELD[self._key] > 0:
            return
        del _HELD[self._key]
        if self._fd is not None:
            with contextlib.suppress(OSError):
                os.unlink(self.path)
            os.close(self._fd)
            self._fd = None


def claim_folder(out_dir: Path, sweep: Sweep) -> None:
    """Record that ``out_dir`` holds ``sweep`` (``sweep.json``), or refuse a folder that
    holds another sweep's results."""
    path = out_dir / SWEEP_FILE
    mine = str(Path(sweep.source).resolve())
    if path.is_file():
        try:
            other = json.loads(path.read_text(encoding="utf-8")).get("sweep_file")
        except (OSError, ValueError, AttributeError):
            other = None
        if other and other != mine:
            raise ConfigError(
                f"'{out_dir}' holds the results of another sweep ({other}); "
                "choose another --out or remove that folder"
            )
        if other == mine:
            return
    try:
        _write_json(path, {"sweep_file": mine})
    except OSError as exc:
        raise OutputError(f"cannot write to the sweep folder '{out_dir}': {exc.strerror}") from None


def _clean_staging(runs_dir: Path) -> None:
    """Remove staging and replaced folders left by an owner that died (we hold the lock)."""
    for entry in runs_dir.iterdir():
        if entry.name.startswith(".") and (_STAGING in entry.name or _OLD in entry.name):
            shutil.rmtree(entry, ignore_errors=True)


def _new_staging(runs_dir: Path, run_id: str) -> Path:
    try:
        staging = Path(tempfile.mkdtemp(prefix=f".{run_id}{_STAGING}", dir=runs_dir))
        os.chmod(staging, 0o777 & ~_UMASK)
        return staging
    except OSError as exc:
        raise OutputError(f"cannot write to '{runs_dir}': {exc.strerror}") from None


def _commit(runs_dir: Path, run_id: str, staging: Path) -> None:
    """Move a run's staging folder into place as ``runs/RUN_ID`` (replacing an old one)."""
    final = runs_dir / run_id
    try:
        if final.exists():
            old = runs_dir / f".{run_id}{_OLD}{uuid.uuid4().hex[:8]}"
            os.rename(final, old)
            os.rename(staging, final)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(staging, final)
    except OSError as exc:
        raise OutputError(f"cannot write to '{runs_dir}': {exc.strerror}") from None


def finished_outcome(run_dir: Path, spec_hash: str) -> dict[str, Any] | None:
    """The outcome of a run that already finished with this spec, else None."""
    try:
        spec = json.loads((run_dir / SPEC_FILE).read_text(encoding="utf-8"))
        summary = json.loads((run_dir / SUMMARY).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(spec, dict) or not isinstance(summary, dict):
        return None
    if spec.get("spec_hash") != spec_hash or summary.get("stop_reason") not in (
        FINISHED_STOP_REASONS
    ):
        return None
    return {"status": "ok", "summary": summary}


def finished_summary(run_dir: Path, spec_hash: str) -> dict[str, Any] | None:
    """The summary of a run that already finished with this spec, else None."""
    outcome = finished_outcome(run_dir, spec_hash)
    return outcome["summary"] if outcome else None


# --------------------------------------------------------------------------- results


def result_row(run: SweepRun, columns: Iterable[str], outcome: dict[str, Any]) -> dict[str, Any]:
    """One results.csv row: identity, swept parameters, then every summary field."""
    row: dict[str, Any] = {
        "run_id": run.run_id,
        "world": run.world_label,
        "seed": run.job.seed,
        "strategy": run.job.strategy,
    }
    for key in columns:
        if key.startswith("strategy_params."):
            row[key] = run.job.strategy_params.get(key.removeprefix("strategy_params."))
        else:
            row[key] = run.job.params.get(key)
    row["status"] = outcome["status"]
    row["error"] = outcome.get("error", "")
    for key, value in (outcome.get("summary") or {}).items():
        if key in ("world", "seed", "strategy"):
            continue
        row[key] = json.dumps(value) if isinstance(value, (list, dict)) else value
    return row


def write_results(path: Path, rows: list[dict[str, Any]]) -> None:
    """Write results.csv atomically through a temporary file of its own (a reader never
    sees half a file); a disk error is an OutputError."""
    columns: list[str] = []
    for row in rows:
        for key in row:
            if key not in columns:
                columns.append(key)
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        os.chmod(tmp, 0o666 & ~_UMASK)
        with os.fdopen(fd, "w", newline="", encoding="utf-8") as fh:
            writer = csv.DictWriter(fh, fieldnames=columns)
            writer.writeheader()
            for row in rows:
                writer.writerow({k: "" if row.get(k) is None else row.get(k) for k in columns})
        os.replace(tmp, path)
    except OSError as exc:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        raise OutputError(f"cannot write '{path}': {exc.strerror}") from None


# --------------------------------------------------------------------------- backends

OnDone = Callable[[SweepRun, dict[str, Any], Path], None]


def _stop_pool(pool: ProcessPoolExecutor) -> None:
    """Stop a pool at once: queued tasks dropped, running workers terminated."""
    processes = list(getattr(pool, "_processes", {}).values())
    for proc in processes:
        with contextlib.suppress(Exception):
            proc.terminate()
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in processes:
        with contextlib.suppress(Exception):
            proc.join(timeout=5)
            if proc.is_alive():
                proc.kill()


def _run_pool(todo: list[SweepRun], runs_dir: Path, workers: int, on_done: OnDone) -> None:
    """Each run in a worker process, at most ``workers`` in flight (nothing queued in the
    pool, so Ctrl-C leaves no run to start later).

    A worker that dies (a crash in native code, the OOM killer) breaks the pool: the runs
    that were in flight are run again one at a time, so the run that kills its worker is
    found; it is recorded as failed once it has done so ``MAX_CRASHES`` times.
    """
    queue = list(todo)
    crashes: dict[str, int] = {}
    suspects: set[str] = set()  # in flight at a crash: run alone until each has an outcome
    context = get_context("spawn")

    def new_pool() -> ProcessPoolExecutor:
        return ProcessPoolExecutor(workers, mp_context=context, initializer=_worker_init)

    pool = new_pool()
    pending: dict[Future, tuple[SweepRun, Path]] = {}
    try:
        while queue or pending:
            limit = 1 if suspects else workers
            while queue and len(pending) < limit:
                run = queue.pop(0)
                staging = _new_staging(runs_dir, run.run_id)
                pending[pool.submit(execute_run, run.task(), str(staging))] = (run, staging)
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            broken: list[SweepRun] = []
            for fut in done:
                run, staging = pending.pop(fut)
                try:
                    outcome = fut.result()
                except BrokenProcessPool:
                    shutil.rmtree(staging, ignore_errors=True)
                    broken.append(run)
                    continue
                suspects.discard(run.run_id)
                if outcome["status"] == "interrupted":
                    shutil.rmtree(staging, ignore_errors=True)
                    continue
                on_done(run, outcome, staging)
            if not broken:
                continue
            for fut, (run, staging) in pending.items():
                fut.cancel()
                shutil.rmtree(staging, ignore_errors=True)
                broken.append(run)
            pending.clear()
            death = _death(pool)
            _stop_pool(pool)
            pool = new_pool()
            if len(broken) == 1 and broken[0].run_id in suspects or len(broken) == 1 == workers:
                run = broken[0]  # it ran alone: it is the one that kills its worker
                crashes[run.run_id] = crashes.get(run.run_id, 0) + 1
                if crashes[run.run_id] >= MAX_CRASHES:
                    suspects.discard(run.run_id)
                    error = {"status": "error", "error": f"the run's worker process died{death}"}
                    on_done(run, error, _new_staging(runs_dir, run.run_id))
                    continue
            suspects.update(r.run_id for r in broken)
            queue[:0] = broken
    except BaseException:
        _stop_pool(pool)
        for _, staging in pending.values():
            shutil.rmtree(staging, ignore_errors=True)
        raise
    pool.shutdown(wait=True)


def _unpack(runs_dir: Path, run: SweepRun, files: dict[str, bytes]) -> Path:
    """A staging folder holding the files a Ray task sent back."""
    staging = _new_staging(runs_dir, run.run_id)
    try:
        for name, data in files.items():
            (staging / Path(name).name).write_bytes(data)
    except OSError as exc:
        shutil.rmtree(staging, ignore_errors=True)
        raise OutputError(f"cannot write to '{runs_dir}': {exc.strerror}") from None
    return staging


def probe_ray_address(address: str, timeout: float = RAY_PROBE_TIMEOUT) -> None:
    """Refuse, in one line, a Ray address ``HOST:PORT`` (or ``ray://HOST:PORT``) where
    nothing accepts a TCP connection within ``timeout`` [s]: ``ray.init`` would wait for it
    for minutes. ``auto`` and ``local`` are left to Ray."""
    if address in ("auto", "local"):
        return
    text = address.removeprefix("ray://")
    host, sep, port_text = text.rpartition(":")
    host = host.strip("[]")  # [::1]:6379
    if not sep or not host or not port_text.isdigit() or not 0 < int(port_text) < 65536:
        raise TbExploreError(f"the Ray address '{address}' is not HOST:PORT (or ray://HOST:PORT)")
    try:
        with socket.create_connection((host, int(port_text)), timeout=timeout):
            pass
    except TimeoutError:
        reason = f"no answer within {timeout:g} s"
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
    else:
        return
    raise TbExploreError(
        f"nothing answers at the Ray address '{address}' ({reason}): start the cluster "
        "(ray start --head) or correct --address"
    )


def _ray_init(ray: Any, address: str | None, workers: int) -> None:
    """Join the cluster at ``address`` (once something answers there), or start a private
    local instance (never joining a cluster that happens to run on this machine)."""
    if address:
        probe_ray_address(address)
    try:
        quiet = {"log_to_driver": False, "logging_level": logging.WARNING}
        if address:
            ray.init(address=address, **quiet)
        else:
            ray.init(address="local", num_cpus=workers, include_dashboard=False, **quiet)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        where = f"the Ray cluster at '{address}'" if address else "a local Ray instance"
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise TbExploreError(f"cannot start or join {where}: {first[:200]}") from None


def _run_ray(
    todo: list[SweepRun], runs_dir: Path, address: str | None, workers: int, on_done: OnDone
) -> None:
    try:
        import ray
    except ImportError:
        raise TbExploreError("the Ray backend needs ray: pip install 'tb_explore[ray]'") from None
    started = not ray.is_initialized()
    if started:
        _ray_init(ray, address, workers)
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(execute_remote)
        texts: dict[int, Any] = {}  # each world's text goes to the object store once

        def task_of(run: SweepRun) -> dict[str, Any]:
            task = run.task()
            if run.world_text is not None:
                key = id(run.world_text)
                if key not in texts:
                    texts[key] = ray.put(run.world_text)
                task["world_text"] = texts[key]
            return task

        refs = {remote.remote(task_of(run)): run for run in todo}
        try:
            while refs:
                ready, _ = ray.wait(list(refs), num_returns=1)
                for ref in ready:
                    run = refs.pop(ref)
                    try:
                        outcome = ray.get(ref)
                    except ray.exceptions.RayError as exc:
                        first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
                        outcome = {"status": "error", "error": f"Ray task failed: {first[:300]}"}
                    if outcome["status"] == "interrupted":
                        continue
                    staging = _unpack(runs_dir, run, outcome.pop("files", {}))
                    on_done(run, outcome, staging)
        except BaseException:
            for ref in refs:
                with contextlib.suppress(Exception):
                    ray.cancel(ref, force=True)
            raise
    finally:
        if started:
            ray.shutdown()


# --------------------------------------------------------------------------- the sweep


def needs_warm_up(todo: list[SweepRun], workers: int, backend: str, address: str | None) -> bool:
    """Whether to compile the kernels in this process before starting workers: when more
    than one worker on this machine may compile at once (a local pool of two or more, or a
    local Ray instance; a cluster's machines have caches of their own) and numba's cache
    lacks a kernel."""
    if backend == "ray":
        concurrent = address is None and workers > 1 and len(todo) > 1
    else:
        concurrent = min(workers, len(todo)) > 1
    return concurrent and not kernels_cached()


def run_sweep(
    sweep: Sweep,
    out_dir: Path,
    workers: int,
    backend: str = "local",
    address: str | None = None,
    progress: bool = True,
) -> list[dict[str, Any]]:
    """Run every run of ``sweep`` not yet finished; write results.csv as runs finish.

    Returns the result rows in the sweep's run order. Ctrl-C stops the sweep at once (runs
    in flight are dropped); the rows of finished runs are in results.csv either way.
    """
    if backend not in ("local", "ray"):
        raise TbExploreError(f"unknown backend '{backend}' (choose local or ray)")
    with SweepLock(out_dir):
        claim_folder(out_dir, sweep)
        runs_dir = out_dir / "runs"
        try:
            runs_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(f"cannot write to '{runs_dir}': {exc.strerror}") from None
        _clean_staging(runs_dir)
        return _run_locked(sweep, out_dir, runs_dir, workers, backend, address, progress)


def _run_locked(
    sweep: Sweep,
    out_dir: Path,
    runs_dir: Path,
    workers: int,
    backend: str,
    address: str | None,
    progress: bool,
) -> list[dict[str, Any]]:
    results_path = out_dir / "results.csv"
    outcomes: dict[str, dict[str, Any]] = {}
    todo: list[SweepRun] = []
    for run in sweep.runs:
        outcome = finished_outcome(runs_dir / run.run_id, run.spec_hash)
        if outcome is not None:
            outcomes[run.run_id] = outcome
        else:
            todo.append(run)
    bar = SweepProgress(len(sweep.runs), progress, done=len(outcomes))

    def rows() -> list[dict[str, Any]]:
        return [
            result_row(r, sweep.columns, outcomes[r.run_id])
            for r in sweep.runs
            if r.run_id in outcomes
        ]

    def on_done(run: SweepRun, outcome: dict[str, Any], staging: Path) -> None:
        if outcome.get("fatal"):  # a disk error: stop the sweep, keep nothing of the run
            shutil.rmtree(staging, ignore_errors=True)
            raise OutputError(outcome["error"])
        if outcome["status"] == "error":
            write_failure(staging, run, outcome["error"])
        _commit(runs_dir, run.run_id, staging)
        outcomes[run.run_id] = outcome
        bar.update(outcome["status"] == "ok")
        if outcome["status"] != "ok":
            log.warning("run %s failed: %s", run.run_id, outcome.get("error"))
        write_results(results_path, rows())

    try:
        if needs_warm_up(todo, workers, backend, address):
            warm_up_kernels(todo)
        if backend == "ray":
            _run_ray(todo, runs_dir, address, workers, on_done)
        elif todo:
            _run_pool(todo, runs_dir, max(1, min(workers, len(todo))), on_done)
    finally:
        bar.close()
        with contextlib.suppress(OutputError):
            write_results(results_path, rows())
        _clean_staging(runs_dir)
    return rows()
