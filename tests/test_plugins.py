"""User strategies: the registry, the contract, bad input and crashes, the Python API."""

from __future__ import annotations

import csv
import importlib.metadata
import inspect
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import tb_explore
from tb_explore.errors import StrategyError
from tb_explore.strategy import StrategyContext
from tb_explore.trial import registry
from tb_explore.trial.registry import BUILTIN, resolve_strategy, strategy_label

DATA = Path(__file__).parent / "data" / "strategies"
REPO = Path(__file__).resolve().parents[1]


def _cli(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "tb_explore", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=300,
    )


def _one_line(proc: subprocess.CompletedProcess, *needles: str) -> str:
    assert proc.returncode == 2, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


# ------------------------------------------------------------------ registry
def test_builtins_resolve_through_module_class_strings():
    """frontier and random-walk load as any module:Class would (no special path)."""
    for name, target in BUILTIN.items():
        cls = resolve_strategy(name)
        assert cls is resolve_strategy(target)
        assert f"{cls.__module__}:{cls.__qualname__}" == target


def test_file_and_module_specs(tmp_path, monkeypatch):
    """file.py:Class (relative to the working directory) and package.module:Class."""
    monkeypatch.chdir(DATA)
    assert resolve_strategy("speeding.py:Speeder").__name__ == "Speeder"
    assert resolve_strategy(f"{DATA / 'speeding.py'}:Speeder").__name__ == "Speeder"
    pkg = tmp_path / "my_strats"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "fast.py").write_text((DATA / "speeding.py").read_text())
    monkeypatch.syspath_prepend(str(tmp_path))
    assert resolve_strategy("my_strats.fast:Speeder").__name__ == "Speeder"
    assert strategy_label("my_strats.fast:Speeder") == "Speeder"


def test_entry_point_plugins_are_found_by_name(monkeypatch):
    """Another package's strategy registered under tb_explore.strategies runs by its name."""
    ep = importlib.metadata.EntryPoint(
        name="wall-follower-plugin",
        value="tb_explore.control.strategies.random_walk:RandomWalk",
        group=registry.ENTRY_POINT_GROUP,
    )
    hidden = importlib.metadata.EntryPoint(
        name="frontier", value="os:getcwd", group=registry.ENTRY_POINT_GROUP
    )

    def fake(group: str):
        assert group == registry.ENTRY_POINT_GROUP
        return [ep, hidden]

    monkeypatch.setattr(registry.importlib.metadata, "entry_points", fake)
    names = registry.registered_strategies()
    assert names["wall-follower-plugin"] == ep.value
    assert names["frontier"] == BUILTIN["frontier"]  # a plug-in cannot hide a built-in
    assert resolve_strategy("wall-follower-plugin").__name__ == "RandomWalk"


@pytest.mark.parametrize(
    ("spec", "needle"),
    [
        ("no_such_file.py:X", "strategy file 'no_such_file.py' not found"),
        ("speeding.py:Nope", "strategy class 'Nope' not found"),
        ("no_such_pkg.mod:X", "strategy module 'no_such_pkg.mod' not found"),
        ("syntax_error.py:X", "syntax error at line 2"),
        ("contract.py:NoStep", "has no step(obs) method"),
        ("contract.py:not_a_class", "is not a class"),
        ("speeding.py:", "name the class after the colon"),
        ("nonsense-name", "unknown strategy 'nonsense-name'"),
    ],
)
def test_bad_strategy_strings(spec, needle, monkeypatch, tmp_path):
    """Every way of naming a strategy wrongly is a StrategyError saying what is wrong."""
    for name in ("speeding.py", "contract.py"):
        (tmp_path / name).write_text((DATA / name).read_text())
    (tmp_path / "syntax_error.py").write_text("class X:\n    def step(self, obs:\n")
    monkeypatch.chdir(tmp_path)
    with pytest.raises(StrategyError) as info:
        resolve_strategy(spec)
    assert needle in str(info.value)
    assert "\n" not in str(info.value)


def test_build_errors_are_one_line():
    """A class that cannot take a context, or raises while built, is a StrategyError."""
    no_ctx = resolve_strategy(f"{DATA / 'contract.py'}:NoContext")
    fails = resolve_strategy(f"{DATA / 'contract.py'}:FailsToBuild")
    ctx = StrategyContext.create()
    with pytest.raises(StrategyError, match="cannot be constructed with a context"):
        registry.build_strategy(no_ctx, ctx)
    with pytest.raises(StrategyError, match=r"KeyError: 'gain' \(.*contract.py:\d+\)"):
        registry.build_strategy(fails, ctx)


