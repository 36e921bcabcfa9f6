"""The compiled wavefront sweeps against their numpy formulation, bit for bit."""

import numpy as np
import pytest

import tb_explore.core.planning as planning


def numpy_rounds(
    d: np.ndarray,
    passable: np.ndarray,
    links: tuple[np.ndarray, ...],
    families: tuple[np.ndarray, ...],
    steps: np.ndarray,
    big: float,
    max_rounds: int,
    tolerance: float,
) -> None:
    """:func:`tb_explore.core._grid_kernels.wavefront_rounds` with numpy prefix minima."""
    sentinel = d.size - 1
    pas = np.append(passable, False)  # the sentinel is blocked
    for _ in range(max_rounds):
        before = d.copy()
        for link, idx, step in zip(links, families, steps, strict=True):
            pos = np.arange(idx.shape[1])[None, :]
            blocked = (idx == sentinel) | ~pas[idx]
            split = blocked | (~link[idx] & (pos > 0))
            run = np.cumsum(split, axis=1).astype(np.float64)
            off = step * pos + run * big
            off_r = np.where(blocked, off - big, off)
            fwd = np.minimum.accumulate(d[idx] - off, axis=1) + off
            back = np.minimum.accumulate((fwd + off_r)[:, ::-1], axis=1)[:, ::-1] - off_r
            real = idx != sentinel
            d[idx[real]] = back[real]
        reached = d < big
        if not reached.any():
            break
        newly = bool((reached & (before >= big)).any())
        gain = float((before[reached] - d[reached]).max())
        if not newly and gain <= tolerance + 1e-9:
            break


def random_passable(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    noise = rng.random((h + 2, w + 2))
    smooth = sum(noise[i : i + h, j : j + w] for i in range(3) for j in range(3))
    return smooth > np.quantile(smooth, 0.35)


@pytest.mark.parametrize("seed", range(10))
def test_kernel_equals_numpy_sweeps(seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(seed)
    h, w = int(rng.integers(5, 70)), int(rng.integers(5, 70))
    p = random_passable(rng, h, w)
    rows, cols = np.nonzero(p)
    starts = [(int(rows[i]), int(cols[i])) for i in rng.integers(rows.size, size=2)]
    tolerance = (0.0, 2.0)[seed % 2]
    cut = seed % 3 == 0
    got = planning.wavefront_distance(p, starts, tolerance=tolerance, corner_cutting=cut)
    monkeypatch.setattr(planning, "wavefront_rounds", numpy_rounds)
    want = planning.wavefront_distance(p, starts, tolerance=tolerance, corner_cutting=cut)
    assert np.isfinite(want).sum() > 1
    assert got.tobytes() == want.tobytes()


def test_numpy_sweeps_know_a_small_answer(monkeypatch: pytest.MonkeyPatch) -> None:
    """The reference itself: an L-shaped corridor, no corner cutting."""
    p = np.zeros((3, 4), bool)
    p[0, :] = True
    p[:, 3] = True
    monkeypatch.setattr(planning, "wavefront_rounds", numpy_rounds)
    d = planning.wavefront_distance(p, (0, 0))
    assert d[0].tolist() == [0.0, 1.0, 2.0, 3.0]
    assert d[2, 3] == pytest.approx(5.0, abs=1e-9) and np.isinf(d[1, 0])
