"""The depth obstacle layer: the lower rows rendered, projected and marked in the map."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from conftest import arena_world, box_model

from tb_explore.config import Config, DepthLayerConfig, config_from_dict
from tb_explore.core.depth import decimated_info, scan_rows
from tb_explore.core.depth_points import camera_pose, project_depth, seen_through
from tb_explore.core.geometry import pose2d_compose
from tb_explore.core.grid import OccupancyMapper
from tb_explore.errors import ConfigError
from tb_explore.msgs import Pose2D, Twist
from tb_explore.sim.camera import camera_info, mount_rotation
from tb_explore.sim.culling import Shortcuts
from tb_explore.sim.depth_source import lower_rows
from tb_explore.sim.pybullet_gateway import pybullet
from tb_explore.sim.simulation import Simulation
from tb_explore.trial.loop import run_contest
from tb_explore.trial.outputs import summary_dict
from tb_explore.viz.plots import map_figure
from tb_explore.world.sdf import load_world

ON = Config(depth_layer=DepthLayerConfig(enabled=True))
OFF = Config(depth_layer=DepthLayerConfig(enabled=False))
LAYER = ON.depth_layer
BOX_HEIGHT = 0.1  # [m]
BOX_DEPTH = 0.2  # [m] along x
BOX_WIDTH = 0.6  # [m] along y


def _camera(sim: Simulation, base: Pose2D, pitch: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The camera's world pose for a base pose (the mount's tilt plus ``pitch`` [rad])."""
    cam = pose2d_compose(base, sim.camera_offset())
    return camera_pose(cam, sim.robot.camera_z, sim.robot.camera_pitch + pitch)


def _integrate(
    sim: Simulation, mapper: OccupancyMapper, base: Pose2D, with_scan: bool = True
) -> tuple[int, int]:
    """Render the lower rows (and the scan) where the robot is and integrate them."""
    image = sim.depth_source().render(sim.time)
    position, rotation = _camera(sim, base)
    scan = sim.scan_now()[0] if with_scan else None
    return mapper.update_depth(image, position, rotation, LAYER, scan)


def _occupied_xy(mapper: OccupancyMapper, inner: float = 2.8) -> np.ndarray:
    """World centres (N, 2) [m] of the occupied cells inside the arena's walls."""
    x, y = mapper.cell_to_world(*np.nonzero(mapper.occupied_mask()))
    xy = np.column_stack([x, y])
    return xy[(np.abs(xy[:, 0]) < inner) & (np.abs(xy[:, 1]) < inner)]


def test_decimated_camera():
    """80 px wide is every 8th pixel: a 60-row image, the principal point of the binned
    pixels."""
    info = decimated_info(ON.camera, 80)
    assert (info.width, info.height) == (80, 60)
    assert info.fx == pytest.approx(554.2563 / 8)
    assert info.cx == pytest.approx((320.5 - 3.5) / 8)
    assert info.cy == pytest.approx((240.5 - 3.5) / 8)


@pytest.mark.parametrize("distance", [0.6, 1.0, 2.0])
def test_low_box_is_mapped_where_it_is(make_sim, distance):
    """A 0.1 m high box whose near face is ``distance`` in front of the robot is marked in
    the map within one cell of its footprint, its near face within one cell, and nothing
    else inside the arena is marked."""
    x0 = distance  # [m] near face, from the base's centre
    box = box_model("brick", x0 + BOX_DEPTH / 2, 0.0, BOX_DEPTH, BOX_WIDTH, BOX_HEIGHT)
    sim = make_sim(arena_world(3.0, (box,)), start=Pose2D(), config=ON)
    mapper = OccupancyMapper(ON.mapper)
    marked, _ = _integrate(sim, mapper, Pose2D())
    image = sim.depth_source().render(sim.time)
    assert image.data.shape == (LAYER.rows, LAYER.width)
    _, band_last = scan_rows(camera_info(ON.camera), ON.scan)  # 244
    assert (image.row_offset - 1) * 8 <= band_last < image.row_offset * 8  # first row below
    assert marked > 0
    xy = _occupied_xy(mapper)
    res = mapper.resolution
    assert len(xy) > 0
    inside = (
        (xy[:, 0] > x0 - res)
        & (xy[:, 0] < x0 + BOX_DEPTH + res)
        & (np.abs(xy[:, 1]) < BOX_WIDTH / 2 + res)
    )
    assert inside.all(), xy[~inside]
    assert abs(xy[:, 0].min() - res / 2 - x0) <= res  # the near face's cell
    assert mapper.depth[mapper.occupied_mask()].all()