# ------------------------------------------------------------------ public surface
def test_public_names_are_exported_and_documented():
    """Every name of __all__ is importable from tb_explore, has a docstring, and the user
    guide names it."""
    guide = (REPO / "docs" / "writing_strategies.md").read_text(encoding="utf-8")
    required = {
        "Twist",
        "Vector3",
        "Observation",
        "LaserScan",
        "BumperEvent",
        "Bumper",
        "BumperState",
        "Odometry",
        "OccupancyGrid",
        "Pose2D",
        "StrategyContext",
        "run",
    }
    assert required <= set(tb_explore.__all__)
    for name in tb_explore.__all__:
        obj = getattr(tb_explore, name)
        assert inspect.getdoc(obj), f"{name} has no docstring"
        assert f"`{name}" in guide, f"{name} is not in docs/writing_strategies.md"


def test_context_offers_the_contract():
    """ctx.rng is seeded from the seed, params is a plain dict, limits are the config's."""
    a = StrategyContext.create(seed=7, params={"k": 1})
    b = StrategyContext.create(seed=7)
    assert isinstance(a.rng, np.random.Generator)
    assert a.rng.random() == b.rng.random()
    assert a.params == {"k": 1} and isinstance(a.params, dict)
    assert a.limits is a.config.limits
    assert a.control_period == pytest.approx(0.1)


# ------------------------------------------------------------------ runs
@pytest.mark.slow
def test_governor_caps_a_user_strategy_on_ground_truth(tmp_path):
    """A strategy asking for 2 m/s and 5 rad/s moves within the contest caps; its states,
    params and close() reach the run; done ends it as explored."""
    res = tb_explore.run(
        "practice",
        f"{DATA / 'speeding.py'}:Speeder",
        time_limit=40,
        params={"stop_at": 30.0},
        out_dir=tmp_path / "out",
    )
    s = res.summary
    assert s["strategy"] == "Speeder" and s["strategy_name"] == "speeder"
    assert s["strategy_params"] == {"stop_at": 30.0}
    assert s["stop_reason"] == "explored" and s["explored_time_s"] == pytest.approx(30.0)
    assert s["max_true_linear_speed"] <= 0.25 * 1.02
    assert s["max_true_angular_speed_free"] <= (np.pi / 6) * 1.02
    assert s["max_true_linear_speed_near"] <= 0.1 * 1.02
    assert np.abs(res.trajectory["cmd_v"]).max() <= 0.25
    assert set(res.trajectory["state"]) == {"fast", "turning"}
    with open(tmp_path / "out" / "trajectory.csv", encoding="utf-8") as fh:
        states = {row["state"] for row in csv.DictReader(fh)}
    assert states == {"fast", "turning"}
    assert res.record.strategy_name == "speeder"


def test_api_writes_nothing_without_out_dir(tmp_path, monkeypatch):
    """tb_explore.run with a class returns the map and trajectory and writes no file."""
    monkeypatch.chdir(tmp_path)

    class Still:
        """Stands still."""

        def __init__(self, ctx: StrategyContext) -> None:
            self.seen = ctx.params

        def step(self, obs: tb_explore.Observation) -> tb_explore.Twist:
            return tb_explore.Twist()

    res = tb_explore.run("practice", Still, time_limit=2, params={"a": 1})
    assert res.out_dir is None and list(tmp_path.iterdir()) == []
    assert res.summary["strategy"] == "Still" and res.summary["stop_reason"] == "time_limit"
    assert res.trajectory.shape == (21,) and res.trajectory["state"][0] == "running"
    assert res.map.data.shape == (res.map.info.height, res.map.info.width)
    assert (res.map.data >= 0).any()  # the camera saw something in 2 s
    assert res.error is None


