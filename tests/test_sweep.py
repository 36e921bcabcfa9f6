"""Sweeps: the YAML spec, local and Ray backends, resume, failures, results and report."""

from __future__ import annotations

import csv
import importlib.util
import json
import textwrap
from pathlib import Path

import pytest

from tb_explore.errors import ConfigError
from tb_explore.sweep.cli import main as sweep_main
from tb_explore.sweep.report import write_report
from tb_explore.sweep.runner import WALL_CLOCK_FIELDS, run_sweep
from tb_explore.sweep.spec import load_sweep


def _write(tmp_path, text: str):
    path = tmp_path / "sweep.yaml"
    path.write_text(textwrap.dedent(text))
    return path


def _read(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _comparable(rows):
    """Rows without what measures the machine or names the output folder."""
    skip = (*WALL_CLOCK_FIELDS, "world_file")
    return [{k: v for k, v in r.items() if k not in skip} for r in rows]


def test_spec_expands_the_grid(tmp_path):
    """Worlds x strategies x seeds x parameter grid, with unique run ids."""
    path = _write(
        tmp_path,
        """
        worlds: [maze, {generate: {kind: open, count: 2, seed: 4}}]
        seeds: [0, 1]
        strategies: [frontier, random-walk]
        time_limit: 30
        params:
          random_walk.scan_chance: [0.1, 0.3]
          explore.gain_weight: [0.5]
    """,
    )
    sweep = load_sweep(path, tmp_path / "out")
    assert len(sweep.runs) == 3 * 2 * 2 * 2
    assert len({r.run_id for r in sweep.runs}) == len(sweep.runs)
    assert sweep.param_keys == ("explore.gain_weight", "random_walk.scan_chance")
    assert len(list((tmp_path / "out" / "worlds").glob("*.sdf"))) == 2
    assert all(r.job.time_limit == 30.0 for r in sweep.runs)


@pytest.mark.parametrize(
    "text, needle",
    [
        ("worlds: [maze]\nseed: [0]\n", "seeds"),
        ("worlds: [maze]\nstrategies: [teleport]\n", "teleport"),
        ("worlds: [maze]\nparams: {limits.max_lineer: [0.1]}\n", "max_linear"),
        ("worlds: [maze]\nparams: {limits.max_linear: [fast]}\n", "limits.max_linear"),
        ("worlds: [maze]\ntime_limit: -3\n", "time_limit"),
        ("seeds: [0]\n", "worlds"),
        ("worlds: [{generate: {kind: castle}}]\n", "kind"),
    ],
)
def test_bad_spec_is_one_line_error(tmp_path, text, needle):
    """A bad sweep file is refused before any run starts, naming the problem."""
    with pytest.raises(ConfigError, match=needle) as exc:
        load_sweep(_write(tmp_path, text), tmp_path / "out")
    assert "\n" not in str(exc.value)


def test_cli_bad_spec_exit_code_2(tmp_path, capsys):
    """The sweep command turns a bad file into exit code 2 and one line."""
    assert sweep_main([str(_write(tmp_path, "worlds: [maze]\nbogus: 1\n"))]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bogus" in err[0]


SMALL = """
    worlds: [{generate: {kind: open, count: 1, seed: 2}}, no_such_world.sdf]
    seeds: [0]
    strategies: [frontier, random-walk]
    time_limit: 8
"""


@pytest.mark.slow
def test_local_sweep_parallel_equals_serial_and_resumes(tmp_path):
    """2 workers give the rows of 1 worker; failures are recorded; a rerun skips finished runs."""
    path = _write(tmp_path, SMALL)
    serial_dir, parallel_dir = tmp_path / "serial", tmp_path / "parallel"
    serial = run_sweep(load_sweep(path, serial_dir), serial_dir, workers=1, progress=False)
    run_sweep(load_sweep(path, parallel_dir), parallel_dir, workers=2, progress=False)
    assert _comparable(_read(serial_dir / "results.csv")) == _comparable(
        _read(parallel_dir / "results.csv")
    )
    assert [r["status"] for r in serial] == ["ok", "ok", "error", "error"]
    assert all("no_such_world" in r["error"] for r in serial if r["status"] == "error")
    ok = [r for r in serial if r["status"] == "ok"]
    assert {r["strategy"] for r in ok} == {"frontier", "random-walk"}
    assert all(float(r["sim_time_s"]) == pytest.approx(8.0) for r in ok)
    summary = serial_dir / "runs" / ok[0]["run_id"] / "summary.json"
    before = summary.stat().st_mtime_ns
    again = run_sweep(load_sweep(path, serial_dir), serial_dir, workers=1, progress=False)
    assert summary.stat().st_mtime_ns == before  # not re-run
    assert _comparable(again) == _comparable(serial)
    report = write_report(serial_dir, again, ())
    text = report.read_text()
    assert "frontier" in text and "random-walk" in text and "Failed runs" in text
    assert (serial_dir / "coverage.png").stat().st_size > 0


@pytest.mark.slow
@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="ray extra not installed")
def test_ray_backend_gives_the_same_rows(tmp_path):
    """The Ray backend on a local instance gives the rows of the local backend."""
    path = _write(tmp_path, SMALL)
    local_dir, ray_dir = tmp_path / "local", tmp_path / "ray"
    run_sweep(load_sweep(path, local_dir), local_dir, workers=1, progress=False)
    run_sweep(load_sweep(path, ray_dir), ray_dir, workers=2, backend="ray", progress=False)
    assert _comparable(_read(local_dir / "results.csv")) == _comparable(
        _read(ray_dir / "results.csv")
    )


def test_ray_backend_without_ray_is_a_clear_error(tmp_path, monkeypatch):
    """Asking for Ray without it installed says how to install it."""
    import builtins

    real_import = builtins.__import__

    def no_ray(name, *args, **kwargs):
        if name == "ray":
            raise ImportError("no ray")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_ray)
    path = _write(tmp_path, "worlds: [maze]\ntime_limit: 1\n")
    code = sweep_main([str(path), "--backend", "ray", "--out", str(tmp_path / "o"), "--quiet"])
    assert code == 2


