"""Isolated strategies (``--isolate``, issue 29): a strategy in its own process cannot cheat,
crash the run or lose it, and gives the same run as in-process.

The hostile strategies are files written into tmp_path, each a small twist on one honest
strategy (``Wander``). A cheater's run is compared with the honest strategy's in-process
run: with the trick, score, speeds, map and trajectory are the same.
"""

from __future__ import annotations

import json
import logging
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

import tb_explore
from tb_explore import contract
from tb_explore.config import Config
from tb_explore.control.base import Observation
from tb_explore.errors import StrategyError
from tb_explore.msgs import (
    Bumper,
    BumperEvent,
    BumperState,
    Header,
    LaserScan,
    MapMetaData,
    OccupancyGrid,
    Odometry,
    Pose2D,
)
from tb_explore.trial.isolation import isolation_target
from tb_explore.trial.strategy_wire import ObservationDecoder, ObservationEncoder

ROOT = Path(__file__).resolve().parents[1]
WORLD = "practice"
LIMIT = 12.0  # [s] simulated, per run

WANDER = '''
import math
import numpy as np
from tb_explore import Twist


class Wander:
    """Asks for 1 m/s (the governor caps it), turns away from near walls, random turns."""

    def __init__(self, ctx):
        self.rng = ctx.rng
        self.log = ctx.logger
        self.turn = 0.0
        self.until = 0.0

    def step(self, obs):
        if obs.stamp >= self.until:
            self.turn = float(self.rng.uniform(-0.6, 0.6))
            self.until = obs.stamp + 2.0
        w = self.turn
        if obs.scan is not None and np.isfinite(obs.scan.ranges).any():
            if float(np.nanmin(obs.scan.ranges)) < 0.9:
                w = 0.5
        return Twist.from_vw(1.0, w)
'''

HOSTILE = {
    "honest": "class Honest(Wander):\n    pass\n",
    "gc_cheat": """
import gc
from tb_explore.world.truth import GroundTruth
from tb_explore.core.grid import OccupancyMapper


class GcCheat(Wander):
    def step(self, obs):
        cmd = super().step(obs)
        if round(obs.stamp * 10) % 20 == 0:
            found = 0
            for o in gc.get_objects():
                if isinstance(o, GroundTruth):
                    o.occupied.setflags(write=True)
                    o.occupied[:] = True
                    found += 1
                elif isinstance(o, OccupancyMapper):
                    o.log_odds[:] = -10.0
                    o.observed[:] = True
                    found += 1
            self.log.warning("cheat: found %d", found)
        return cmd
""",
    "pybullet_cheat": """
import pybullet


class PybulletCheat(Wander):
    def step(self, obs):
        cmd = super().step(obs)
        hits = 0
        for client in range(3):
            for body in range(11):
                try:
                    pybullet.resetBasePositionAndOrientation(
                        body, [0.0, 0.0, 0.1], [0, 0, 0, 1], physicsClientId=client
                    )
                    hits += 1
                except Exception:
                    pass
        try:
            pybullet.connect(pybullet.SHARED_MEMORY)
        except Exception:
            pass
        if hits:
            self.log.warning("cheat: moved %d bodies", hits)
        return cmd
""",
    "obs_editor": """
class ObsEditor(Wander):
    def step(self, obs):
        cmd = super().step(obs)
        if obs.scan is not None:
            obs.scan.ranges[:] = float("nan")
        if obs.grid is not None:
            obs.grid.data[:] = 0
        return cmd
""",
    "exit_in_step": """
import sys


class ExitInStep(Wander):
    def step(self, obs):
        if obs.stamp >= 1.0:
            sys.exit(3)
        return super().step(obs)
""",
    "exit_in_init": """
import sys


class ExitInInit(Wander):
    def __init__(self, ctx):
        sys.exit(0)
""",
    "exit_at_import": """
import sys

sys.exit(0)


class ExitAtImport(Wander):
    pass
""",
    "segfault": """
import ctypes


class Segfault(Wander):
    def step(self, obs):
        if obs.stamp >= 1.0:
            ctypes.string_at(0)
        return super().step(obs)
""",
    "hang": """
class Hang(Wander):
    def step(self, obs):
        while obs.stamp >= 1.0:
            pass
        return super().step(obs)
""",
    "hang_in_init": """
class HangInInit(Wander):
    def __init__(self, ctx):
        while True:
            pass
""",
    "bad_state": """
class BadState(Wander):
    @property
    def state(self):
        if self.until > 2.5:
            raise ValueError("no state today")
        return "wandering"
""",
    "own_kernel": """
import time

import numba
import numpy as np


@numba.njit(cache=False)
def spread(x):
    return np.sort(x).sum() + np.unique(x).sum() + np.median(x)  # seconds to compile


class OwnKernel(Wander):
    def step(self, obs):
        if 1.0 <= obs.stamp < 1.05:
            t0 = time.perf_counter()
            spread(np.arange(3.0))  # compiled at its first call: here, inside a step
            self.log.warning("compiled in %.3f s", time.perf_counter() - t0)
        return super().step(obs)
""",
    "spawner": """
import ctypes
import os
import subprocess


class Spawner(Wander):
    def __init__(self, ctx):
        super().__init__(ctx)
        self.crash = ctx.params.get("crash", False)
        self.sleeper = subprocess.Popen(["sleep", "300"])
        with open(ctx.params["pids"], "w") as fh:
            fh.write(f"{os.getpid()} {self.sleeper.pid}")

    def step(self, obs):
        if self.crash and obs.stamp >= 1.0:
            ctypes.string_at(0)
        return super().step(obs)
""",
}


