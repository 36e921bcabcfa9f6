"""Generated worlds: valid SDF the loader reads back, a free start, reproducible from the seed."""

import pytest

from tb_explore.world.sdf import load_world
from tb_explore.world.truth import footprint_hits, ground_truth, reachable_free
from tb_explore.worldgen.generate import KINDS, generate_world, write_worlds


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