@pytest.mark.slow
def test_crashing_strategy_keeps_outputs_and_shows_the_users_traceback(tmp_path):
    """An exception in step ends the run with strategy_error, every output written, the
    user's file and line on stderr, exit code 1."""
    out = tmp_path / "out"
    proc = _cli(
        [
            "--world",
            "practice",
            "--strategy",
            f"{DATA / 'crashing.py'}:Crashes",
            "--time-limit",
            "20",
            "--quiet",
            "--out",
            str(out),
        ],
        tmp_path,
    )
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" in proc.stderr
    assert "crashing.py" in proc.stderr and "line 18" in proc.stderr
    assert "ZeroDivisionError: the user's own bug" in proc.stderr
    assert "loop.py" not in proc.stderr  # the run loop's frames are not the user's business
    summary = json.loads((out / "summary.json").read_text())
    assert summary["stop_reason"] == "strategy_error"
    assert summary["strategy_error"] == "ZeroDivisionError: the user's own bug"
    assert "crashing.py" in summary["strategy_traceback"]
    for name in ("map.pgm", "map.yaml", "map.png", "trajectory.csv", "coverage.csv"):
        assert (out / name).is_file(), name
    with open(out / "trajectory.csv", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 30 and rows[-1]["state"] == "error"


@pytest.mark.parametrize(
    ("strategy", "needle"),
    [
        ("no_such_file.py:X", "not found"),
        ("contract.py:NoContext", "cannot be constructed with a context"),
        ("no.such.module:X", "not found"),
        ("nonsense", "unknown strategy 'nonsense'"),
    ],
)
def test_cli_bad_strategies_are_one_line_exit_2(strategy, needle, tmp_path):
    """Bad strategy strings and broken contracts: one line, exit code 2."""
    proc = _cli(
        ["--world", "practice", "--strategy", strategy, "--time-limit", "2", "--quiet"],
        DATA,
    )
    _one_line(proc, needle)


@pytest.mark.parametrize(
    "strategy, needle",
    [
        ("contract.py:FailsToBuild", "KeyError: 'gain'"),
        ("contract.py:ReturnsTuple", "returned tuple, expected a tb_explore.Twist"),
    ],
)
def test_cli_a_constructor_that_raises_or_a_bad_command_is_a_strategy_error(
    strategy, needle, tmp_path
):
    """The strategy's own code failing once the run started (its constructor raising, step
    returning no Twist): strategy_error, every output, exit code 1."""
    out = tmp_path / "out"
    proc = _cli(
        ["--world", "practice", "--strategy", strategy, "--time-limit", "2", "--quiet"]
        + ["--out", str(out)],
        DATA,
    )
    assert proc.returncode == 1, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["stop_reason"] == "strategy_error"
    assert needle in summary["strategy_error"] and needle in proc.stderr


def test_cli_params_reach_the_strategy(tmp_path):
    """--param KEY=VALUE (YAML scalars) over the config file's strategy_params."""
    cfg = tmp_path / "c.yaml"
    cfg.write_text("strategy_params: {v: 0.05, label: from-file, keep: 3}\n")
    out = tmp_path / "out"
    proc = _cli(
        [
            "--world",
            "practice",
            "--strategy",
            f"{DATA / 'speeding.py'}:Speeder",
            "--config",
            str(cfg),
            "--param",
            "v=0.1",
            "--param",
            "flag=true",
            "--time-limit",
            "3",
            "--quiet",
            "--out",
            str(out),
        ],
        tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["strategy_params"] == {"v": 0.1, "label": "from-file", "keep": 3, "flag": True}


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--param", "novalue"], "'novalue' is not KEY=VALUE"),
        (["--seed", "-1"], "must be from 0 to 2**63 - 1"),
        (["--seed", "x"], "'x' is not an integer"),
    ],
)
def test_cli_bad_params_and_seeds(args, needle, tmp_path):
    """A malformed --param or an out-of-range seed is a one-line usage error."""
    proc = _cli(["--world", "practice", "--time-limit", "1", "--quiet", *args], tmp_path)
    _one_line(proc, needle)


def test_strategies_command_lists_builtins(tmp_path):
    """python -m tb_explore strategies names every built-in."""
    proc = _cli(["strategies"], tmp_path)
    assert proc.returncode == 0
    for name in BUILTIN:
        assert name in proc.stdout


def test_done_with_unreachable_frontiers_is_its_own_stop_reason():
    """A strategy done with frontiers left it cannot reach ends explored_unreachable_left,
    with their count and length in the summary; the map is final, so later marks hold."""

    class GivesUp:
        """Done at once, two frontiers left."""

        stop_reason = "explored_unreachable_left"

        def __init__(self, ctx: StrategyContext) -> None:
            self.done = False
            self.unreachable = [(1.0, 2.0, 0.4), (-1.0, 0.5, 0.25)]

        def step(self, obs: tb_explore.Observation) -> tb_explore.Twist:
            self.done = obs.stamp >= 1.0
            return tb_explore.Twist()

    s = tb_explore.run("practice", GivesUp, time_limit=5).summary
    assert s["stop_reason"] == "explored_unreachable_left"
    assert s["explored_time_s"] == pytest.approx(1.0)
    assert s["unreachable_frontiers"] == 2
    assert s["unreachable_frontier_length_m"] == pytest.approx(0.65)
    assert s["coverage_900s"] == s["coverage"]


