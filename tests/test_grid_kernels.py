"""The compiled clearance and blocking loops give the numpy formulations' values, bit for bit."""

from __future__ import annotations

import math

import numpy as np

from tb_explore.core._grid_kernels import any_within, probe_clearances, run_clearances


def _numpy_run_clearances(obs: np.ndarray, pts: np.ndarray, cap: float, run: int) -> np.ndarray:
    out = np.full(len(pts), cap)
    h, w = obs.shape
    k = int(math.ceil(cap)) + 1
    for i in range(0, len(pts), run):
        p = pts[i : i + run]
        r0 = max(int(math.floor(p[:, 0].min())) - k, 0)
        r1 = min(int(math.ceil(p[:, 0].max())) + k + 1, h)
        c0 = max(int(math.floor(p[:, 1].min())) - k, 0)
        c1 = min(int(math.ceil(p[:, 1].max())) + k + 1, w)
        if r0 >= r1 or c0 >= c1:
            continue
        rr, cc = np.nonzero(obs[r0:r1, c0:c1])
        if rr.size == 0:
            continue
        d2 = (p[:, :1] - (rr + r0)[None, :]) ** 2 + (p[:, 1:] - (cc + c0)[None, :]) ** 2
        out[i : i + run] = np.minimum(np.sqrt(d2.min(axis=1)), cap)
    return out


def _numpy_probe(obs: np.ndarray, r: int, c: int, cand: np.ndarray, k: int) -> np.ndarray:
    h, w = obs.shape
    r0, r1, c0, c1 = max(r - k, 0), min(r + k + 1, h), max(c - k, 0), min(c + k + 1, w)
    rr, cc = np.nonzero(obs[r0:r1, c0:c1]) if r0 < r1 and c0 < c1 else ([], [])
    if len(rr) == 0:
        return np.full(len(cand), float(k))
    d = np.hypot(cand[:, :1] - (rr + r0)[None, :], cand[:, 1:] - (cc + c0)[None, :])
    return np.minimum(d.min(axis=1), float(k))


def test_clearance_kernels_equal_numpy() -> None:
    rng = np.random.default_rng(0)
    for _ in range(60):
        h, w = (int(v) for v in rng.integers(5, 60, 2))
        obs = rng.random((h, w)) < rng.random() * 0.2
        pts = np.cumsum(rng.normal(0, 0.7, (int(rng.integers(0, 80)), 2)), axis=0) + [h / 2, w / 2]
        cap = float(rng.uniform(0.5, 9.0))
        got = run_clearances(obs, np.ascontiguousarray(pts), cap, 32)
        assert np.array_equal(got, _numpy_run_clearances(obs, pts, cap, 32))
        for _ in range(5):
            point = rng.uniform(-3.0, [h + 3.0, w + 3.0])
            cand = np.ascontiguousarray(point[None, :] + rng.uniform(-2.0, 2.0, (41, 2)))
            r, c, k = int(round(point[0])), int(round(point[1])), int(rng.integers(1, 12))
            assert np.array_equal(
                probe_clearances(obs, r, c, cand, k), _numpy_probe(obs, r, c, cand, k)
            )


def test_clearance_known_answers() -> None:
    obs = np.zeros((10, 10), bool)
    obs[5, 5] = True
    pts = np.array([[5.0, 8.0], [1.0, 1.0], [5.0, 5.5]])
    assert run_clearances(obs, pts, 4.0, 32).tolist() == [3.0, 4.0, 0.5]
    cand = np.array([[2.0, 1.0], [5.0, 9.0]])  # 3-4-5 triangle; 4 cells away
    assert probe_clearances(obs, 5, 5, cand, 6).tolist() == [5.0, 4.0]
    assert probe_clearances(obs, 0, 0, cand, 2).tolist() == [2.0, 2.0]  # (5, 5) out of reach


def test_any_within() -> None:
    data = np.zeros((20, 20), np.int8)
    data[10, 14] = 100
    data[2, 2] = 50  # below the threshold
    pts = np.array([[3.5, 3.5], [10.5, 10.5]])  # world x, y [m] of cells (3, 3), (10, 10)
    assert any_within(data, 65, pts, 0.0, 0.0, 1.0, 4, 16.01)  # 4 cells from (10, 10)
    assert not any_within(data, 65, pts, 0.0, 0.0, 1.0, 4, 16.0)  # strictly closer only
    assert not any_within(data, 65, pts[:1], 0.0, 0.0, 1.0, 4, 100.0)
    assert any_within(data, 40, pts[:1], 0.0, 0.0, 1.0, 4, 100.0)
    far = np.array([[-50.0, -50.0]])  # outside the map
    assert not any_within(data, 65, far, 0.0, 0.0, 1.0, 4, 100.0)


def test_probe_moves_equals_the_python_loop() -> None:
    from tb_explore.core._grid_kernels import probe_moves

    rng = np.random.default_rng(2)
    s = np.linspace(-1.0, 1.0, 41)
    s = s[np.argsort(np.abs(s), kind="stable")]
    for _ in range(40):
        obs = rng.random((30, 30)) < 0.05
        pts = rng.uniform(3.0, 27.0, (12, 2))
        normals = rng.normal(size=(12, 2))
        normals /= np.hypot(normals[:, :1], normals[:, 1:])
        clear = rng.uniform(0.0, 3.0, 12)
        for only_better in (True, False):
            want_p, want_c = pts.copy(), clear.copy()
            for i in range(12):
                offsets = s[:, None] * normals[i][None, :]
                r, c = int(round(want_p[i, 0])), int(round(want_p[i, 1]))
                d = _numpy_probe(obs, r, c, want_p[i][None, :] + offsets, 6)
                j = int(np.argmax(d))
                if not only_better or d[j] > want_c[i] + 1e-9:
                    want_p[i] = want_p[i] + offsets[j]
                    if only_better:
                        want_c[i] = d[j]
            got_p, got_c = pts.copy(), clear.copy()
            probe_moves(obs, got_p, np.arange(12), normals, s, 6, got_c, only_better)
            assert np.array_equal(got_p, want_p) and np.array_equal(got_c, want_c)
