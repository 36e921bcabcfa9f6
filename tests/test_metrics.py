"""Scores against ground truth on hand-built grids with known answers."""

import numpy as np
import pytest

from tb_explore.trial.metrics import Scorer, _distance_within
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


# --------------------------------------------------------------- thin walls on real footprints


def _thin_wall_truth(y_center: float, thickness: float = 0.02):
    """Ground truth of a 2 m long wall along x centred at ``y_center`` [m] (plus a far box so
    the grid is 5 cm cells around it), and the truth's row of each cell centre."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from conftest import box_model, ground_model

    from tb_explore.world.model import World
    from tb_explore.world.truth import ground_truth

    wall = box_model("wall", 0.0, y_center, 2.0, thickness, 0.6)
    world = World("thin", "<test>", (ground_model(), wall))
    return ground_truth(world, resolution=0.05, margin=0.5)


def _rows_of(truth, y: float) -> int:
    return int(np.floor((y - truth.origin[1]) / truth.resolution))


@pytest.mark.parametrize("offset", [0.0, 2e-5, -2e-5])
def test_wall_straddling_a_boundary_counts_where_the_map_has_it(offset: float) -> None:
    """A 2 cm wall centred on a cell boundary (to within 20 um) puts 1 cm in each of two
    cells; the map drawing it in either one is not false-free, a map without it is, and a
    20 um shift of the world does not change the score."""
    truth = _thin_wall_truth(0.5 + offset)  # y = 0.5 is a cell boundary
    scorer = Scorer(truth, (0.0, 0.0), truth.origin, truth.resolution, truth.shape)
    below, above = _rows_of(truth, 0.475), _rows_of(truth, 0.525)
    h, w = truth.shape
    cols = np.arange(w)
    xs = truth.origin[0] + (cols + 0.5) * truth.resolution
    along = cols[np.abs(xs) < 1.0]  # columns the wall crosses
    for wall_row in (above, below):  # the robot is on the -y side (start at y = 0)
        free = np.zeros((h, w), bool)
        occ = np.zeros((h, w), bool)
        free[:wall_row, :] = True  # free up to the row the map draws the wall in
        occ[wall_row, along] = True
        assert scorer.score(free, occ).false_free == 0.0
    free = np.zeros((h, w), bool)
    free[: above + 1, :] = True  # both straddled rows free: the wall is missing
    occ = np.zeros((h, w), bool)
    occ[above + 1, along] = True  # drawn a whole cell beyond
    missing = scorer.score(free, occ).false_free
    assert missing == pytest.approx(len(along) / free.sum())


def test_wall_inside_one_cell_scores_like_a_thick_wall_with_the_same_face() -> None:
    """A 2 cm wall lying inside one cell row (y 0.50 .. 0.52, face at 0.52 towards the robot):
    its row holds 40 % wall, so a thick wall with the same face leaves it free. The map of
    that thick wall (the row free, the wall drawn in the row behind, which the thin wall
    only touches) is no more false-free for the thin one; a map without the wall within a
    row of it is."""
    thin = _thin_wall_truth(0.51)
    thick = _thin_wall_truth(0.37, thickness=0.30)  # y 0.22 .. 0.52
    own, behind = _rows_of(thin, 0.51), _rows_of(thin, 0.49)
    h, w = thin.shape
    xs = thin.origin[0] + (np.arange(w) + 0.5) * thin.resolution
    along = np.arange(w)[np.abs(xs) < 1.0]
    free = np.zeros((h, w), bool)
    free[own:, :] = True  # the robot is on the +y side
    occ = np.zeros((h, w), bool)
    occ[behind, along] = True
    for truth in (thin, thick):  # the map is on the thin truth's grid
        scorer = Scorer(truth, (0.0, 1.0), thin.origin, thin.resolution, thin.shape)
        assert scorer.score(free, occ).false_free == 0.0
    scorer = Scorer(thin, (0.0, 1.0), thin.origin, thin.resolution, thin.shape)
    occ[:] = False
    occ[behind - 1, along] = True  # drawn two rows behind: the row next to it reads free
    free[behind, :] = True
    assert scorer.score(free, occ).false_free == pytest.approx(len(along) / free.sum())
    occ[:] = False  # not drawn at all
    assert scorer.score(free, occ).false_free == pytest.approx(len(along) / free.sum())
    free[own, :] = False
    occ[own, along] = True  # drawn in its own row
    assert scorer.score(free, occ).false_free == 0.0


def test_thick_obstacles_keep_the_center_rule() -> None:
    """A 20 cm box has no centre-line cells: its partners list is empty."""
    truth = _thin_wall_truth(0.5, thickness=0.2)
    wall = next(o for o in truth.obstacles if o.name == "wall")
    assert wall.partners.shape == (0, 2)


def test_wall_straddling_a_boundary_costs_no_coverage_in_either_cell() -> None:
    """The partner cell of a straddling 2 cm wall is scored neither way for coverage: the
    wall drawn in either straddled row gives the same coverage, drawn a cell nearer (in a
    row it does not reach) costs that row."""
    truth = _thin_wall_truth(0.5)
    scorer = Scorer(truth, (0.0, 0.0), truth.origin, truth.resolution, truth.shape)
    below, above = _rows_of(truth, 0.475), _rows_of(truth, 0.525)
    h, w = truth.shape
    xs = truth.origin[0] + (np.arange(w) + 0.5) * truth.resolution
    along = np.abs(xs) < 1.0  # columns the wall crosses
    truth_free = ~truth.occupied
    cover = {}
    for wall_row in (below - 1, below, above):
        free = truth_free.copy()
        free[wall_row : above + 1, along] = False  # nothing free from the drawn wall on
        free[above + 1 :, :] = truth_free[above + 1 :, :]
        cover[wall_row] = scorer.coverage(free)
    assert cover[below] == cover[above]
    assert cover[below - 1] == pytest.approx(
        cover[below] - along.sum() / scorer.covered_region.sum()
    )
    assert scorer.covered_region.sum() == scorer.region.sum() - along.sum()


def test_max_speed_near_counts_only_ticks_near_a_tall_obstacle() -> None:
    """Speeds count where the robot's edge is within ``near`` of a tall obstacle's cell
    centre: a fast tick far from the wall does not, a slow one beside it does."""
    from tb_explore.trial.metrics import max_speed_near

    truth = _thin_wall_truth(0.5)  # a 2 m wall along x at y = 0.5 (cell centres 0.475/0.525)
    xy = np.array([[0.0, -0.5], [0.0, 0.05], [0.0, 0.12]])  # edge gaps 0.80, 0.25, 0.18 m
    speeds = np.array([0.25, 0.2, 0.09])
    assert max_speed_near(truth, xy, speeds, 0.178, 0.25) == pytest.approx(0.09)
    assert max_speed_near(truth, xy, speeds, 0.178, 0.3) == pytest.approx(0.2)
    assert max_speed_near(truth, xy, speeds, 0.178, 0.1) == 0.0


def test_near_obstacle_distance_is_exact_within_reach_and_inf_beyond():
    """The distance the key-obstacle credit uses: centre to centre [cells], inf past reach."""
    mask = np.zeros((9, 9), bool)
    mask[4, 4] = True
    dist = _distance_within(mask, 2)
    rows, cols = np.indices(mask.shape)
    d = np.sqrt((rows - 4.0) ** 2 + (cols - 4.0) ** 2)
    assert np.array_equal(dist, np.where(d <= 2.0, d, np.inf))
    assert np.isinf(_distance_within(np.zeros((3, 3), bool), 2)).all()