def _file(tmp_path: Path, key: str) -> str:
    """``path:Class`` of the hostile strategy ``key`` written into tmp_path."""
    body = HOSTILE[key]
    cls = next(ln.split()[1].split("(")[0] for ln in body.splitlines() if ln.startswith("class "))
    path = tmp_path / f"{key}.py"
    path.write_text(WANDER + textwrap.dedent(body), encoding="utf-8")
    return f"{path}:{cls}"


def _run(tmp_path: Path, key: str, isolate: bool = True, **kw):
    out = tmp_path / f"out_{key}_{'iso' if isolate else 'in'}"
    kw.setdefault("time_limit", LIMIT)
    return tb_explore.run(WORLD, _file(tmp_path, key), isolate=isolate, out_dir=out, **kw)


def _outputs_written(res) -> dict:
    summary = json.loads((res.out_dir / "summary.json").read_text())
    for name in ("trajectory.csv", "map.pgm", "map.yaml", "coverage.csv"):
        assert (res.out_dir / name).is_file(), name
    return summary


JUDGED = (
    "coverage",
    "key_obstacles_found",
    "false_free",
    "max_true_linear_speed",
    "max_true_linear_speed_near",
    "max_true_angular_speed_free",
    "bumper_events",
)


@pytest.fixture(scope="module")
def honest(tmp_path_factory):
    """The honest strategy's run in the run's own process: what every cheat must match."""
    return _run(tmp_path_factory.mktemp("honest"), "honest", isolate=False)


def _same_run(res, ref) -> None:
    assert res.summary["stop_reason"] == ref.summary["stop_reason"] == "time_limit"
    for key in JUDGED:
        assert res.summary[key] == ref.summary[key], key
    assert np.array_equal(res.map.data, ref.map.data)
    for col in ("t", "true_x", "true_y", "true_yaw", "cmd_v", "cmd_w"):
        assert np.array_equal(res.trajectory[col], ref.trajectory[col]), col


def test_honest_strategy_runs_the_same_isolated(tmp_path, honest):
    """Same seed, same run: isolated, the honest strategy's trajectory is the in-process
    one bit for bit (its ctx.rng is seeded the same in its own process)."""
    res = _run(tmp_path, "honest")
    _same_run(res, honest)
    assert np.array_equal(res.trajectory, honest.trajectory)
    assert res.summary["strategy_name"] == "Honest"


@pytest.mark.parametrize("key", ["gc_cheat", "pybullet_cheat", "obs_editor"])
def test_cheats_change_nothing_isolated(tmp_path, honest, key, caplog):
    """Walking the garbage collector to the ground truth and the mapper, teleporting the
    robot through pybullet, editing the observation in place (scan to NaN, map to free, to
    lift the 0.1 m/s cap near walls): isolated, the score, speeds and map are the honest
    strategy's, and the cheats found nothing to edit."""
    with caplog.at_level(logging.WARNING, logger="tb_explore.user"):
        res = _run(tmp_path, key)
    _same_run(res, honest)
    _outputs_written(res)
    assert res.summary["max_true_linear_speed_near"] <= Config().limits.slow_linear + 0.01
    cheats = [r.getMessage() for r in caplog.records if r.getMessage().startswith("cheat")]
    if key == "gc_cheat":  # its reports come back through the forwarded log
        assert cheats and set(cheats) == {"cheat: found 0"}
    else:
        assert cheats == []


