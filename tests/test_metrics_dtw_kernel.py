"""The pruned DTW kernel against the plain DP, on long and unequal tracks."""

from __future__ import annotations

import numpy as np
import pytest

from crowdes.metrics import _dtw as k
from crowdes.metrics import dtw, min_pairwise_dtw


def _walk(rng: np.random.Generator, n: int, scale: float) -> np.ndarray:
    return rng.uniform(-3, 3, 2) + np.cumsum(rng.normal(0, scale, (n, 2)), axis=0)


def _xy(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return np.ascontiguousarray(t[:, 0]), np.ascontiguousarray(t[:, 1])


@pytest.mark.parametrize(("seed", "sh"), [(0, 3), (1, 3), (2, 3), (3, 3), (4, 4), (5, 6)])
def test_dp_is_exact_or_abandoned_for_any_threshold(seed: int, sh: int) -> None:
    """Below the threshold the pruned DP returns the plain DP's value bit for
    bit; above it, inf. The block bound never exceeds the DTW (blocks of
    ``1 << sh`` points; coarser ones are used for very long tracks)."""
    rng = np.random.default_rng(seed)
    for _ in range(150):
        n, m = sorted(int(v) for v in rng.integers(1, 90, 2))[::-1]  # rows: the longer track
        a = _walk(rng, n, float(rng.choice([0.02, 0.3, 2.0])))
        b = a[:m].copy() if rng.random() < 0.1 else _walk(rng, m, float(rng.choice([0.02, 0.3, 2.0])))
        ax, ay = _xy(a)
        bx, by = _xy(b)
        full = k._dtw_sq_full(ax, ay, bx, by)
        assert full == k._dtw_sq_full(bx, by, ax, ay)  # symmetric bit for bit
        cha, _, _ = k._boxes(ax, ay, np.array([0, n]))
        chb, _, _ = k._boxes(bx, by, np.array([0, m]))
        if sh > k._CHUNK_SHIFT:
            merged = np.empty(((m + (1 << sh) - 1) >> sh, 4))
            k._merge_boxes(chb, sh - k._CHUNK_SHIFT, merged)
            blocks = merged
        else:
            blocks = chb
        for f in (0.3, 0.9, 0.999999, 1.0 + 1e-9, 1.05, 2.0, 10.0):
            thr = full * f + 1e-300
            floor = np.empty(n + 1)
            assert k._chunk_lb(n, cha, chb, np.inf, floor) <= full * (1 + 1e-12)
            lims = np.empty((n, blocks.shape[0]))
            lb = k._future_table(ax, ay, blocks, m, thr, floor, lims, sh)
            if lb > thr:
                assert full > thr * (1 - 1e-12)  # a bound above thr proves the DTW is too
                continue
            assert lb <= full * (1 + 1e-12)
            got = k._dtw_sq(ax, ay, bx, by, thr, lims, sh)
            if full <= thr:
                assert got == full
            else:
                assert got == np.inf


def test_min_pairwise_dtw_long_unequal_tracks_match_unpruned() -> None:
    rng = np.random.default_rng(11)
    a = [_walk(rng, int(n), 0.3) for n in rng.integers(1, 400, 14)]
    a.append(_walk(rng, 1500, 0.05))  # one long, slow track (the hard case)
    b = [_walk(rng, int(n), 0.3) for n in rng.integers(1, 300, 16)]
    b[3] = a[2].copy()  # an exact match (distance 0) and a tie
    b[7] = a[2].copy()
    m = min_pairwise_dtw(a, b)
    u = min_pairwise_dtw(a, b, prune=False)
    for got, want in ((m.a_to_b, u.a_to_b), (m.b_to_a, u.b_to_a), (m.a_to_b_arg, u.a_to_b_arg),
                      (m.b_to_a_arg, u.b_to_a_arg)):
        np.testing.assert_array_equal(got, want)
    assert m.a_to_b[2] == 0.0 and m.a_to_b_arg[2] == 3  # lowest index on ties
    brute = np.array([[dtw(x, y) for y in b] for x in a])
    np.testing.assert_array_equal(m.a_to_b, brute.min(1))
    np.testing.assert_array_equal(m.b_to_a, brute.min(0))
    assert m.n_evaluated < len(a) * len(b)


def test_wide_search_path_matches_unpruned(monkeypatch: pytest.MonkeyPatch) -> None:
    """Long queries on many threads search their candidates in parallel batches;
    force that path (normally taken only with >= 3 threads) and compare."""
    monkeypatch.setattr(k, "_WIDE_THREADS", 1)
    monkeypatch.setattr(k, "_WIDE_CELLS", 2_000)
    rng = np.random.default_rng(12)
    a = [_walk(rng, int(n), 0.3) for n in rng.integers(1, 200, 10)]
    b = [_walk(rng, int(n), 0.3) for n in rng.integers(1, 200, 12)]
    b[5] = a[4].copy()
    m = min_pairwise_dtw(a, b)
    u = min_pairwise_dtw(a, b, prune=False)
    for got, want in ((m.a_to_b, u.a_to_b), (m.b_to_a, u.b_to_a), (m.a_to_b_arg, u.a_to_b_arg),
                      (m.b_to_a_arg, u.b_to_a_arg)):
        np.testing.assert_array_equal(got, want)
