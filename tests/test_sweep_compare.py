"""Comparison sweeps: turned starts per seed, the targets table and its verdicts, resume."""

from __future__ import annotations

import json
import math
import textwrap
from pathlib import Path

import pytest

from tb_explore.errors import ConfigError
from tb_explore.sweep.cli import main as sweep_main
from tb_explore.sweep.figures import RunFigures
from tb_explore.sweep.spec import load_sweep, parse_sweep
from tb_explore.sweep.targets import Targets, judge_world

REPO = Path(__file__).resolve().parents[1]


def _write(tmp_path: Path, text: str, name: str = "sweep.yaml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def test_yaw_step_turns_each_seed_and_keeps_run_ids(tmp_path: Path) -> None:
    """Seed k starts turned by k x yaw_step from the world's start; seed 0 keeps the world's
    own start (and its spec hash); run ids are those of the sweep without ``starts``."""
    head = "worlds: [{generate: {kind: open, count: 1, seed: 2}}]\nseeds: [0, 2]\ntime_limit: 20\n"
    plain = _write(tmp_path, head, "a.yaml")
    turned = _write(
        tmp_path,
        head + "starts: {yaw_step: 25}\ntargets: {min_coverage_end: 0.9}\nreport: {title: T}\n",
        "b.yaml",
    )
    a = load_sweep(plain, tmp_path / "a")
    b = load_sweep(turned, tmp_path / "b")
    assert [r.run_id for r in a.runs] == [r.run_id for r in b.runs]
    assert b.runs[0].job.start is None and b.runs[0].spec_hash == a.runs[0].spec_hash
    from tb_explore.world.sdf import load_world

    s0 = load_world(b.runs[1].job.world).start
    assert s0 is not None and s0.theta != 0.0  # a generated world names its start
    x, y, yaw = b.runs[1].job.start
    assert (x, y) == (s0.x, s0.y)
    assert yaw == pytest.approx(s0.theta + math.radians(50.0), abs=1e-12)
    assert b.runs[1].spec_hash != a.runs[1].spec_hash  # a turned start is another run


@pytest.mark.parametrize(
    "text, needle",
    [
        ("starts: {yaw: 3}\n", "yaw_step"),
        ("starts: {yaw_step: fast}\n", "yaw_step"),
        ("targets: {min_coverage: 0.9}\n", "min_coverage"),
        ("targets: {max_false_free: -1}\n", "max_false_free"),
        ("targets: {beats: 3}\n", "beats"),
        ("report: {file: out.txt}\n", "report.file"),
        ("report: {name: x}\n", "name"),
    ],
)
def test_bad_comparison_keys_are_one_line_errors(tmp_path: Path, text: str, needle: str) -> None:
    """Bad starts, targets and report keys are refused before any run, naming the key."""
    with pytest.raises(ConfigError, match=needle) as exc:
        parse_sweep(_write(tmp_path, "worlds: [maze]\n" + text))
    assert "\n" not in str(exc.value)


def _run(strategy: str, seed: int, **kw: object) -> RunFigures:
    base = dict(
        world="w",
        strategy=strategy,
        group=strategy,
        seed=seed,
        time_limit=900.0,
        marks={60.0: 0.5, 180.0: 0.8, 300.0: 0.96},
        coverage_end=0.99,
        final=0.99,
        t90=200.0,
        t95=250.0,
        key=9,
        key_total=10,
        low=0,
        low_total=0,
        bumps=0,
        stop="explored",
        explored_time=400.0,
        false_free=0.002,
        max_v=0.25,
        max_w=0.5,
        max_v_free=0.25,
        max_w_free=0.5,
        max_v_near=0.1,
        distance=50.0,
        wall=60.0,
    )
    base.update(kw)
    return RunFigures(**base)  # type: ignore[arg-type]


TARGETS = Targets(
    strategy="frontier",
    min_coverage_300s=0.95,
    min_coverage_end=0.98,
    min_key_share=0.90,
    max_linear_speed=0.255,
    max_angular_speed=0.534,
    max_linear_speed_near=0.102,
    max_false_free=0.01,
    beats="random-walk",
)


def test_targets_verdicts_on_known_figures() -> None:
    """The worst seed decides each target; limits are inclusive except false-free."""
    good = _run("frontier", 0)
    worst = _run(
        "frontier",
        1,
        marks={60.0: 0.5, 180.0: 0.8, 300.0: 0.949},
        final=0.98,
        key=8,
        max_v_free=0.256,
        max_v=0.61,
        max_w_free=0.534,
        max_v_near=0.103,
        false_free=0.01,
    )
    rival = [_run("random-walk", 0, marks={60.0: 0.3, 180.0: 0.8, 300.0: 0.9}, final=0.99)]
    cells = {c.column: c.cell() for c in judge_world(TARGETS, [good, worst], rival)}
    assert cells["min cov 300 s"] == "94.9 no"
    assert cells["min final cov"] == "98.0 yes"
    assert cells["key found"] == "17/20 no"  # 85 % < 90 %
    assert cells["explored runs"] == "2/2"
    assert cells["max v"] == "0.256 no (0.610); near 0.103 no"
    assert cells["max w"] == "0.534 yes"
    assert cells["max false-free [%]"] == "1.00 no"  # must stay below 1 %
    # 60 s: 50.0 vs 30.0 better; 180 s equal; 300 s 95.5 vs 90.0; end 98.5 vs 99.0: worse
    assert cells["beats random-walk"].startswith("no (60 s: 50.0 vs 30.0")
    better = judge_world(TARGETS, [good], rival)[-1].cell()
    assert better.startswith("yes (") and "end: 99.0 vs 99.0" in better


def test_targets_without_limits_show_figures_only() -> None:
    """A column whose target is not set shows its figure without yes/no."""
    cells = [c.cell() for c in judge_world(Targets(), [_run("frontier", 0)])]
    assert cells[:2] == ["96.0", "99.0"] and not any("yes" in c or "no" in c for c in cells)


def test_comparison_sweep_turns_starts_reports_targets_and_resumes(tmp_path: Path) -> None:
    """Two 20 s runs: seed 1 starts turned by 90 deg, the report (at the sweep file's
    report.file) has the targets table, and a rerun reuses both runs."""
    path = _write(
        tmp_path,
        """
        worlds: [{generate: {kind: open, count: 1, seed: 2}}]
        seeds: [0, 1]
        strategies: [frontier]
        time_limit: 20
        starts: {yaw_step: 90}
        targets: {strategy: frontier, min_coverage_end: 0.5, max_false_free: 0.01}
        report: {file: docs/cmp.md, title: "A comparison"}
        """,
    )
    out = tmp_path / "out"
    args = [str(path), "--workers", "1", "--out", str(out), "--quiet"]
    assert sweep_main(args) == 0
    runs = sorted((out / "runs").iterdir())
    summaries = [json.loads((r / "summary.json").read_text()) for r in runs]
    from tb_explore.world.sdf import load_world

    s0 = load_world(str(next((out / "worlds").glob("*.sdf")))).start
    assert summaries[0]["start"] == pytest.approx([s0.x, s0.y, s0.theta])
    assert summaries[1]["start"] == pytest.approx([s0.x, s0.y, s0.theta + math.pi / 2])
    report = (tmp_path / "docs" / "cmp.md").read_text()
    assert report.startswith("# A comparison\n")
    assert "Generated by `python -m tb_explore sweep " in report
    assert "## frontier against the targets" in report
    table = report.split("## frontier against the targets")[1].split("## Every run")[0]
    row = next(line for line in table.splitlines() if line.startswith("| open_"))
    assert row.count(" yes") + row.count(" no") == 2  # two targets set, two verdicts
    assert (tmp_path / "docs" / "cmp_coverage_by_world.png").stat().st_size > 0
    before = [(r / "summary.json").stat().st_mtime_ns for r in runs]
    assert sweep_main(args) == 0
    assert [(r / "summary.json").stat().st_mtime_ns for r in runs] == before


@pytest.mark.parametrize("name", ["comparison.yaml", "comparison_generated.yaml"])
def test_docs_comparison_sweeps_parse(name: str) -> None:
    """The sweep files that regenerate docs/comparison*.md are valid and name their pages."""
    plan = parse_sweep(REPO / "docs" / name)
    assert plan.report_file == str(REPO / "docs" / name.replace(".yaml", ".md"))
    assert plan.targets is not None and plan.targets.beats == "random-walk"
    assert plan.strategies == ("random-walk", "frontier")