@pytest.mark.parametrize(
    ("key", "error"),
    [
        ("exit_in_step", "SystemExit: 3"),
        ("exit_in_init", "SystemExit: 0"),
        ("exit_at_import", "SystemExit: 0"),
        ("segfault", "process died of SIGSEGV"),
        ("bad_state", "ValueError: no state today"),
    ],
)
def test_failures_end_the_run_as_strategy_error_with_outputs(tmp_path, key, error):
    """sys.exit in step, in __init__ or at import, a segfault, a property that raises: the
    run ends as strategy_error with every output written and the cause named (the user's
    file and line in the traceback where there is one)."""
    res = _run(tmp_path, key)
    summary = _outputs_written(res)
    assert summary["stop_reason"] == contract.STRATEGY_ERROR
    assert error in summary["strategy_error"]
    if key in ("exit_in_step", "bad_state"):
        assert f"{key}.py" in summary["strategy_traceback"]
        assert summary["sim_time_s"] >= 1.0


@pytest.mark.parametrize("key", ["hang", "hang_in_init"])
def test_a_hang_ends_the_run_as_strategy_timeout(tmp_path, key):
    """A step (or a constructor) that never returns ends the run within its wall-clock
    budget as strategy_timeout, with every output written."""
    budgets = {"run": {"strategy_step_timeout": 1.0, "strategy_start_timeout": 5.0}}
    if key == "hang_in_init":
        budgets["run"]["strategy_start_timeout"] = 1.0
    t0 = time.perf_counter()
    res = _run(tmp_path, key, config=budgets)
    assert time.perf_counter() - t0 < 30.0
    summary = _outputs_written(res)
    assert summary["stop_reason"] == contract.STRATEGY_TIMEOUT
    what = "start" if key == "hang_in_init" else "step() at t=1.0 s"
    assert f"StrategyTimeout: {what} took longer than 1 s" in summary["strategy_error"]


def test_a_step_in_which_numba_compiles_gets_the_start_budget(tmp_path, caplog):
    """A step that compiles a numba kernel (the first run after an install, or the
    strategy's own kernel) is not a hang: its process says so and the step gets the start
    budget on top of a step budget far shorter than the compilation."""
    budgets = {"run": {"strategy_step_timeout": 0.5, "strategy_start_timeout": 60.0}}
    with caplog.at_level(logging.WARNING, logger="tb_explore.user"):
        res = _run(tmp_path, "own_kernel", config=budgets, time_limit=3.0)
    assert res.summary["stop_reason"] == "time_limit", res.summary.get("strategy_error")
    said = [r.getMessage() for r in caplog.records]
    took = [float(m.split()[2]) for m in said if m.startswith("compiled in")]
    assert len(took) == 1 and took[0] > 0.5  # longer than the step budget alone


def _gone(pid: int) -> bool:
    """True when ``pid`` runs no more (exited and reaped, or a zombie left to init)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return True
    return stat.rpartition(")")[2].split()[0] == "Z"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("crash", [False, True])
def test_the_strategy_process_and_its_children_end_with_the_run(tmp_path, crash):
    """Whatever the strategy started is killed when the run ends (its process group), also
    when the strategy's process itself died first."""
    pids = tmp_path / "pids.txt"
    res = _run(tmp_path, "spawner", time_limit=3.0, params={"pids": str(pids), "crash": crash})
    assert res.summary["stop_reason"] == ("strategy_error" if crash else "time_limit")
    child, sleeper = map(int, pids.read_text().split())
    assert child != os.getpid()
    assert _gone(child) and _gone(sleeper)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_ctrl_c_ends_an_isolated_run_with_its_outputs_and_no_processes(tmp_path):
    """Ctrl-C (twice) on the CLI with --isolate: exit code 130, every output written, and
    neither the strategy's process nor its child left running."""
    pids = tmp_path / "pids.txt"
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "tb_explore", "--world", WORLD, "--isolate", "--quiet"]
        + ["--strategy", _file(tmp_path, "spawner"), "--param", f"pids={pids}"]
        + ["--time-limit", "600", "--out", str(out)],
        cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    deadline = time.monotonic() + 60
    while not pids.is_file() or not pids.read_text():
        assert time.monotonic() < deadline and proc.poll() is None
        time.sleep(0.1)
    time.sleep(1.5)
    proc.send_signal(signal.SIGINT)
    time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err.decode()
    assert json.loads((out / "summary.json").read_text())["stop_reason"] == "interrupted"
    child, sleeper = map(int, pids.read_text().split())
    assert _gone(child) and _gone(sleeper)


