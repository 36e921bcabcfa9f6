"""Floor-plan worlds: a map_server map (yaml + PGM/PNG) extruded into static wall boxes."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import tb_explore
from tb_explore.config import Config, load_config
from tb_explore.core.mapserver import MapFileError, read_map
from tb_explore.errors import ConfigError, StartPoseError, WorldError
from tb_explore.world import floorplan
from tb_explore.world.floorplan import load_floorplan, sealed_walls, wall_rectangles
from tb_explore.world.loader import is_floorplan, load
from tb_explore.world.truth import ground_truth, reachable_free

RES = 0.05  # [m/cell]
TB3_MAP = Path.home() / ".cache/tb_explore/test_worlds/tb3/turtlebot3_navigation2/map/map.yaml"
OCC, FREE, UNK = 100, 0, -1


def two_rooms() -> np.ndarray:
    """Map values [row from the bottom, col]: two rooms (3.0 x 2.0 m inside) behind a
    two-cell outer wall, a one-cell dividing wall with a 0.6 m door, a 0.15 m square pillar
    and a one-cell chair leg in the left room; unknown all round the building."""
    v = np.full((50, 70), UNK, np.int8)
    v[3:47, 3:67] = OCC  # outer wall, 2 cells thick: inside rows 5..44, cols 5..64
    v[5:45, 5:65] = FREE
    v[5:45, 35] = OCC  # dividing wall
    v[20:32, 35] = FREE  # the door
    v[10:13, 12:15] = OCC  # pillar
    v[38, 25] = OCC  # chair leg
    return v


def pixels_of(values: np.ndarray, negate: bool) -> np.ndarray:
    """Image rows top to bottom, map_saver's grey levels (inverted for ``negate: 1``)."""
    pix = np.full(values.shape, 205, np.uint8)
    pix[values == FREE] = 254
    pix[values == OCC] = 0
    pix = np.flipud(pix)
    return 255 - pix if negate else pix


def write_plan(
    folder: Path,
    values: np.ndarray | None = None,
    *,
    negate: bool = False,
    origin: tuple[float, float, float] = (-1.0, -0.5, 0.0),
    image: str = "plan.pgm",
    pixels: np.ndarray | None = None,
    extra: str = "",
) -> Path:
    """Write a map yaml and its image (PGM by hand, anything else through Pillow)."""
    folder.mkdir(parents=True, exist_ok=True)
    if pixels is None:
        pixels = pixels_of(two_rooms() if values is None else values, negate)
    if image.endswith(".pgm"):
        h, w = pixels.shape
        (folder / image).write_bytes(f"P5\n{w} {h}\n255\n".encode() + pixels.tobytes())
    else:
        Image.fromarray(pixels).save(folder / image)
    yml = folder / "plan.yaml"
    yml.write_text(
        f"image: {image}\nresolution: {RES}\norigin: [{origin[0]}, {origin[1]}, {origin[2]}]\n"
        f"negate: {int(negate)}\noccupied_thresh: 0.65\nfree_thresh: 0.196\n{extra}",
        encoding="utf-8",
    )
    return yml


def expected_on_truth(gt, walls: np.ndarray, origin: tuple[float, float, float]) -> np.ndarray:
    """The wall mask (padded map grid, lower-left cell at ``origin`` less one cell) sampled at
    the truth grid's cell centres, and a mask of centres too close to a cell edge to judge."""
    ox, oy, yaw = origin
    xs, ys = gt.cell_centers()
    dx, dy = xs - ox, ys - oy
    u = (math.cos(yaw) * dx + math.sin(yaw) * dy) / RES + 1.0  # [cells] in the padded grid
    v = (-math.sin(yaw) * dx + math.cos(yaw) * dy) / RES + 1.0
    col, row = np.floor(u).astype(int), np.floor(v).astype(int)
    inside = (row >= 0) & (row < walls.shape[0]) & (col >= 0) & (col < walls.shape[1])
    out = np.zeros(gt.shape, bool)
    out[inside] = walls[row[inside], col[inside]]
    edge = lambda t: np.abs(t - np.round(t)) < 1e-6  # noqa: E731
    return out, edge(u) | edge(v)


