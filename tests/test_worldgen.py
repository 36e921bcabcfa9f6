"""Generated worlds: valid SDF the loader reads back, a free start, reproducible from the seed;
narrow arenas' doors as recorded; the generator's CLI refuses bad input in one line."""

import os
import re

import pytest

from tb_explore.cli import main as cli_main
from tb_explore.world.sdf import load_world
from tb_explore.world.truth import footprint_hits, ground_truth, reachable_free
from tb_explore.worldgen.generate import (
    KINDS,
    MAX_COUNT,
    NARROW_DOORS,
    generate,
    generate_world,
    write_worlds,
)


@pytest.mark.parametrize("kind", KINDS)
def test_generated_world_loads_with_free_start(kind, tmp_path):
    """Each kind loads, keeps its start pose, has a low obstacle and room around the start."""
    for path in write_worlds(kind, 3, seed=5, out_dir=tmp_path):
        world = load_world(str(path))
        assert world.start is not None
        assert not any(m.name == "mobile_base" for m in world.models)
        assert footprint_hits(ground_truth(world), world.start.x, world.start.y, 0.3) == []
        truth = ground_truth(world)
        assert any(not o.tall for o in truth.obstacles)
        assert sum(o.tall for o in truth.obstacles) >= 5
        region = reachable_free(truth, world.start.x, world.start.y)
        # the robot's region is most of the 6 x 6 m arena's free floor, not a pocket
        assert region.sum() * truth.resolution**2 > 15.0


@pytest.mark.parametrize("kind", KINDS)
def test_generation_is_reproducible(kind):
    """The same kind, seed and index give the same file; another seed gives another world."""
    assert generate_world(kind, 3, 1) == generate_world(kind, 3, 1)
    assert generate_world(kind, 3, 1)[1] != generate_world(kind, 4, 1)[1]


def test_unknown_kind_is_refused():
    """An unknown kind names the valid ones."""
    with pytest.raises(ValueError, match="rooms"):
        generate_world("castle", 0)


@pytest.mark.parametrize("seed", [-1, -(2**40), 2**32, 10**30])
def test_any_integer_seed_works(seed):
    """Negative and huge seeds give worlds, each its own (no stream shared with seed 1)."""
    world = generate("narrow", seed)
    assert world.name == f"narrow_{seed}_000"
    assert world.text != generate("narrow", 1).text
    assert world.text != generate("narrow", seed, 1).text


def _gap_is(truth, door, width):
    """A disc a hair narrower than the door fits at its centre; one a hair wider hits
    exactly the two jambs' wall pieces."""
    inside = footprint_hits(truth, door.x, door.y, width / 2 - 0.002)
    touching = footprint_hits(truth, door.x, door.y, width / 2 + 0.002)
    return inside == [] and sorted(touching) == [f"{door.wall}_0", f"{door.wall}_1"]


@pytest.mark.parametrize("seed", range(6))
def test_narrow_doors_are_what_the_comment_says(seed, tmp_path):
    """Every narrow arena has three doors of 0.40-0.60 m, each as wide as recorded (in the
    returned doors and the file's comment), and rooms reachable only through them: no disc
    wider than the widest door gets out of the start's room, a narrower one reaches all."""
    world = generate("narrow", seed)
    assert len(world.doors) == 3
    comment = re.findall(r"(room_\w) (\d\.\d+) m at \((-?\d\.\d+), (-?\d\.\d+)\)", world.text)
    assert [(d.wall, f"{d.width:.3f}") for d in world.doors] == [(c[0], c[1]) for c in comment]
    path = tmp_path / "w.sdf"
    path.write_text(world.text)
    truth = ground_truth(load_world(str(path)))
    for door in world.doors:
        assert NARROW_DOORS[0] <= door.width <= NARROW_DOORS[1]
        assert _gap_is(truth, door, door.width)
    x, y = world.start.x, world.start.y
    everything = reachable_free(truth, x, y).sum()
    widest = max(d.width for d in world.doors)
    # the truth grid's cells are 5 cm: a disc this big cannot pass a door at most `widest`
    one_room = reachable_free(truth, x, y, clearance=widest / 2 + 0.05).sum()
    all_rooms = reachable_free(truth, x, y, clearance=0.15).sum()
    assert one_room < 0.6 * everything
    assert all_rooms > 1.5 * one_room  # (a 0.15 m band along every wall is lost)