# ------------------------------------------------------------------ helpers beside a file
HELPED = """
from tb_explore import Twist
import my_helpers


class Helped:
    def __init__(self, ctx):
        self.tag = my_helpers.TAG

    def step(self, obs):
        return Twist()
"""


def _helped_strategy(folder: Path, tag: str) -> Path:
    folder.mkdir()
    (folder / "my_strategy.py").write_text(HELPED)
    (folder / "my_helpers.py").write_text(f"TAG = {tag!r}\n")
    return folder / "my_strategy.py"


def test_a_strategy_file_imports_the_helpers_beside_it(tmp_path, monkeypatch):
    """``import my_helpers`` in my_strategy.py finds my_helpers.py in the same folder,
    whatever the working folder; two strategies' helpers of the same name stay apart, and
    neither sys.path nor sys.modules keeps them."""
    monkeypatch.chdir("/")
    path_before = list(sys.path)
    a = resolve_strategy(f"{_helped_strategy(tmp_path / 'a', 'from a')}:Helped")
    b = resolve_strategy(f"{_helped_strategy(tmp_path / 'b', 'from b')}:Helped")
    assert a(None).tag == "from a" and b(None).tag == "from b"
    assert sys.path == path_before
    assert "my_helpers" not in sys.modules


def test_a_helper_beside_a_strategy_does_not_replace_an_imported_module(tmp_path):
    """A module imported before under the helper's name is the same object after the load."""
    import types

    other = types.ModuleType("my_helpers")
    sys.modules["my_helpers"] = other
    try:
        cls = resolve_strategy(f"{_helped_strategy(tmp_path / 'c', 'beside')}:Helped")
        assert cls(None).tag == "beside"
        assert sys.modules["my_helpers"] is other
    finally:
        del sys.modules["my_helpers"]


def test_a_missing_helper_is_one_line(tmp_path):
    """A helper that is not there: the strategy fails to load in one line, naming it."""
    path = _helped_strategy(tmp_path / "d", "x")
    (tmp_path / "d" / "my_helpers.py").unlink()
    with pytest.raises(StrategyError, match="my_helpers") as exc:
        resolve_strategy(f"{path}:Helped")
    assert "\n" not in str(exc.value)


# ------------------------------------------------------------------ built-in names
IMPOSTOR = """
from tb_explore import Twist


class frontier:
    def __init__(self, ctx):
        pass

    def step(self, obs):
        return Twist()


class Named:
    name = "frontier"

    def __init__(self, ctx):
        pass

    def step(self, obs):
        return Twist()
"""


def test_user_code_is_never_labelled_as_a_builtin(tmp_path):
    """A user class named like a built-in is labelled with its file or module; a built-in
    named by its module path keeps its name; other user classes keep their class name."""
    (tmp_path / "my.py").write_text(IMPOSTOR)
    assert strategy_label(f"{tmp_path / 'my.py'}:frontier") == "my.py:frontier"
    assert strategy_label("my.py:frontier") == "my.py:frontier"
    assert strategy_label("pkg.mod:frontier") == "pkg.mod:frontier"
    assert strategy_label("pkg.mod:Random_Walk") == "pkg.mod:Random_Walk"
    assert strategy_label(BUILTIN["frontier"]) == "frontier"
    assert strategy_label(resolve_strategy("frontier")) == "frontier"
    cls = resolve_strategy(f"{tmp_path / 'my.py'}:frontier")
    assert strategy_label(cls) == "my.py:frontier"
    assert strategy_label("my.py:Named") == "Named"


def test_sweep_targets_never_judge_user_code_as_a_builtin():
    """targets: {strategy: frontier} judges the built-in only, not a user class called
    frontier or one whose name says frontier; a user strategy is still found by its own
    label or name."""
    from tb_explore.sweep.targets import names_strategy

    assert names_strategy("frontier", "frontier", "frontier")
    assert names_strategy("frontier", BUILTIN["frontier"], "frontier")
    assert not names_strategy("frontier", "/x/my.py:frontier", "frontier")
    assert not names_strategy("frontier", "/x/my.py:Named", "frontier")
    assert names_strategy("my.py:frontier", "/x/my.py:frontier", "frontier")
    assert names_strategy("Spinner", "/x/spin.py:Spinner", "spinner")
    assert names_strategy("spinner", "/x/spin.py:Spinner", "spinner")


def test_a_user_frontier_runs_under_its_file_label(tmp_path):
    """The run's summary names the user's frontier by its file, not as the built-in."""
    (tmp_path / "my.py").write_text(IMPOSTOR)
    res = tb_explore.run("maze", f"{tmp_path / 'my.py'}:frontier", time_limit=0.5)
    assert res.summary["strategy"] == "my.py:frontier"