def test_empty_floor_stays_free_also_when_the_base_leans(make_sim):
    """In an empty arena no cell inside the walls is marked, from the level robot and from
    one tipped forward 3 deg (the source renders the camera as the scan does)."""
    sim = make_sim(arena_world(3.0), start=Pose2D(), config=ON)
    mapper = OccupancyMapper(ON.mapper)
    _integrate(sim, mapper, Pose2D())
    pos, orn = pybullet.getBasePositionAndOrientation(sim.body, physicsClientId=sim.client)
    tipped = pybullet.multiplyTransforms(
        pos, orn, [0, 0, 0], pybullet.getQuaternionFromEuler([0.0, math.radians(3.0), 0.0])
    )
    pybullet.resetBasePositionAndOrientation(sim.body, *tipped, physicsClientId=sim.client)
    _integrate(sim, mapper, Pose2D())
    assert len(_occupied_xy(mapper)) == 0
    assert mapper.depth[np.abs(mapper.cell_to_world(*np.indices(mapper.shape))[0]) < 2.8].sum() == 0


class _DashAndStop:
    """Drives ahead as fast as allowed for 4 s, then commands a stop (the base rocks
    forward as it brakes)."""

    def __init__(self, ctx: object) -> None:
        pass

    def step(self, obs: object) -> Twist:
        return Twist.from_vw(0.25 if obs.stamp < 4.0 else 0.0, 0.0)  # type: ignore[attr-defined]


def test_a_run_that_brakes_hard_marks_no_floor(make_sim):
    """Through the run loop (the pose from odometry and scan matching, the base rocking as
    it brakes), the floor gets no depth mark and no occupied cell: only the low box off
    to the side is marked."""
    box = box_model("brick", 1.5, 0.8, BOX_DEPTH, BOX_WIDTH, BOX_HEIGHT)
    start = Pose2D(-0.5, 0.0, 0.0)
    sim = make_sim(arena_world(3.0, (box,)), start=start, config=ON)
    record = run_contest(sim, sim.world, ON, _DashAndStop, 0, start, 7.0)
    assert record.mapper is not None and record.distance > 0.35
    assert sim.depth_source().renders == 15  # 2 Hz over 7 s, the first at t = 0
    x, y = record.mapper.cell_to_world(*np.nonzero(record.mapper.depth))
    assert len(x) > 5
    near_box = (np.abs(x - 1.5) < BOX_DEPTH / 2 + 0.05) & (np.abs(y - 0.8) < BOX_WIDTH / 2 + 0.05)
    assert near_box.all()
    xy = _occupied_xy(record.mapper, inner=2.7)
    assert ((np.abs(xy[:, 0] - 1.5) < 0.15) & (np.abs(xy[:, 1] - 0.8) < 0.35)).all()


def test_a_pitched_camera_needs_its_pitch(make_sim):
    """Rendered from a camera pitched 2 deg further down, the floor stays floor when the
    projection uses that pitch, and rises into obstacles ahead when it assumes the mount's."""
    sim = make_sim(arena_world(3.0), start=Pose2D(), config=ON, shortcuts=Shortcuts.none())
    pitch = math.radians(2.0)
    position, rotation = _camera(sim, Pose2D(), pitch)
    source = lower_rows(sim.client, ON.camera, LAYER, ON.scan, lambda: (position, rotation))
    image = source.render(0.0)
    args = (LAYER.floor_margin, LAYER.max_height, LAYER.max_range)
    right = project_depth(image, position, rotation, *args)
    interior = np.abs(right.points[:, :2]).max(axis=1) < 2.8
    assert right.floor[interior].sum() > 500
    assert not right.obstacle[interior].any()
    assert np.abs(right.points[interior & right.floor, 2]).max() < 1e-3
    start, ends = right.rays(right.floor)  # the rays clearing would follow
    np.testing.assert_array_equal(start, position)
    assert len(ends) == int(right.floor.sum()) and np.abs(ends[:, 2]).max() < 0.04
    level = _camera(sim, Pose2D())
    wrong = project_depth(image, *level, *args)
    assert wrong.obstacle[interior].sum() > 50


