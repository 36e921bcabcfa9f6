"""The compiled A* search against a plain heapq A* with the same moves and tie-breaks."""

import heapq
import math

import numpy as np
import pytest

from tb_explore.core._astar_kernel import astar_search
from tb_explore.core.planning import AStarGrid

SQRT2 = math.sqrt(2.0)


def reference_search(cl: np.ndarray, wp: int, s: int, g: int, max_expansions: int) -> list[int]:
    """A* over the padded flat cost ``cl`` with heapq on (f, g, cell) triples."""
    best = {s: 0.0}
    parent: dict[int, int] = {}
    gr, gc = divmod(g, wp)
    k = SQRT2 - 2.0
    heap = [(0.0, 0.0, s)]
    expansions = 0
    while heap:
        _, gcost, node = heapq.heappop(heap)
        if node == g:
            break
        if gcost > best.get(node, math.inf):
            continue
        expansions += 1
        if expansions > max_expansions:
            return []
        moves = [(1, 0, 0), (-1, 0, 0), (wp, 0, 0), (-wp, 0, 0)]
        moves += [(1 + wp, 1, wp), (-1 + wp, -1, wp), (1 - wp, 1, -wp), (-1 - wp, -1, -wp)]
        for i, (off, o1, o2) in enumerate(moves):
            nb = node + off
            cn = cl[nb]
            if cn == math.inf:
                continue
            if i >= 4:
                if cl[node + o1] == math.inf or cl[node + o2] == math.inf:
                    continue
                ng = gcost + SQRT2 * cn
            else:
                ng = gcost + cn
            if ng < best.get(nb, math.inf):
                best[nb] = ng
                parent[nb] = node
                r, c = divmod(nb, wp)
                dr, dc = abs(r - gr), abs(c - gc)
                heapq.heappush(heap, (ng + dr + dc + k * min(dr, dc), ng, nb))
    else:
        return []
    if g not in parent:
        return []
    out = [g]
    while out[-1] != s:
        out.append(parent[out[-1]])
    return out[::-1]


def padded(cost: np.ndarray) -> np.ndarray:
    h, w = cost.shape
    p = np.full((h + 2, w + 2), np.inf)
    p[1:-1, 1:-1] = cost
    return p.ravel()


@pytest.mark.parametrize("seed", range(8))
def test_kernel_equals_heapq_astar_on_random_costmaps(seed: int) -> None:
    """Integer costs (many equal-cost paths: the tie-breaks decide) and walls."""
    rng = np.random.default_rng(seed)
    h, w = int(rng.integers(15, 60)), int(rng.integers(15, 60))
    cost = rng.integers(1, 4, (h, w)).astype(np.float64)
    cost[rng.random((h, w)) < 0.25] = np.inf
    if seed % 2:
        cost[:] = np.where(np.isinf(cost), np.inf, 1.0)  # uniform: ties everywhere
    cl = padded(cost)
    wp = w + 2
    free = np.flatnonzero(np.isfinite(cl))
    found = 0
    for _ in range(6):
        s, g = (int(x) for x in rng.choice(free, 2, replace=False))
        want = reference_search(cl, wp, s, g, 200_000)
        assert astar_search(cl, wp, s, g, 200_000).tolist() == want
        found += bool(want)
        limited = reference_search(cl, wp, s, g, 40)
        assert astar_search(cl, wp, s, g, 40).tolist() == limited
    assert found > 0


def test_heap_growth_keeps_the_path() -> None:
    """A large open grid: the open list outgrows its first buffer."""
    cost = np.ones((120, 120))
    cost[10:110, 60] = np.inf
    cl = padded(cost)
    s, g = 1 * 122 + 1, 120 * 122 + 120
    path = astar_search(cl, 122, s, g, 200_000)
    assert path.tolist() == reference_search(cl, 122, s, g, 200_000)
    assert AStarGrid(cost).path((0, 0), (119, 119)) == [
        (int(c) // 122 - 1, int(c) % 122 - 1) for c in path
    ]
