"""``worlds check``: what a loaded world holds, and its warnings, before any run."""

from __future__ import annotations

from pathlib import Path

from tb_explore.world.inspect import describe
from tb_explore.world.sdf import load_world
from tb_explore.worldgen.cli import main

DATA = Path(__file__).parent / "data"


def test_the_course_world_reports_its_shapes_robot_and_start():
    report = describe(load_world("practice"))
    assert report.robot is None and report.warnings == ()
    assert report.collision_shapes and report.obstacles >= 1
    assert report.extent is not None
    saved = describe(load_world(str(DATA / "missing_mesh.sdf"), model_path=[]))
    assert len(saved.warnings) == 1 and "statue.dae" in saved.warnings[0]


def test_a_mesh_that_cannot_be_read_is_named_and_counted(tmp_path):
    (tmp_path / "bad.stl").write_bytes(b"solid broken\n")
    (tmp_path / "w.sdf").write_text(
        "<sdf version='1.6'><world name='w'><model name='m'><static>1</static><link name='l'>"
        "<collision name='c'><geometry><mesh><uri>bad.stl</uri></mesh></geometry></collision>"
        "</link></model></world></sdf>"
    )
    report = describe(load_world(str(tmp_path / "w.sdf"), model_path=[]))
    assert report.collision_shapes == {"mesh": 1} and report.mesh_faces == 0
    assert any("bad.stl" in line for line in report.warnings)


def test_the_command_prints_the_report_and_strict_fails_on_warnings(capsys):
    assert main(["check", "practice"]) == 0
    out = capsys.readouterr().out
    assert "practice" in out and "warnings: 0" in out
    assert main(["check", str(DATA / "missing_mesh.sdf"), "--strict"]) == 2
    assert "statue.dae" in capsys.readouterr().out
    assert main(["check", "no_such_world.sdf"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not found" in err