def test_the_foot_of_a_wall_is_left_to_the_scan(make_sim):
    """A 0.5 m high box reaches the scan plane: with the scan the layer marks none of it,
    without the scan it marks its face."""
    box = box_model("crate", 1.6, 0.0, BOX_DEPTH, BOX_WIDTH, 0.5)
    sim = make_sim(arena_world(3.0, (box,)), start=Pose2D(), config=ON)
    mapper = OccupancyMapper(ON.mapper)
    marked, _ = _integrate(sim, mapper, Pose2D())
    assert marked == 0 and not mapper.depth.any()
    marked, _ = _integrate(sim, mapper, Pose2D(), with_scan=False)
    assert marked > 0
    x, _ = mapper.cell_to_world(*np.nonzero(mapper.depth))
    assert (np.abs(x - 1.5 - mapper.resolution / 2) < 0.01).all()  # the face's cells


def test_marks_are_cleared_when_the_floor_shows_through(make_sim):
    """A box marked and then taken away: the next image's rays reach the floor behind
    where it stood, so its marks are cleared, the cells are no longer occupied, and the
    scans free them."""
    box = box_model("brick", 1.1, 0.0, BOX_DEPTH, BOX_WIDTH, BOX_HEIGHT)
    sim = make_sim(arena_world(3.0, (box,)), start=Pose2D(), config=ON)
    mapper = OccupancyMapper(ON.mapper)
    _integrate(sim, mapper, Pose2D())
    n = int(mapper.depth.sum())
    assert n > 0 and len(_occupied_xy(mapper)) > 0
    marked, cleared = _integrate(sim, mapper, Pose2D())  # box still there: marks stay
    assert int(mapper.depth.sum()) >= n and len(_occupied_xy(mapper)) > 0
    body = next(b for b, name in sim.built.names.items() if name.startswith("brick"))
    pybullet.resetBasePositionAndOrientation(
        body, [1.1, 0.0, -5.0], [0, 0, 0, 1], physicsClientId=sim.client
    )
    was = mapper.depth.copy()
    marked, cleared = _integrate(sim, mapper, Pose2D())
    assert marked == 0 and cleared >= n
    assert not mapper.depth.any() and len(_occupied_xy(mapper)) == 0
    assert np.isinf(mapper.depth_height).all()
    scan, _ = sim.scan_now()  # the scans decide the cleared cells again: free floor
    for _ in range(10):
        mapper.update(scan, pose2d_compose(Pose2D(), sim.camera_offset()))
    assert mapper.free_mask()[was].all()


def test_seen_through_tells_passed_from_blocked(make_sim):
    """A point in mid-air before the floor is seen through; a point behind a box is not;
    a point behind the camera is not in view."""
    box = box_model("brick", 1.1, 0.0, BOX_DEPTH, BOX_WIDTH, BOX_HEIGHT)
    sim = make_sim(arena_world(3.0, (box,)), start=Pose2D(), config=ON)
    image = sim.depth_source().render(0.0)
    position, rotation = _camera(sim, Pose2D())
    pts = np.array([[0.9, 0.0, 0.05], [1.3, 0.0, 0.05], [-1.0, 0.0, 0.05], [0.9, 0.5, 0.05]])
    visible, through = seen_through(image, position, rotation, pts)
    assert visible.tolist() == [True, True, False, True]
    assert through.tolist() == [True, False, False, True]


