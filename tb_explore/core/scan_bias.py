"""The scan's short-range bias under depth noise, and the scan the SLAM uses without it.

depthimage_to_laserscan keeps, per beam, the smallest range among the ``scan_height`` rows
of its image column. With exact depth every row of a wall's column reads the same depth, so
the minimum is the wall. With axial noise each row reads the wall plus its own draw, and the
least of ``n`` draws lies about ``c_n`` sigma short (``c_n`` the expected largest of ``n``
standard normals: 1.54 for 10 rows). At 3 m under the realistic profile that is 2.4 cm,
half a map cell: every wall the scan sees from afar is drawn a cell into the room, and the
scan matcher pulls the pose towards what it sees most.

:class:`RangeBias` is that bias as a function of the range, from the configured axial model
(``noise.depth_sigma_base``, ``noise.depth_sigma_quadratic``; the surface angle's term is
unknown to a scan and left out), and :meth:`RangeBias.debias` the scan with it added back,
which the run's mapper, scan matcher and loop closures take. The strategies and the
governor keep the scan as depthimage_to_laserscan makes it. The rounding to disparity steps
comes after the noise and keeps its order, so the least row is still the least draw.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace

import numpy as np

from tb_explore.core.depth_noise import NGUYEN_Z0
from tb_explore.core.noise import NoiseParams
from tb_explore.msgs import LaserScan


def expected_largest_normal(n: int) -> float:
    """The expected largest of ``n`` standard normal draws (0 for one draw; 1.5388 for
    ten): the integral of x n phi(x) Phi(x)^(n - 1) over a fine grid of [-10, 10]."""
    if n <= 1:
        return 0.0
    x = np.linspace(-10.0, 10.0, 20001)
    cdf = 0.5 * (1.0 + np.array([math.erf(v / math.sqrt(2.0)) for v in x]))
    pdf = np.exp(-0.5 * x * x) / math.sqrt(2.0 * math.pi)
    return float(np.sum(x * n * pdf * cdf ** (n - 1)) * (x[1] - x[0]))


@dataclass(frozen=True)
class RangeBias:
    """How far short [m] a scan's least-of-``rows`` return lies, by range."""

    sigma_base: float  # [m] axial sigma at NGUYEN_Z0
    sigma_quadratic: float  # [1/m] its growth with (z - NGUYEN_Z0)^2
    rows: int  # image rows per beam (the scan's scan_height)

    @property
    def factor(self) -> float:
        """Sigmas short: the expected largest of ``rows`` standard normals."""
        return _largest(self.rows)

    def bias(self, ranges: np.ndarray, angles: np.ndarray) -> np.ndarray:
        """[m] per beam of ``ranges`` [m] at ``angles`` [rad] from the optical axis: the
        bias in z-depth, ``factor`` x sigma(z), along the beam (z = r cos(angle))."""
        cos = np.cos(angles)
        z = ranges * cos
        sigma = self.sigma_base + self.sigma_quadratic * (z - NGUYEN_Z0) ** 2
        return self.factor * sigma / cos

    def debias(self, scan: LaserScan) -> LaserScan:
        """``scan`` with each finite range lengthened by its bias (float32, NaN kept)."""
        r = np.asarray(scan.ranges, dtype=np.float64)
        out = (r + self.bias(r, scan.angles)).astype(np.float32)
        return replace(scan, ranges=out)


@functools.lru_cache(maxsize=8)
def _largest(n: int) -> float:
    return expected_largest_normal(n)


def range_bias(noise: NoiseParams, rows: int) -> RangeBias | None:
    """The bias of a scan of ``rows`` image rows under ``noise``, or None where the axial
    noise is off (the ideal profile: the SLAM takes the scan as it is)."""
    if rows <= 1 or not (noise.depth_sigma_base > 0.0 or noise.depth_sigma_quadratic > 0.0):
        return None
    if not (math.isfinite(noise.depth_sigma_base) and math.isfinite(noise.depth_sigma_quadratic)):
        return None
    return RangeBias(noise.depth_sigma_base, noise.depth_sigma_quadratic, int(rows))