@pytest.mark.parametrize("kind", ["narrow", "rooms"])
def test_door_width_option_sets_every_door(kind, tmp_path):
    """``door_width`` gives every door that clear width, and names the file after it."""
    world = generate(kind, 2, door_width=0.42)
    assert world.name == f"{kind}_d420_2_000"
    assert world.doors and all(abs(d.width - 0.42) < 1e-9 for d in world.doors)
    path = tmp_path / "w.sdf"
    path.write_text(world.text)
    truth = ground_truth(load_world(str(path)))
    assert all(_gap_is(truth, d, 0.42) for d in world.doors)
    assert "door_width=0.42" in world.text


@pytest.mark.parametrize("seed", [4242, *range(8)])
def test_rooms_doors_are_never_cut_by_a_crossing_wall(seed, tmp_path):
    """A rooms world's walls across each half never meet the middle wall's doorway, so
    every door is as wide as recorded (seed 4242 once drew one across it: 0.34 m clear of
    0.41)."""
    for index in range(3):
        world = generate("rooms", seed, index, door_width=0.41)
        path = tmp_path / f"w{index}.sdf"
        path.write_text(world.text)
        truth = ground_truth(load_world(str(path)))
        assert all(_gap_is(truth, d, 0.41) for d in world.doors), world.name


def _run(capsys, *argv):
    try:
        code = cli_main(["worlds", "generate", *argv])
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_writes_narrow_worlds_with_door_width(tmp_path, capsys):
    """``worlds generate --kind narrow --door-width 0.42`` writes the worlds it names."""
    code, out, err = _run(
        capsys, "--kind", "narrow", "--door-width", "0.42", "--count", "2", "--seed", "-1",
        "--out", str(tmp_path),
    )  # fmt: skip
    assert code == 0, err
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["narrow_d420_-1_000.sdf", "narrow_d420_-1_001.sdf"]
    assert out.split() == [str(tmp_path / n) for n in names]


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--kind", "open", "--door-width", "0.5"], "door width applies to rooms and narrow"),
        (["--kind", "narrow", "--door-width", "0.01"], "door width must lie in"),
        (["--kind", "narrow", "--door-width", "inf"], "not a finite number"),
        (["--kind", "narrow", "--count", "0"], "count must lie in"),
        (["--kind", "narrow", "--count", str(MAX_COUNT + 1)], "count must lie in"),
        (["--kind", "narrow", "--seed", "x"], "invalid int value"),
    ],
)
def test_cli_refuses_bad_arguments_in_one_line(tmp_path, capsys, argv, message):
    """Bad arguments: one line on stderr, exit 2, nothing written."""
    code, _, err = _run(capsys, *argv, "--out", str(tmp_path / "w"))
    assert code == 2
    assert message in err and err.count("\n") == 1
    assert not (tmp_path / "w").exists() or not any((tmp_path / "w").iterdir())


def test_cli_refuses_out_that_is_a_file(tmp_path, capsys):
    """``--out`` naming an existing file, or a folder below one: one line, exit 2."""
    f = tmp_path / "f"
    f.write_text("keep")
    for out in (f, f / "sub"):
        code, _, err = _run(capsys, "--kind", "maze", "--out", str(out))
        assert code == 2 and err.count("\n") == 1 and str(out) in err
    assert f.read_text() == "keep"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_cli_refuses_read_only_out(tmp_path, capsys):
    """A read-only ``--out`` folder: one line, exit 2."""
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        code, _, err = _run(capsys, "--kind", "maze", "--out", str(ro))
    finally:
        ro.chmod(0o700)
    assert code == 2 and "cannot write into" in err and err.count("\n") == 1


def test_cli_refuses_unwritable_out(tmp_path, capsys, monkeypatch):
    """A folder that refuses files (as a read-only one does, even for root): one line,
    exit 2, before any world is generated."""
    import tempfile

    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(tempfile, "NamedTemporaryFile", refuse)
    code, _, err = _run(capsys, "--kind", "maze", "--out", str(tmp_path))
    assert code == 2 and "Permission denied" in err and err.count("\n") == 1
    assert list(tmp_path.iterdir()) == []