def test_scans_do_not_clear_depth_marks(make_sim):
    """The scan passes over a low box: its depth marks survive scans."""
    box = box_model("brick", 1.1, 0.0, BOX_DEPTH, BOX_WIDTH, BOX_HEIGHT)
    sim = make_sim(arena_world(3.0, (box,)), start=Pose2D(), config=ON)
    mapper = OccupancyMapper(ON.mapper)
    _integrate(sim, mapper, Pose2D())
    before = _occupied_xy(mapper)
    scan, _ = sim.scan_now()
    for _ in range(20):
        mapper.update(scan, pose2d_compose(Pose2D(), sim.camera_offset()))
    assert len(before) > 0
    np.testing.assert_array_equal(_occupied_xy(mapper), before)


def _floor_seen(mapper: OccupancyMapper) -> tuple[np.ndarray, np.ndarray]:
    """World centres x, y [m] of the cells the depth image's floor freed (observed, leaning
    free: no scan has touched this mapper)."""
    return mapper.cell_to_world(*np.nonzero(mapper.observed & (mapper.log_odds < 0)))


def test_the_floor_the_image_sees_is_freed_as_far_as_it_reaches(make_sim):
    """From the arena's centre one image frees floor cells ahead of the robot, from where
    the lowest row meets the floor (about 0.7 m) out to ``max_range`` (3 m from the camera),
    within the 60 deg view, and nothing behind the robot; with ``free_floor`` off it frees
    none."""
    sim = make_sim(arena_world(3.5), start=Pose2D(), config=ON)
    mapper = OccupancyMapper(ON.mapper)
    _integrate(sim, mapper, Pose2D())
    x, y = _floor_seen(mapper)
    assert x.size > 500
    camera_x = sim.camera_offset().x
    reach = np.hypot(x - camera_x, y)
    assert x.min() > 0.5 and reach.max() <= LAYER.max_range + mapper.resolution
    assert (np.abs(np.arctan2(y, x - camera_x)) <= math.radians(30.0) + 0.04 / reach).all()
    ahead = (np.abs(y) < 0.05) & (x > 1.0) & (x < 2.8)
    assert ahead.sum() >= 30  # the straight-ahead wedge, two cells wide
    assert (mapper.log_odds[mapper.observed] == np.float32(ON.mapper.l_free)).all()  # once
    off = dataclasses.replace(LAYER, free_floor=False)
    mapper = OccupancyMapper(ON.mapper)
    image = sim.depth_source().render(sim.time)
    mapper.update_depth(image, *_camera(sim, Pose2D()), off, sim.scan_now()[0])
    assert not mapper.observed.any()


def test_the_floor_behind_a_wall_or_a_low_box_is_not_freed_through_it(make_sim):
    """A wall across the view at 1.5 m: no cell at or behind its face is freed. A low box
    at 1.0 m: its own cells are marked, not freed; the floor beyond it, seen over it, is."""
    wall = box_model("wall", 1.6, 0.0, BOX_DEPTH, 3.0, 1.0)
    sim = make_sim(arena_world(3.5, (wall,)), start=Pose2D(), config=ON)
    mapper = OccupancyMapper(ON.mapper)
    _integrate(sim, mapper, Pose2D())
    x, _ = _floor_seen(mapper)
    assert x.size > 50 and x.max() < 1.5
    box = box_model("brick", 1.0 + BOX_DEPTH / 2, 0.0, BOX_DEPTH, BOX_WIDTH, BOX_HEIGHT)
    sim = make_sim(arena_world(3.5, (box,)), start=Pose2D(), config=ON)
    mapper = OccupancyMapper(ON.mapper)
    _integrate(sim, mapper, Pose2D())
    x, y = _floor_seen(mapper)
    footprint = (x > 1.0) & (x < 1.0 + BOX_DEPTH) & (np.abs(y) < BOX_WIDTH / 2)
    assert not footprint.any() and mapper.depth.any()
    assert ((x > 1.6) & (np.abs(y) < 0.2)).sum() > 10