@pytest.mark.parametrize(
    ("negate", "image", "origin"),
    [
        (False, "plan.pgm", (-1.0, -0.5, 0.0)),
        (True, "plan.pgm", (-1.0, -0.5, 0.0)),
        (False, "plan.png", (-1.0, -0.5, 0.0)),
        (True, "plan.png", (0.37, -1.21, 0.5)),
        (False, "plan.pgm", (-2.0, 1.0, -2.2)),
    ],
)
def test_boxes_cover_exactly_the_wall_cells(
    tmp_path: Path, negate: bool, image: str, origin: tuple[float, float, float]
) -> None:
    """The rasterised ground truth of the loaded world is wall exactly where the map is (the
    origin's yaw turning the plan), for negate 0 and 1, PGM and PNG."""
    yml = write_plan(tmp_path, negate=negate, origin=origin, image=image)
    world = load_floorplan(yml)
    values = two_rooms()
    walls = sealed_walls(values)
    gt = ground_truth(world, resolution=RES)
    want, unsure = expected_on_truth(gt, walls, origin)
    assert want.sum() > 400  # the comparison sees the whole building (454 wall cells)
    judge = ~unsure
    assert not (judge & want & ~gt.occupied).any()  # no wall cell missing
    # a truth cell beyond the map's walls may only be one that a one-cell-thin box's centre
    # line crosses (the truth's rule for thin shapes): its centre lies outside every box
    # but within a cell of one
    xs, ys = gt.cell_centers()
    footprints = [f for o in gt.obstacles for f in o.footprints]
    for r, c in zip(*np.nonzero(judge & gt.occupied & ~want), strict=True):
        near = min(f.distance(xs[r, c], ys[r, c]) for f in footprints)
        assert 0.0 < near < RES
    if origin[2] == 0.0:  # axis-aligned: every truth cell is judged, the union is exact
        assert judge.all()
        assert np.array_equal(gt.occupied, want)
        assert gt.occupied.sum() == np.count_nonzero(values == OCC)


def test_walls_are_merged_into_few_boxes_one_model_per_component(tmp_path: Path) -> None:
    """Each 8-connected wall component is one static model, the largest first; the boxes
    are few (the outline, not the area), disjoint and sit on the floor."""
    world = load_floorplan(write_plan(tmp_path))
    assert world.start is None
    assert world.models[0].is_ground
    names = [m.name for m in world.obstacles]
    assert names == ["walls_0", "walls_1", "walls_2"]  # building, pillar, chair leg
    sizes = [len(m.links) for m in world.obstacles]
    assert sizes[1:] == [1, 1]  # a square pillar and a leg are one box each
    assert sizes[0] <= 10  # outer wall ring, dividing wall either side of the door
    for model in world.obstacles:
        assert model.static
        for link in model.links:
            (box,) = link.collisions
            assert link.visuals == (box,)
            assert box.kind == "box" and box.size[2] == pytest.approx(1.0)
            assert box.pose.position[2] == pytest.approx(0.5)
    rects = wall_rectangles(sealed_walls(two_rooms()))
    cover = np.zeros((52, 72), int)
    for r0, r1, c0, c1 in rects:
        cover[r0:r1, c0:c1] += 1
    assert cover.max() == 1 and np.array_equal(cover == 1, sealed_walls(two_rooms()))


