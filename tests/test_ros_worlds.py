"""Public ROS worlds as a ROS user brings them (fetched for testing, never committed).

The TurtleBot3 simulation worlds (ROBOTIS-GIT/turtlebot3_simulations: the noetic-devel branch
checked out as ``tb3_sim_noetic``, the default branch as ``tb3_sim_ros2``) and the published
nav2 map of the TurtleBot3 world (ROBOTIS-GIT/turtlebot3 as ``tb3``) are looked for under
``$TB_EXPLORE_TEST_WORLDS`` (default ``~/.cache/tb_explore/test_worlds``). Each test skips
cleanly when its files are absent.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from tb_explore.world.sdf import load_world

ROOT = Path(os.environ.get("TB_EXPLORE_TEST_WORLDS", "~/.cache/tb_explore/test_worlds"))
ROOT = ROOT.expanduser()
TB3_START = (-2.0, -0.5, 0.0)  # the spawn pose of turtlebot3_world.launch


def _gazebo(branch: str) -> Path:
    folder = ROOT / f"tb3_sim_{branch}" / "turtlebot3_gazebo"
    if not (folder / "worlds").is_dir():
        pytest.skip(f"{folder} not found (fetch ROBOTIS-GIT/turtlebot3_simulations there)")
    return folder


def _mesh_counts(world) -> tuple[int, int]:
    """(collision meshes, visual meshes) of a loaded world."""
    col = sum(g.kind == "mesh" for m in world.models for lk in m.links for g in lk.collisions)
    vis = sum(g.kind == "mesh" for m in world.models for lk in m.links for g in lk.visuals)
    return col, vis


@pytest.mark.parametrize(
    ("branch", "name", "min_meshes"),
    [
        ("noetic", "turtlebot3_world", 6),
        ("ros2", "turtlebot3_world", 6),
        ("ros2", "turtlebot3_house", 4),
    ],
)
def test_turtlebot3_worlds_load_whole_and_no_model_is_taken_for_the_robot(branch, name, min_meshes):
    from tb_explore.config import Config, config_from_dict
    from tb_explore.msgs import Pose2D
    from tb_explore.sim.simulation import Simulation
    from tb_explore.trial.checks import world_warnings

    gazebo = _gazebo(branch)
    world = load_world(gazebo / "worlds" / f"{name}.world", model_path=[gazebo / "models"])
    assert world.robot is None
    assert world.warnings == ()
    collisions, _ = _mesh_counts(world)
    assert collisions >= min_meshes
    start = Pose2D(*TB3_START) if name == "turtlebot3_world" else Pose2D(-3.0, 1.0, 0.0)
    # the house is 15 x 11 m: a map of 24 m holds it from its spawn pose
    cfg = Config() if name == "turtlebot3_world" else config_from_dict({"mapper": {"size": 24}})
    with Simulation(world, cfg, start=start) as sim:
        built = sim.built.warnings
    assert built == ()
    assert world_warnings(world, cfg, start, built) == []


@pytest.mark.slow
def test_frontier_maps_the_turtlebot3_world_and_agrees_with_its_nav2_map(tmp_path):
    """300 s of frontier on the TurtleBot3 world (Noetic file) from its spawn pose: >= 95%
    coverage, and the published nav2 map agrees: >= 90% of its free cells free in ours, and
    <= 2% of its walls free in ours with no wall of ours within a cell (the strict share is
    reported in docs/worlds.md: SLAM draws walls a cell thick into the room)."""
    import json

    from tb_explore.cli import main
    from tb_explore.core.map_compare import compare_maps
    from tb_explore.core.mapserver import read_map

    gazebo = _gazebo("noetic")
    nav2 = ROOT / "tb3" / "turtlebot3_navigation2" / "map" / "map.yaml"
    if not nav2.is_file():
        pytest.skip(f"{nav2} not found (fetch ROBOTIS-GIT/turtlebot3 there)")
    out = tmp_path / "run"
    argv = ["--world", str(gazebo / "worlds" / "turtlebot3_world.world"), "--quiet"]
    argv += ["--model-path", str(gazebo / "models"), "--time-limit", "300", "--out", str(out)]
    argv += ["--start", *(str(v) for v in TB3_START), "--strict-world"]
    assert main(argv) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["world_warnings"] == [] and summary["robot_model"] is None
    assert summary["coverage"] >= 0.95
    got = compare_maps(read_map(nav2), read_map(out / "map.yaml"))
    assert got.free_kept >= 0.90
    assert got.walls_missed <= 0.02