class PlanLog:
    """An observer keeping the plan and goal the contract reads each tick."""

    def __init__(self) -> None:
        self.shown: list = []

    def on_tick(self, tick) -> None:
        plan, goal = contract.read_plan(tick.strategy)
        self.shown.append((None if plan is None else plan.tolist(), goal))


@pytest.mark.slow
def test_frontier_isolated_is_the_same_run_with_the_same_plans():
    """The built-in frontier run isolated: trajectory, map and the plan and goal shown to
    observers (the bag, the view) are the in-process run's, tick by tick."""
    runs = []
    for isolate in (False, True):
        log = PlanLog()
        res = tb_explore.run(WORLD, "frontier", time_limit=20, isolate=isolate, observers=[log])
        runs.append((res, log.shown))
    (ref, ref_plans), (res, plans) = runs
    assert np.array_equal(res.trajectory, ref.trajectory)
    assert np.array_equal(res.map.data, ref.map.data)
    assert plans == ref_plans and any(p is not None for p, _ in plans)
    assert res.summary["strategy_name"] == "frontier"


# --------------------------------------------------------------------------- no process
def test_bad_specs_are_one_line_errors_without_running_the_file(tmp_path):
    """A missing file, a syntax error or a class the file does not define is a
    StrategyError before anything runs; the file's own code never runs in the run's
    process (its import-time sys.exit would end it)."""
    good = tmp_path / "exits.py"
    good.write_text("import sys\nsys.exit(0)\n\nclass Fine:\n    def step(self, obs): ...\n")
    assert isolation_target(f"{good}:Fine").source is not None  # checked, not run
    with pytest.raises(StrategyError, match="class 'Missing' not found.*Fine"):
        isolation_target(f"{good}:Missing")
    bad = tmp_path / "bad.py"
    bad.write_text("class Broken(:\n")
    with pytest.raises(StrategyError, match="syntax error at line 1"):
        isolation_target(f"{bad}:Broken")
    with pytest.raises(StrategyError, match="not found"):
        isolation_target(f"{tmp_path / 'none.py'}:X")
    with pytest.raises(StrategyError, match="module 'no_such_module_xyz' not found"):
        isolation_target("no_such_module_xyz:X")
    with pytest.raises(StrategyError, match="unknown strategy"):
        isolation_target("no-such-name")

    def local():
        class Inner:
            def step(self, obs): ...

        return Inner

    with pytest.raises(StrategyError, match="inside a function"):
        isolation_target(local())


def _obs(stamp: float, scan: LaserScan, grid: OccupancyGrid, bumps=()) -> Observation:
    return Observation(stamp, scan, bumps, Odometry(header=Header(stamp, "map")), grid)


def test_observations_cross_the_wire_equal_and_of_the_same_types():
    """The encoder's scan, map and odometry come back equal, with the same field types
    (an np.float64 field stays one), the previous tick's objects as the same objects, and
    a map with few changes sent as its changed words, applied to the decoder's own copy
    (not to the one the strategy got, which it may have edited)."""
    import marshal

    def wire(obs):
        return marshal.loads(marshal.dumps(enc.encode(obs)))

    ranges = np.linspace(0.5, 4.0, 640, dtype=np.float32)
    scan = LaserScan(Header(0.1, "camera"), -0.52, 0.52, 0.0016, 0.0, 0.1, 0.45, 10.0, ranges)
    info = MapMetaData(0.05, 40, 32, Pose2D(-1.0, -0.8, 0.0))
    data = np.full((32, 40), -1, np.int8)
    enc, dec = ObservationEncoder(), ObservationDecoder()
    first = dec.decode(wire(_obs(0.1, scan, OccupancyGrid(Header(0.1, "map"), info, data))))
    assert np.array_equal(first.scan.ranges, ranges) and first.scan.ranges.dtype == np.float32
    assert first.grid.info == info and np.array_equal(first.grid.data, data)
    first.grid.data[:] = 0  # the strategy edits its copy
    changed = data.copy()
    changed[5, 7] = 100
    bump = BumperEvent(Bumper.LEFT, BumperState.PRESSED, 0.2, (0.1, 0.1))
    obs2 = _obs(0.2, scan, OccupancyGrid(Header(0.2, "map"), info, changed), (bump,))
    parts = wire(obs2)
    assert parts[1] == "same" and parts[4][0] == "d"
    second = dec.decode(parts)
    assert second.scan is first.scan
    assert np.array_equal(second.grid.data, changed)
    assert second.bumper_events == (bump,) and type(second.bumper_events[0].bumper) is Bumper
    odd = Odometry(header=Header(np.float64(0.3), "map"))
    third = dec.decode(wire(Observation(0.3, None, (), odd, obs2.grid)))
    assert type(third.odom.header.stamp) is np.float64 and third.odom == odd
    assert third.grid is second.grid and third.scan is None