def test_components_beyond_the_model_cap_share_the_last_model(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """With room for two models, the pillar and the chair leg share the second."""
    monkeypatch.setattr(floorplan, "MAX_MODELS", 2)
    world = load_floorplan(write_plan(tmp_path))
    assert [m.name for m in world.obstacles] == ["walls_0", "walls_1_and_smaller"]
    assert len(world.obstacles[1].links) == 2


def test_building_sized_map_stays_a_few_hundred_boxes() -> None:
    """A 1000 x 1000 cell building (50 m, a 10 x 10 grid of rooms with doors, 3-cell walls,
    a pillar per room) is a few hundred boxes, not a body per cell."""
    v = np.full((1000, 1000), FREE, np.int8)
    for k in range(0, 1000, 100):  # wall lines, 3 cells thick, and the outline
        v[k : k + 3, :] = OCC
        v[:, k : k + 3] = OCC
    v[-3:, :] = OCC
    v[:, -3:] = OCC
    for k in range(100, 1000, 100):  # a 1 m door in every room's side of an inner wall
        for m in range(40, 1000, 100):
            v[k : k + 3, m : m + 20] = FREE
            v[m : m + 20, k : k + 3] = FREE
    for a in range(60, 1000, 100):  # a 0.3 m pillar in every room
        for b in range(20, 1000, 100):
            v[a : a + 6, b : b + 6] = OCC
    walls = sealed_walls(v)
    rects = wall_rectangles(walls)
    assert np.count_nonzero(walls) > 50_000
    assert len(rects) < 600
    pad = np.pad(walls, 1)
    perimeter = np.count_nonzero(pad[1:] != pad[:-1]) + np.count_nonzero(pad[:, 1:] != pad[:, :-1])
    assert len(rects) < perimeter / 20


def test_unknown_edges_of_the_floor_are_sealed(tmp_path: Path) -> None:
    """A gap of unknown cells in the outer wall becomes wall (the robot cannot leave the
    mapped floor); unknown cells away from the floor stay open; the free region reachable
    in the truth is the map's free region."""
    v = two_rooms()
    v[3:5, 50:56] = UNK  # a hole in the outer wall, and the outside beyond it
    walls = sealed_walls(v)
    assert walls[1 + 5 - 1, 1 + 50 : 1 + 56].all()  # the row below the floor: sealed
    assert not walls[1 + 3, 1 + 50 : 1 + 56].any()  # two cells out: still open
    world = load_floorplan(write_plan(tmp_path, v))
    gt = ground_truth(world, resolution=RES)
    region = reachable_free(gt, 0.0, 1.0)  # the left room, and the right one by the door
    assert region.sum() == np.count_nonzero(v == FREE)
    assert world.warnings == ()


def test_a_run_on_a_floor_plan(tmp_path: Path) -> None:
    """A short frontier run from a given start explores the plan and scores its walls."""
    yml = write_plan(tmp_path)
    result = tb_explore.run(yml, "frontier", time_limit=10, start=(-0.2, 0.5, 0.0))
    s = result.summary
    assert s["stop_reason"] == "time_limit"
    assert s["world"] == "plan"
    assert s["world_warnings"] == []
    assert s["key_obstacles_total"] == 3
    assert 0.15 < s["coverage"] <= 1.0
    assert s["false_free"] < 0.01
    assert s["bumper_events"] == 0


def test_the_origin_in_a_wall_is_refused(tmp_path: Path) -> None:
    """A map has no start: a run without one starts at the origin, here inside the pillar,
    and is refused in one line."""
    yml = write_plan(tmp_path, origin=(-0.65, -0.55, 0.0))  # pillar centre at (0.0, 0.025)
    with pytest.raises(StartPoseError, match="walls_1") as err:
        tb_explore.run(yml, "frontier", time_limit=1)
    assert "\n" not in str(err.value)


def test_wall_height_from_argument_and_config(tmp_path: Path) -> None:
    """``world.floorplan_wall_height`` is a bounded config key; load() passes it through."""
    yml = write_plan(tmp_path)
    assert is_floorplan(yml) and is_floorplan("x.YML") and not is_floorplan("maze")
    low = load(yml, wall_height=0.3)
    box = low.obstacles[0].links[0].collisions[0]
    assert box.size[2] == pytest.approx(0.3) and box.pose.position[2] == pytest.approx(0.15)
    assert load(yml).obstacles[0].links[0].collisions[0].size[2] == pytest.approx(
        Config().world.floorplan_wall_height
    )
    cfg_file = tmp_path / "c.yaml"
    cfg_file.write_text("world:\n  floorplan_wall_height: 2.5\n", encoding="utf-8")
    assert load_config(cfg_file).world.floorplan_wall_height == 2.5
    cfg_file.write_text("world:\n  floorplan_wall_height: 0\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="floorplan_wall_height"):
        load_config(cfg_file)
    with pytest.raises(WorldError, match="wall height"):
        load_floorplan(yml, wall_height=-1.0)
    assert load("maze").name == "maze"  # anything else still loads as SDF


def test_modes_scale_and_raw_and_alpha(tmp_path: Path) -> None:
    """``mode: scale`` ramps between the thresholds and reads transparent pixels as unknown;
    ``mode: raw`` takes the grey level itself (0..100, else unknown); trinary averages the
    alpha channel in."""
    grey = np.array([[0, 100, 128, 254, 254]], np.uint8)
    rgba = np.zeros((1, 5, 4), np.uint8)
    rgba[..., :3] = grey[..., None]
    rgba[..., 3] = 255
    rgba[0, 4, 3] = 0  # a transparent white pixel
    write_plan(tmp_path, pixels=rgba, image="m.png", extra="mode: scale\n")
    scale = read_map(tmp_path / "plan.yaml", read_image=floorplan._read_image).classes[0]
    p = 1.0 - grey[0].astype(float) / 255.0
    ramp = np.rint((p - 0.196) / (0.65 - 0.196) * 100.0).astype(int)
    assert 0 < ramp[2] < ramp[1] < 100
    assert scale.tolist() == [100, ramp[1], ramp[2], 0, -1]
    write_plan(tmp_path, pixels=grey, image="m.pgm", extra="mode: raw\n")
    raw = read_map(tmp_path / "plan.yaml").classes[0]
    assert raw.tolist() == [0, 100, -1, -1, -1]
    write_plan(tmp_path, pixels=rgba, image="m.png")  # trinary: alpha 0 greys the white
    trinary = read_map(tmp_path / "plan.yaml", read_image=floorplan._read_image).classes[0]
    assert trinary.tolist() == [100, -1, -1, 0, -1]


@pytest.mark.parametrize(
    ("setup", "needle"),
    [
        (lambda d: d / "none.yaml", "cannot be read"),
        (lambda d: _yaml(d, "image: [unclosed\n"), "not valid YAML"),
        (lambda d: _yaml(d, "- 1\n- 2\n"), "not a mapping"),
        (lambda d: _yaml(d, "resolution: 0.05\norigin: [0, 0, 0]\n"), "has no 'image'"),
        (lambda d: _yaml(d, "image: gone.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n"), "gone"),
        (lambda d: _plan(d, "resolution: abc"), "resolution must be a number"),
        (lambda d: _plan(d, "resolution: -0.05"), "resolution must be positive"),
        (lambda d: _plan(d, "resolution: 0"), "resolution must be positive"),
        (lambda d: _plan(d, "origin: [1, 2, x]"), "origin must be"),
        (lambda d: _plan(d, "negate: 2"), "negate must be 0 or 1"),
        (lambda d: _plan(d, "occupied_thresh: 0.1"), "thresholds must satisfy"),
        (lambda d: _plan(d, "mode: fancy"), "mode must be one of"),
        (lambda d: _image(d, b"this is not an image\n"), "not an image"),
        (lambda d: _image(d, b"P5\n10 10\n255\n\x00\x00"), "truncated"),
    ],
)
def test_bad_input_is_one_line_world_error(tmp_path: Path, setup, needle: str) -> None:
    """Every malformed map is a one-line WorldError naming the file."""
    path = setup(tmp_path)
    with pytest.raises(WorldError) as err:
        load(path)
    msg = str(err.value)
    assert "\n" not in msg and needle in msg
    assert str(tmp_path) in msg


@pytest.mark.parametrize("image", ["plan.pgm", "plan.png"])
def test_image_beyond_the_pixel_limit_is_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, image: str
) -> None:
    """An image with more pixels than MAX_PIXELS is refused in one line (a PNG before it is
    decoded)."""
    monkeypatch.setattr(floorplan, "MAX_PIXELS", 1000)
    yml = write_plan(tmp_path, image=image)
    with pytest.raises(WorldError, match=r"70 x 50 pixels, beyond the limit of 1,000") as err:
        load(yml)
    assert image in str(err.value)


def test_too_many_boxes_is_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A map whose walls would make more than MAX_BOXES bodies is refused in one line."""
    monkeypatch.setattr(floorplan, "MAX_BOXES", 3)
    with pytest.raises(WorldError, match="boxes, beyond the limit of 3"):
        load(write_plan(tmp_path))


def test_map_without_floor_warns(tmp_path: Path) -> None:
    """An all-unknown map loads as an empty world with one warning."""
    world = load_floorplan(write_plan(tmp_path, np.full((10, 10), UNK, np.int8)))
    assert world.obstacles == ()
    assert len(world.warnings) == 1 and "no free cells" in world.warnings[0]


def test_mapserver_errors_stay_mapfile_errors(tmp_path: Path) -> None:
    """The core reader itself raises its own one-line MapFileError (replay relies on it)."""
    with pytest.raises(MapFileError, match="resolution must be positive"):
        read_map(_plan(tmp_path, "resolution: 0"))


@pytest.mark.slow
@pytest.mark.skipif(not TB3_MAP.is_file(), reason="TurtleBot3 map not downloaded")
def test_turtlebot3_published_map() -> None:
    """The published map of the TurtleBot3 world (0.05 m, 384 x 384): its outer wall and its
    nine pillars are ten models of a few hundred boxes; frontier explores it from the
    launch files' spawn pose."""
    world = load_floorplan(TB3_MAP)
    boxes = sum(len(m.links) for m in world.obstacles)
    assert len(world.obstacles) == 10
    assert 100 < boxes < 400
    result = tb_explore.run(TB3_MAP, "frontier", time_limit=60, start=(-2.0, -0.5, 0.0))
    s = result.summary
    assert s["stop_reason"] in ("time_limit", "explored")
    assert s["coverage"] > 0.8
    assert s["key_obstacles_found"] >= 9 and s["key_obstacles_total"] == 10
    assert s["false_free"] < 0.01
    assert s["world_warnings"] == []


def _yaml(folder: Path, text: str) -> Path:
    path = folder / "m.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def _plan(folder: Path, line: str) -> Path:
    """A good plan with one yaml line replaced (or added)."""
    yml = write_plan(folder)
    key = line.split(":")[0]
    lines = [ln for ln in yml.read_text().splitlines() if not ln.startswith(key + ":")]
    lines.append(line)
    yml.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return yml


def _image(folder: Path, data: bytes) -> Path:
    (folder / "bad.pgm").write_bytes(data)
    return _yaml(folder, "image: bad.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
