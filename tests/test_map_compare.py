"""compare_maps: the share of a reference map's free cells and walls as a run's map has them."""

import numpy as np
import pytest

from tb_explore.core.map_compare import compare_maps
from tb_explore.core.mapserver import LoadedMap


def _room(origin: tuple[float, float], shift_cells: int = 0) -> LoadedMap:
    """A 20 x 20 cell room at 0.05 m: walls on the border, free inside, shifted in x."""
    classes = np.full((24, 24), -1, np.int8)
    classes[2:22, 2 + shift_cells : 22 + shift_cells] = 100
    classes[3:21, 3 + shift_cells : 21 + shift_cells] = 0
    return LoadedMap(classes, 0.05, (origin[0], origin[1], 0.0))


def test_identical_maps_agree_fully_and_offsets_in_the_origin_are_honoured():
    ref = _room((-0.6, -0.6))
    got = compare_maps(ref, _room((-0.6, -0.6)), max_shift=0.0)
    assert got.free_kept == 1.0 and got.walls_free == 0.0 and got.shift == (0.0, 0.0)
    assert got.walls_missed == 0.0
    # the same room written with another origin and shifted pixels is the same place
    padded = np.pad(ref.classes, ((0, 0), (4, 0)), constant_values=-1)
    same_place = LoadedMap(padded, 0.05, (-0.8, -0.6, 0.0))
    assert compare_maps(ref, same_place, max_shift=0.0).free_kept == 1.0


def test_a_shifted_map_is_found_within_max_shift_and_reported():
    ref = _room((-0.6, -0.6))
    ours = _room((-0.6, -0.6), shift_cells=2)  # 0.10 m to +x
    assert compare_maps(ref, ours, max_shift=0.0).free_kept < 0.95
    got = compare_maps(ref, ours, max_shift=0.15)
    assert got.free_kept == 1.0 and got.shift == pytest.approx((0.10, 0.0))


def test_walls_drawn_free_are_counted():
    ref = _room((-0.6, -0.6))
    ours_classes = ref.classes.copy()
    ours_classes[ours_classes == 100] = 0  # every wall free
    got = compare_maps(ref, LoadedMap(ours_classes, 0.05, ref.origin), max_shift=0.0)
    assert got.walls_free == 1.0 and got.free_kept == 1.0
    unknown = LoadedMap(np.full_like(ref.classes, -1), 0.05, ref.origin)
    assert compare_maps(ref, unknown, max_shift=0.0).free_kept == 0.0


def test_rotated_origins_are_refused():
    ref = _room((0.0, 0.0))
    with pytest.raises(ValueError, match="rotated"):
        compare_maps(ref, LoadedMap(ref.classes, 0.05, (0.0, 0.0, 0.3)))


def test_reference_walls_a_cell_off_our_walls_are_not_missed():
    """A reference wall drawn one cell into the room is free in ours but not missed."""
    ref = _room((-0.6, -0.6))
    thick = ref.classes.copy()
    thick[3, 3:21] = 100  # the reference draws the bottom wall two cells thick
    got = compare_maps(LoadedMap(thick, 0.05, ref.origin), ref, max_shift=0.0)
    assert got.walls_free > 0.1 and got.walls_missed == 0.0
    no_walls = ref.classes.copy()
    no_walls[no_walls == 100] = 0
    far = compare_maps(ref, LoadedMap(no_walls, 0.05, ref.origin), max_shift=0.0)
    assert far.walls_missed == pytest.approx(far.walls_free)
