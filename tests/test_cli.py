"""Bad input on the command line: one line on stderr naming the problem, exit code 2."""

import subprocess
import sys
from pathlib import Path

import pytest

from tb_explore.cli import main


def _run(args, tmp_path):
    return subprocess.run(
        [sys.executable, "-m", "tb_explore", *args],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
    )


def _assert_one_line_error(proc, *needles):
    assert proc.returncode == 2, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]
    assert proc.stdout == ""


def test_missing_world_file(tmp_path):
    """A world that does not exist is named in a one-line error."""
    proc = _run(["--world", "no_such_world.sdf", "--quiet"], tmp_path)
    _assert_one_line_error(proc, "no_such_world")


def test_world_that_is_not_sdf(tmp_path):
    """A file that is not SDF is refused by name."""
    bad = tmp_path / "junk.sdf"
    bad.write_text("this is not xml at all <<<")
    proc = _run(["--world", str(bad), "--quiet"], tmp_path)
    _assert_one_line_error(proc, "junk.sdf")


def test_box_without_size(tmp_path):
    """A geometry without its size names the file and the element."""
    bad = tmp_path / "nosize.sdf"
    bad.write_text(
        "<sdf version='1.6'><world name='w'><model name='b'><static>1</static>"
        "<link name='l'><collision name='c'><geometry><box/></geometry></collision></link>"
        "</model></world></sdf>"
    )
    proc = _run(["--world", str(bad), "--quiet"], tmp_path)
    _assert_one_line_error(proc, "nosize.sdf", "size")


def test_unknown_config_key_suggests_the_right_one(tmp_path):
    """A misspelt config key is refused with the closest valid key."""
    cfg = tmp_path / "c.yaml"
    cfg.write_text("limits:\n  max_lineer: 0.2\n")
    proc = _run(["--world", "maze", "--config", str(cfg), "--quiet"], tmp_path)
    _assert_one_line_error(proc, "max_lineer", "max_linear")


def test_bad_config_value(tmp_path):
    """A config value of the wrong type is refused with its key."""
    cfg = tmp_path / "c.yaml"
    cfg.write_text("limits:\n  max_linear: fast\n")
    proc = _run(["--world", "maze", "--config", str(cfg), "--quiet"], tmp_path)
    _assert_one_line_error(proc, "limits.max_linear")


def test_start_inside_an_obstacle(tmp_path):
    """A start pose inside an obstacle is refused."""
    world = tmp_path / "box.sdf"
    world.write_text(
        "<sdf version='1.6'><world name='w'><model name='crate'><static>1</static>"
        "<pose>2 0 0.25 0 0 0</pose><link name='l'><collision name='c'><geometry><box>"
        "<size>1 1 0.5</size></box></geometry></collision></link></model></world></sdf>"
    )
    proc = _run(["--world", str(world), "--start", "2", "0", "0", "--quiet"], tmp_path)
    _assert_one_line_error(proc, "start")


@pytest.mark.parametrize(
    "args",
    [
        ["--world", "maze", "--strategy", "teleport"],
        ["--world", "maze", "--time-limit", "-5"],
        ["--world", "maze", "--start", "1", "nan", "0"],
        [],
    ],
)
def test_bad_arguments_are_one_line(args, capsys):
    """Malformed arguments give a one-line usage error and exit code 2."""
    try:
        code = main(args)
    except SystemExit as exc:  # argparse's usage errors
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "error" in err[0]


def test_unreadable_config_file(tmp_path):
    """A config path that does not exist is a one-line error."""
    proc = _run(["--world", "maze", "--config", str(Path(tmp_path) / "nope.yaml")], tmp_path)
    _assert_one_line_error(proc, "nope.yaml")


def test_output_folder_that_cannot_be_created(tmp_path):
    """An --out that is a file is refused before the run, in one line."""
    blocker = tmp_path / "taken"
    blocker.write_text("x")
    proc = _run(["--world", "maze", "--out", str(blocker / "run"), "--quiet"], tmp_path)
    _assert_one_line_error(proc, "taken")


def test_start_outside_the_world(tmp_path):
    """A start pose far outside the world's extent is refused."""
    proc = _run(["--world", "practice", "--start", "50", "50", "0", "--quiet"], tmp_path)
    _assert_one_line_error(proc, "outside the world")


DATA = Path(__file__).parent / "data"


def test_a_world_that_lost_geometry_says_so_and_strict_world_refuses_it(tmp_path):
    """A skipped mesh is in summary.json's world_warnings and on the result line;
    --strict-world turns it into the usual one-line error (exit 2)."""
    import json

    world = str(DATA / "missing_mesh.sdf")
    args = ["--world", world, "--time-limit", "2", "--start", "1", "1.4", "0", "--quiet"]
    proc = _run([*args, "--out", str(tmp_path / "run")], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "WARNING" in proc.stdout and "world_warnings" in proc.stdout
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert any("statue.dae" in line for line in summary["world_warnings"])
    assert summary["robot_model"] is None
    strict = _run([*args, "--strict-world", "--out", str(tmp_path / "strict")], tmp_path)
    _assert_one_line_error(strict, "strict world", "statue.dae")


def test_a_world_with_nothing_in_the_map_is_not_scored_silently(tmp_path):
    empty = tmp_path / "empty.sdf"
    empty.write_text(
        "<sdf version='1.6'><world name='w'><include><uri>model://ground_plane</uri>"
        "</include></world></sdf>"
    )
    proc = _run(["--world", str(empty), "--time-limit", "2", "--quiet", "--out", "o"], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "WARNING" in proc.stdout
    strict = _run(["--world", str(empty), "--strict-world", "--out", "s"], tmp_path)
    _assert_one_line_error(strict, "strict world", "no obstacle")
