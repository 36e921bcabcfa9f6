"""Scores against ground truth on hand-built grids with known answers."""

import numpy as np
import pytest

from tb_explore.run.metrics import Scorer
from tb_explore.world.truth import GroundTruth, ObstacleTruth


def _truth():
    """A 20 x 20 cell (1 x 1 m) room: walls on the border, one tall box and one low brick."""
    occ = np.zeros((20, 20), bool)
    walls = occ.copy()
    walls[0, :] = walls[-1, :] = walls[:, 0] = walls[:, -1] = True
    box = occ.copy()
    box[5:8, 5:8] = True
    brick = occ.copy()
    brick[14, 10:15] = True
    obstacles = (
        ObstacleTruth("walls", walls, 0.5, 0.0),
        ObstacleTruth("box", box, 0.5, 0.0),
        ObstacleTruth("brick", brick, 0.2, 0.0),
    )
    return GroundTruth(0.05, (0.0, 0.0), walls | box | brick, obstacles)


def _scorer(truth, map_origin=(0.0, 0.0), shape=(20, 20)):
    return Scorer(truth, (0.5, 0.3), map_origin, 0.05, shape)


def test_coverage_counts_only_truly_free_reachable_cells():
    """Mapping every cell free covers 100%; half the room covers about half."""
    truth = _truth()
    scorer = _scorer(truth)
    region = scorer.region.sum()
    assert region == 18 * 18 - 9 - 5
    all_free = np.ones((20, 20), bool)
    assert scorer.coverage(all_free) == pytest.approx(1.0)
    lower = np.zeros((20, 20), bool)
    lower[:10] = True
    expected = (scorer.region[:10]).sum() / region
    assert scorer.coverage(lower) == pytest.approx(expected)


def test_map_with_another_origin_is_aligned_in_world_coordinates():
    """A map whose origin is shifted by whole cells scores the same as an aligned one."""
    truth = _truth()
    scorer = Scorer(truth, (0.5, 0.3), (-0.5, -0.25), 0.05, (40, 40))
    free = np.zeros((40, 40), bool)
    free[5:25, 10:30] = True  # exactly the truth grid's 1 x 1 m
    assert scorer.coverage(free) == pytest.approx(1.0)


def test_key_obstacles_low_obstacles_and_false_free():
    """An occupied cell within 0.1 m finds an obstacle; free cells in a tall one are false-free."""
    truth = _truth()
    scorer = _scorer(truth)
    free = np.zeros((20, 20), bool)
    free[2:4, 2:12] = True  # 20 free cells, none inside obstacles
    occupied = np.zeros((20, 20), bool)
    occupied[5, 3] = True  # two cells (0.1 m) left of the box
    s = scorer.score(free, occupied)
    assert (s.key_obstacles_found, s.key_obstacles_total) == (1, 2)
    assert s.found_obstacles == ("box",)
    assert (s.low_obstacles_found, s.low_obstacles_total) == (0, 1)
    assert s.false_free == 0.0
    occupied[13, 12] = True  # next to the brick: found as a low obstacle
    free[6, 6] = True  # one free cell inside the box: false-free
    free[14, 11] = True  # free over the low brick: not false-free (beams pass over it)
    s = scorer.score(free, occupied)
    assert (s.low_obstacles_found, s.low_obstacles_total) == (1, 1)
    assert s.false_free == pytest.approx(1 / 22)
    occupied[:] = False
    occupied[10, 6] = True  # three cells above the box (0.15 m): too far to count
    assert scorer.score(free, occupied).key_obstacles_found == 0


def test_obstacle_touching_a_wall_is_not_found_by_the_wall():
    """Wall cells are credited to the wall: a brick against it needs cells of its own."""
    occ = np.zeros((30, 30), bool)
    walls = occ.copy()
    walls[0, :] = walls[19, :] = walls[:20, 0] = walls[:20, 19] = True
    brick = occ.copy()
    brick[8:12, 1:4] = True  # touching the west wall from inside
    outside = occ.copy()
    outside[25:27, 10:12] = True  # a box beyond the north wall
    obstacles = (
        ObstacleTruth("walls", walls, 0.5, 0.0),
        ObstacleTruth("brick", brick, 0.2, 0.0),
        ObstacleTruth("outside", outside, 0.5, 0.0),
    )
    truth = GroundTruth(0.05, (0.0, 0.0), walls | brick | outside, obstacles)
    scorer = Scorer(truth, (0.5, 0.5), (0.0, 0.0), 0.05, (30, 30))
    assert scorer.skipped_obstacles == ("outside",)
    free = np.zeros((30, 30), bool)
    occupied = walls.copy()  # the whole wall mapped, nothing of the brick
    s = scorer.score(free, occupied)
    assert (s.key_obstacles_found, s.key_obstacles_total) == (1, 1)
    assert (s.low_obstacles_found, s.low_obstacles_total) == (0, 1)
    occupied[10, 4] = True  # a bump mark right on the brick's free side
    assert scorer.score(free, occupied).low_obstacles_found == 1