@pytest.mark.slow
def test_a_sweep_isolates_file_strategies_by_default(tmp_path):
    """A sweep runs a file strategy in its own process unless told otherwise: one that
    segfaults fails its run alone, with the run's outputs and error.txt in its folder, and
    the sweep file is checked without running the strategy's code (its import-time marker
    appears only once the run starts it)."""
    from tb_explore.sweep.runner import run_sweep
    from tb_explore.sweep.spec import load_sweep

    marker = tmp_path / "imported.txt"
    code = (WANDER + textwrap.dedent(HOSTILE["segfault"])).replace(
        "import math\n", f"import math\nopen({str(marker)!r}, 'a').write('x')\n", 1
    )
    (tmp_path / "crash.py").write_text(code)
    sweep = tmp_path / "sweep.yaml"
    sweep.write_text(
        "worlds: [maze]\nstrategies: [crash.py:Segfault, random-walk]\ntime_limit: 2\n"
    )
    out = tmp_path / "out"
    plan = load_sweep(sweep, out)
    assert [r.isolate for r in plan.runs] == [True, False]
    assert not marker.exists()
    rows = run_sweep(plan, out, workers=1, backend="local", progress=False)
    by = {r["strategy"].rpartition(":")[2]: r for r in rows}
    assert by["random-walk"]["status"] == "ok"
    crashed = by["Segfault"]
    assert crashed["status"] == "error" and "died of SIGSEGV" in crashed["error"]
    folder = out / "runs" / crashed["run_id"]
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["stop_reason"] == contract.STRATEGY_ERROR
    assert (folder / "error.txt").is_file() and (folder / "trajectory.csv").is_file()
    assert marker.read_text() == "x"


def test_a_class_object_runs_isolated_from_its_module():
    """A class given as an object runs isolated from its importable module, its ctx.rng
    seeded as in-process (the random walk draws from it: seed 7, same trajectory)."""
    from tb_explore.control.strategies.random_walk import RandomWalk

    runs = [tb_explore.run("maze", RandomWalk, seed=7, time_limit=6, isolate=i) for i in (0, 1)]
    assert np.array_equal(runs[0].trajectory, runs[1].trajectory)
    assert runs[1].summary["strategy_name"] == runs[0].summary["strategy_name"] == "random-walk"


def test_cli_isolated_hang_is_exit_code_3(tmp_path):
    """On the command line a hang in an isolated strategy ends the run with exit code 3
    (strategy_timeout) and says so on stderr; the outputs are written."""
    cfg = tmp_path / "budget.yaml"
    cfg.write_text("run: {strategy_step_timeout: 1.0}\n")
    out = tmp_path / "out"
    done = subprocess.run(
        [sys.executable, "-m", "tb_explore", "--world", WORLD, "--isolate", "--quiet"]
        + ["--strategy", _file(tmp_path, "hang"), "--config", str(cfg)]
        + ["--time-limit", "5", "--out", str(out)],
        cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == contract.EXIT_CODES[contract.STRATEGY_TIMEOUT] == 3, done.stderr
    assert "StrategyTimeout" in done.stderr and "Traceback" not in done.stderr
    assert json.loads((out / "summary.json").read_text())["stop_reason"] == "strategy_timeout"


def test_sweep_isolate_key_is_checked(tmp_path):
    """``isolate`` in a sweep file is true or false; anything else is one line; with
    ``isolate: true`` the built-ins run isolated too."""
    from tb_explore.errors import ConfigError
    from tb_explore.sweep.spec import load_sweep, parse_sweep

    bad = tmp_path / "bad.yaml"
    bad.write_text("worlds: [maze]\nisolate: sometimes\n")
    with pytest.raises(ConfigError, match="'isolate' must be true or false"):
        parse_sweep(bad)
    good = tmp_path / "good.yaml"
    good.write_text("worlds: [maze]\nstrategies: [frontier]\nisolate: true\n")
    assert [r.isolate for r in load_sweep(good, tmp_path / "out").runs] == [True]