SPINNER = """
from tb_explore import Twist


class Spinner:
    state = "spinning"

    def __init__(self, ctx):
        self.w = float(ctx.params.get("w", 0.3))

    def step(self, obs):
        return Twist.from_vw(0.0, self.w)
"""


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


DRIVER = """
import json, os, sys
from pathlib import Path
from tb_explore.sweep.runner import run_sweep
from tb_explore.sweep.spec import load_sweep

sweep_file, out, strategy_file, world_file, address = sys.argv[1:6]
sweep = load_sweep(Path(sweep_file), Path(out))
os.remove(strategy_file)  # the workers can only have the code and world the task carries
os.remove(world_file)
rows = run_sweep(sweep, Path(out), 1, backend="ray", address=address, progress=False)
print(json.dumps([[r["status"], r.get("error", ""), r.get("strategy_name", "")] for r in rows]))
"""


@pytest.mark.slow
@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="ray extra not installed")
def test_ray_cluster_by_address_runs_a_strategy_file_it_cannot_see(tmp_path):
    """On a cluster started with `ray start --head`, a file strategy deleted after the sweep
    was loaded still runs on a world file deleted too (both travel with the task) and its
    states are recorded;
    without --address a sweep starts its own instance beside that cluster. The cluster is
    stopped through its own process group (`ray stop` would stop every Ray on the machine)."""
    import os
    import signal
    import socket
    import subprocess
    import sys
    import time

    src = tmp_path / "src"
    src.mkdir()
    (src / "spinner.py").write_text(SPINNER)
    world = src / "arena.sdf"
    world.write_text((Path(__file__).resolve().parents[1] / "worlds" / "maze.sdf").read_text())
    sweep_file = src / "sweep.yaml"
    sweep_file.write_text(
        "worlds: [arena.sdf]\nstrategies: [spinner.py:Spinner]\ntime_limit: 3\n"
        "strategy_params: {w: [0.2, 0.4]}\n"
    )
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    port = _free_port()
    env = {**os.environ, "RAY_AUTH_MODE": "disabled", "RAY_USAGE_STATS_ENABLED": "0"}
    head = subprocess.Popen(
        ["ray", "start", "--head", "--port", str(port), "--num-cpus", "1"]
        + ["--include-dashboard", "false", "--disable-usage-stats", "--block"],
        cwd=elsewhere,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # its own process group: stopped below, nothing else is
    )
    try:
        deadline = time.monotonic() + 90
        while True:
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", port)) == 0:
                    break
            assert head.poll() is None and time.monotonic() < deadline, "ray head did not start"
            time.sleep(1)
        out = tmp_path / "out"
        done = subprocess.run(
            [sys.executable, "-c", DRIVER, str(sweep_file), str(out), str(src / "spinner.py")]
            + [str(world), f"127.0.0.1:{port}"],
            cwd=elsewhere,
            env=env,
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert done.returncode == 0, done.stderr[-2000:]
        rows = json.loads(done.stdout.strip().splitlines()[-1])
        assert rows == [["ok", "", "Spinner"], ["ok", "", "Spinner"]]
        results = _read(out / "results.csv")
        assert [r["strategy_params.w"] for r in results] == ["0.2", "0.4"]
        assert {r["world_file"] for r in results} == {str(world)}
        traj = _read(out / "runs" / results[0]["run_id"] / "trajectory.csv")
        assert {r["state"] for r in traj} == {"spinning"}
        # without --address the sweep starts a Ray instance of its own: it neither joins
        # this cluster nor fails on it
        local = _write(elsewhere, "worlds: [maze]\nstrategies: [random-walk]\ntime_limit: 2\n")
        own = subprocess.run(
            [sys.executable, "-m", "tb_explore", "sweep", str(local), "--backend", "ray"]
            + ["--workers", "1", "--out", str(tmp_path / "own"), "--quiet"],
            cwd=elsewhere,
            env=env,
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert own.returncode == 0, own.stderr[-2000:]
        assert [r["status"] for r in _read(tmp_path / "own" / "results.csv")] == ["ok"]
    finally:
        os.killpg(head.pid, signal.SIGTERM)
        try:
            head.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(head.pid, signal.SIGKILL)
            head.wait(timeout=30)


def test_strategy_params_are_a_swept_grid(tmp_path):
    """strategy_params: {name: [values]} multiplies the runs like params, fills each job's
    strategy_params and becomes results.csv columns strategy_params.NAME."""
    from tb_explore.sweep.runner import result_row

    path = _write(
        tmp_path,
        """
        worlds: [maze]
        strategies: [frontier]
        params: {explore.gain_weight: [0.5, 0.6]}
        strategy_params: {speed: [0.1, 0.2, 0.3], mode: [a]}
    """,
    )
    sweep = load_sweep(path, tmp_path / "out")
    assert len(sweep.runs) == 2 * 3
    assert len({r.run_id for r in sweep.runs}) == 6
    assert sweep.columns == (
        "explore.gain_weight",
        "strategy_params.mode",
        "strategy_params.speed",
    )
    assert {r.job.strategy_params["speed"] for r in sweep.runs} == {0.1, 0.2, 0.3}
    row = result_row(sweep.runs[0], sweep.columns, {"status": "ok", "summary": {}})
    assert row["strategy_params.mode"] == "a" and row["explore.gain_weight"] == 0.5


def test_sweep_file_strategy_relative_to_the_sweep_file(tmp_path, monkeypatch):
    """A strategy file is found from the sweep file's folder whatever the working folder,
    and its source is kept with the run."""
    (tmp_path / "spin.py").write_text(SPINNER)
    path = _write(tmp_path, "worlds: [maze]\nstrategies: [spin.py:Spinner]\n")
    monkeypatch.chdir("/")
    (run,) = load_sweep(path, tmp_path / "out").runs
    assert run.job.strategy == f"{tmp_path / 'spin.py'}:Spinner"
    assert run.strategy_source is not None and "class Spinner" in run.strategy_source.text
    assert run.task()["strategy_source"]["class_name"] == "Spinner"


def test_record_true_leaves_a_bag_per_run(tmp_path):
    """With record: true every run of the sweep also writes run.mcap beside its outputs."""
    pytest.importorskip("mcap_ros2")
    from mcap.reader import make_reader

    sweep = tmp_path / "s.yaml"
    sweep.write_text("worlds: [practice]\nseeds: [0]\ntime_limit: 2\nrecord: true\n")
    out = tmp_path / "out"
    assert sweep_main([str(sweep), "--out", str(out), "--quiet"]) == 0
    (run_dir,) = [p for p in (out / "runs").iterdir() if p.is_dir()]
    assert (run_dir / "summary.json").is_file()
    with open(run_dir / "run.mcap", "rb") as fh:
        summary = make_reader(fh).get_summary()
    topics = {c.topic for c in summary.channels.values()}
    assert {"/scan", "/odom", "/tf", "/map"} <= topics


def test_a_huge_swept_value_is_shortened_in_the_report(tmp_path):
    """A 900 kB strategy parameter: the report's groups show its start and a hash (two
    such values stay two groups), and the report is written in seconds, not minutes
    (the legend of the figures drew the whole value)."""
    import time

    blobs = ["x" * 900_000, "x" * 899_999 + "y"]
    rows = []
    for i, blob in enumerate(blobs):
        run_id = f"r{i}"
        (tmp_path / "runs" / run_id).mkdir(parents=True)
        (tmp_path / "runs" / run_id / "coverage.csv").write_text("t,coverage\n0,0\n2,0.1\n")
        rows.append(
            {
                "run_id": run_id,
                "world": "maze",
                "seed": 0,
                "strategy": "random-walk",
                "strategy_params.blob": blob,
                "status": "ok",
                "stop_reason": "time_limit",
                "time_limit_s": 2.0,
                "coverage": 0.1,
            }
        )
    t0 = time.perf_counter()
    report = write_report(tmp_path, rows, ("strategy_params.blob",))
    assert time.perf_counter() - t0 < 30.0
    text = report.read_text()
    assert len(text) < 20_000
    import re

    assert "| random-walk strategy_params.blob=xxxxxxxx...#" in text and "SHA-1" in text
    assert len(set(re.findall(r"blob=x{8}\.\.\.#([0-9a-f]{8}) ", text))) == 2


CRASHER = """
import os
import signal

from tb_explore import Twist


class Crasher:
    def __init__(self, ctx):
        pass

    def step(self, obs):
        if obs.stamp > 0.25:
            os.kill(os.getpid(), signal.SIGSEGV)  # as a crash in compiled code would
        return Twist()
"""


def _crash_sweep(tmp_path, backend: str = "local") -> tuple[list, Path]:
    (tmp_path / "crash.py").write_text(CRASHER)
    path = _write(
        tmp_path,
        "worlds: [maze]\nstrategies: [crash.py:Crasher, random-walk]\ntime_limit: 1\n"
        "isolate: false\n",  # in the worker's own process: the worker dies
    )
    out = tmp_path / "out"
    rows = run_sweep(load_sweep(path, out), out, workers=2, backend=backend, progress=False)
    return rows, out


@pytest.mark.slow
def test_a_run_that_kills_its_worker_fails_alone(tmp_path):
    """A run whose worker process dies (SIGSEGV) is recorded as failed with its signal and
    leaves its folder with error.txt and spec.json; the sweep's other run finishes."""
    rows, out = _crash_sweep(tmp_path)
    by = {r["strategy"].rpartition(":")[2]: r for r in rows}
    assert by["random-walk"]["status"] == "ok"
    crashed = by["Crasher"]
    assert crashed["status"] == "error" and "died" in crashed["error"]
    folder = out / "runs" / crashed["run_id"]
    assert (folder / "error.txt").read_text().strip() == crashed["error"]
    assert json.loads((folder / "spec.json").read_text())["status"] == "error"
    assert "SIGSEGV" in crashed["error"]
    assert [r["status"] for r in _read(out / "results.csv")] == ["error", "ok"]


@pytest.mark.slow
@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="ray extra not installed")
def test_a_run_that_kills_its_ray_worker_leaves_its_error_file(tmp_path):
    """On the Ray backend too, a run whose worker dies gets error.txt in its folder."""
    rows, out = _crash_sweep(tmp_path, backend="ray")
    crashed = next(r for r in rows if r["strategy"].endswith(":Crasher"))
    assert crashed["status"] == "error"
    folder = out / "runs" / crashed["run_id"]
    assert (folder / "error.txt").read_text().strip() == crashed["error"]


class _FakeRay:
    """Stands in for the ray module: records whether init was reached."""

    def __init__(self):
        self.calls = []

    def init(self, **kwargs):
        self.calls.append(kwargs)


@pytest.mark.parametrize(
    "address, needle",
    [
        ("127.0.0.1:PORT", "nothing answers"),
        ("ray://localhost:PORT", "nothing answers"),
        ("localhost", "HOST:PORT"),
        ("host:99999", "HOST:PORT"),
    ],
)
def test_a_ray_address_where_nothing_listens_fails_at_once(address, needle):
    """--address to a port where nothing listens is refused in one line within seconds,
    before ray.init (which would wait for minutes)."""
    import time

    from tb_explore.errors import TbExploreError
    from tb_explore.sweep.runner import _ray_init

    fake = _FakeRay()
    t0 = time.monotonic()
    with pytest.raises(TbExploreError, match=needle) as exc:
        _ray_init(fake, address.replace("PORT", str(_free_port())), 1)
    assert time.monotonic() - t0 < 30.0
    assert "\n" not in str(exc.value) and not fake.calls


def test_a_ray_address_that_answers_reaches_ray_init():
    """An address where something listens goes on to ray.init."""
    import socket

    from tb_explore.sweep.runner import _ray_init

    fake = _FakeRay()
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen()
        address = f"127.0.0.1:{server.getsockname()[1]}"
        _ray_init(fake, address, 1)
    assert fake.calls and fake.calls[0]["address"] == address


@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="ray extra not installed")
def test_cli_ray_address_where_nothing_listens_is_one_line(tmp_path, capsys, monkeypatch):
    """The sweep command with --address to a silent port: one line, exit 2, within 30 s."""
    import time

    monkeypatch.setenv("RAY_AUTH_MODE", "disabled")
    path = _write(tmp_path, "worlds: [maze]\nstrategies: [random-walk]\ntime_limit: 1\n")
    argv = [str(path), "--backend", "ray", "--address", f"127.0.0.1:{_free_port()}"]
    t0 = time.monotonic()
    assert sweep_main([*argv, "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert time.monotonic() - t0 < 30.0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nothing answers" in err[0]