def _practice_run(cfg: Config, strategy: str, time_limit: float):
    world = load_world("practice")
    start = world.start or Pose2D()
    with Simulation(world, cfg, start=start) as sim:
        record = run_contest(sim, world, cfg, strategy, 0, start, time_limit)
        built = sim._depth_source is not None
    return record, built


def test_layer_off_renders_nothing_and_other_keys_change_nothing():
    """Off: no depth source is built, no cell is depth-marked, and the layer's other keys
    leave the run bit for bit as it was."""
    a, built_a = _practice_run(OFF, "frontier", 8.0)
    other = DepthLayerConfig(enabled=False, rate_hz=10.0, width=160, rows=50, max_range=2.0)
    b, built_b = _practice_run(dataclasses.replace(OFF, depth_layer=other), "frontier", 8.0)
    assert not built_a and not built_b
    assert a.rows == b.rows
    assert a.mapper is not None and b.mapper is not None
    assert not a.mapper.depth.any()
    np.testing.assert_array_equal(a.mapper.to_msg(0.0).data, b.mapper.to_msg(0.0).data)


def test_random_walk_keeps_the_scan_only_map():
    """random-walk is the original team's controller (``scan_only``): the layer, on by
    default, changes nothing for it."""
    a, _ = _practice_run(OFF, "random-walk", 8.0)
    b, built = _practice_run(ON, "random-walk", 8.0)
    assert not built
    assert a.rows == b.rows
    assert a.mapper is not None and b.mapper is not None
    np.testing.assert_array_equal(a.mapper.log_odds, b.mapper.log_odds)


def test_frontier_with_the_layer_sees_the_low_wall_and_says_so():
    """On the practice arena the depth layer maps the low brick wall within seconds; the
    summary says when and by what, and map.png draws the depth-seen cells."""
    record, built = _practice_run(ON, "frontier", 8.0)
    assert built
    s = summary_dict(record)
    assert s["low_obstacles_found"] == s["low_obstacles_total"] == 1
    (seen,) = s["low_obstacles_seen"]
    assert seen["by"] == "depth" and 0.0 <= seen["time_s"] <= 8.0
    assert seen["name"] in s["found_obstacles"]
    labels = map_figure(record).axes[0].get_legend_handles_labels()[1]
    assert "depth-seen obstacle" in labels
    off, _ = _practice_run(OFF, "frontier", 8.0)
    assert summary_dict(off)["low_obstacles_seen"] == []


@pytest.mark.parametrize(
    ("section", "match"),
    [
        ({"width": 100}, "depth_layer.width"),
        ({"rows": 61}, "depth_layer.rows"),
        ({"floor_margin": 0.1, "max_height": 0.05}, "depth_layer.floor_margin"),
        ({"floor_margin": 0.2}, "depth_layer.floor_margin"),
        ({"rate_hz": 0}, "depth_layer.rate_hz"),
        ({"enable": True}, "did you mean 'depth_layer.enabled'"),
    ],
)
def test_bad_depth_layer_keys_are_one_line(section, match):
    """Each bad value of the section is a one-line ConfigError naming the key."""
    with pytest.raises(ConfigError, match=match) as exc:
        config_from_dict({"depth_layer": section})
    assert "\n" not in str(exc.value)


def test_rows_past_the_image_bottom_are_refused_when_the_source_is_built(make_sim):
    """Rows counted from below the scan band must fit in the image: one line naming the key,
    when the run builds its source (before the first tick)."""
    cfg = config_from_dict({"depth_layer": {"enabled": True, "width": 40, "rows": 30}})
    sim = make_sim(arena_world(3.0), start=Pose2D(), config=cfg)
    with pytest.raises(ConfigError, match="depth_layer.rows': 30 rows from row 16"):
        sim.depth_source()


def test_mount_rotation_and_camera_pose_agree():
    """core's camera pose is the simulator's mount rotation (yaw, pitch down)."""
    pos, rot = camera_pose(Pose2D(1.0, 2.0, 0.7), 0.28, 0.1)
    np.testing.assert_allclose(rot, mount_rotation(0.7, 0.1), atol=1e-15)
    np.testing.assert_allclose(pos, [1.0, 2.0, 0.28])
