"""What exploration leaves behind: the frontiers still on the map when it is done.

The frontier strategy is done when no frontier is left that it can get to and has not
given up on (reached and looked at repeatedly, or without a plan). What is still on the map
then lies behind a door narrower than the base or was seen only through a gap; it is
reported with its centroid and length, so a run says honestly that it stopped with space
unseen.
"""

from __future__ import annotations

import math

import numpy as np

from tb_explore.config import ExploreConfig
from tb_explore.control.explore.scoring import interior_flags
from tb_explore.control.nav.view import CostmapView
from tb_explore.core.frontier import Frontier, label_components
from tb_explore.core.planning import grow4

Leftover = tuple[float, float, float]  # world x, y [m] of the centroid, length [m]


def unreachable_frontiers(view: CostmapView, cfg: ExploreConfig) -> list[Leftover]:
    """The frontiers of ``view`` (unknown cells 4-next to known free ones, grouped
    8-connected, at least ``min_frontier_size`` long), leaving out those that lead only
    inside obstacles (nothing to map there): (x, y [m] centroid, length [m] = cells x
    resolution) each. Called when exploration is done, these are the ones it could not
    get to or see into."""
    res = view.resolution
    min_cells = max(int(math.ceil(cfg.min_frontier_size / res - 1e-9)), 1)
    mask = grow4(view.free) & view.unknown & ~view.free
    labels, n = label_components(mask, 8)
    groups = []
    for k in range(n):
        rr, cc = np.nonzero(labels == k)
        if rr.size < min_cells:
            continue
        cells = np.stack([rr, cc], axis=1)
        cen = (float(rr.mean()), float(cc.mean()))
        groups.append(Frontier(cells, int(rr.size), cen, (0, 0), math.inf, (0, 0), math.inf))
    out = []
    for f, inside in zip(groups, interior_flags(view, groups, cfg), strict=True):
        if not inside:
            x, y = view.to_world(*f.centroid)
            out.append((x, y, f.size * res))
    return out
