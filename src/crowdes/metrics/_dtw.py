"""Minimum pairwise DTW between two sets of trajectories, exact and pruned.

DTW here is the published benchmark's: ``sqrt(min over warping paths of the
summed squared point distances)`` (no window), the value of
``dtaidistance.dtw_ndim.distance``.

Why numba: the kernel is a tight O(n m) dynamic programme per pair with early
abandoning and data-dependent pruning. numba compiles it to machine code with
parallel loops over trajectories (``prange``), needs no build step for users,
and keeps the package pure Python to install. The compiled kernels are cached
on disk after the first call.

Pruning never changes a result. For every pair (i, j) we need D(i, j) exactly
only if it can be the minimum (or tie for the minimum) of row i or of column
j. With upper bounds ``U_row[i] >= min_j D(i, j)`` and ``U_col[j]``, a pair
whose lower bound exceeds ``max(U_row[i], U_col[j])`` is skipped, and a DP is
abandoned as soon as every cell of a DP row exceeds that threshold (the path
cost only grows). Lower bound: every point of one track is matched to at least
one point of the other, and the first and last points are matched to each
other, so ``D^2 >= d(a_0, b_0)^2 + d(a_-1, b_-1)^2 + sum_inner dist(a_k, box(b))^2``
(and the same with the roles swapped).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numba as nb
import numpy as np

from crowdes._types import FloatArray, IntArray
from crowdes.errors import MetricError

__all__ = ["MinDTW", "dtw", "min_pairwise_dtw"]

_INF = np.inf
# relative slack for comparing a lower bound with a computed DTW value, so that
# floating-point rounding in a bound can never prune a pair that ties
_SLACK = 1e-9
_CHUNK = 8  # points per box of the box lower bounds
# queries whose DP tables (length x mean target length) exceed this many cells are
# searched with their candidates in parallel rather than beside other queries
_WIDE_CELLS = 1_000_000


@nb.njit(cache=True, nogil=True, boundscheck=False)
def _dtw_sq(  # pragma: no cover - jitted
    ax: FloatArray, ay: FloatArray, bx: FloatArray, by: FloatArray, thr_sq: float, suffix: FloatArray
) -> float:
    """Squared DTW cost of track a (rows) against track b (columns).

    Returns inf as soon as the cost must exceed ``thr_sq``. ``suffix[k]``
    lower-bounds what rows k.. cost on any path, with ``suffix[k] - suffix[k+1]``
    at most every cell cost of row k (``suffix[n] == 0``). A cell whose prefix
    cost plus ``suffix[i + 1]`` exceeds ``thr_sq`` is dead: no path through it
    stays below the threshold, so each row is computed only over the column
    range its live predecessors reach. Live cells keep their exact values (a
    dead predecessor can only be the minimum of a cell that is dead as well),
    so a result at or below ``thr_sq`` is the exact DTW cost.
    """
    n = ax.size
    m = bx.size
    if thr_sq == _INF:
        return _dtw_sq_full(ax, ay, bx, by)
    prev = np.empty(m)
    cur = np.empty(m)
    x = ax[0]
    y = ay[0]
    lim = thr_sq - suffix[1]
    acc = 0.0
    hi = -1
    for j in range(m):
        dx = x - bx[j]
        dy = y - by[j]
        acc += dx * dx + dy * dy
        if acc > lim:
            break
        prev[j] = acc
        hi = j
    if hi < 0:
        return _INF
    lo = 0
    for i in range(1, n):
        x = ax[i]
        y = ay[i]
        lim = thr_sq - suffix[i + 1]
        new_lo = -1
        new_hi = -1
        # column lo: only the vertical predecessor (left neighbour is dead)
        dx = x - bx[lo]
        dy = y - by[lo]
        v = prev[lo] + (dx * dx + dy * dy)
        if v > lim:
            v = _INF
        else:
            new_lo = lo
            new_hi = lo
        cur[lo] = v
        left = v
        for j in range(lo + 1, hi + 1):  # inside the previous live range
            p = prev[j - 1]
            q = prev[j]
            d = p if p < q else q
            if left < d:
                d = left
            dx = x - bx[j]
            dy = y - by[j]
            v = d + (dx * dx + dy * dy)
            if v > lim:
                v = _INF
            else:
                if new_lo < 0:
                    new_lo = j
                new_hi = j
            cur[j] = v
            left = v
        # beyond it: the diagonal from prev[hi] once, then only the horizontal chain
        j = hi + 1
        if j < m:
            d = prev[hi] if prev[hi] < left else left
            while j < m and d != _INF:
                dx = x - bx[j]
                dy = y - by[j]
                v = d + (dx * dx + dy * dy)
                if v > lim:
                    break
                if new_lo < 0:
                    new_lo = j
                new_hi = j
                cur[j] = v
                d = v
                j += 1
        if new_lo < 0:
            return _INF
        lo = new_lo
        hi = new_hi
        prev, cur = cur, prev
    if hi != m - 1:
        return _INF
    return prev[m - 1]


@nb.njit(cache=True, nogil=True, boundscheck=False)
def _dtw_sq_full(ax: FloatArray, ay: FloatArray, bx: FloatArray, by: FloatArray) -> float:  # pragma: no cover
    """Plain squared DTW (no threshold), same arithmetic as the pruned DP."""
    n = ax.size
    m = bx.size
    prev = np.empty(m)
    cur = np.empty(m)
    acc = 0.0
    for j in range(m):
        dx = ax[0] - bx[j]
        dy = ay[0] - by[j]
        acc += dx * dx + dy * dy
        prev[j] = acc
    for i in range(1, n):
        x = ax[i]
        y = ay[i]
        dx = x - bx[0]
        dy = y - by[0]
        left = prev[0] + (dx * dx + dy * dy)
        cur[0] = left
        for j in range(1, m):
            p = prev[j - 1]
            q = prev[j]
            d = p if p < q else q
            if left < d:
                d = left
            dx = x - bx[j]
            dy = y - by[j]
            left = d + (dx * dx + dy * dy)
            cur[j] = left
        prev, cur = cur, prev
    return prev[m - 1]


@nb.njit(cache=True, nogil=True)
def _box_d2(px: float, py: float, x0: float, x1: float, y0: float, y1: float) -> float:  # pragma: no cover
    ex = x0 - px if px < x0 else (px - x1 if px > x1 else 0.0)
    ey = y0 - py if py < y0 else (py - y1 if py > y1 else 0.0)
    return ex * ex + ey * ey


@nb.njit(cache=True)
def _boxes(px: FloatArray, py: FloatArray, o: IntArray) -> tuple[FloatArray, IntArray, FloatArray]:  # pragma: no cover
    """Per track: boxes of _CHUNK consecutive points (rows x0, x1, y0, y1), their
    offsets, and the whole track's box."""
    n = o.size - 1
    co = np.zeros(n + 1, dtype=np.int64)
    for i in range(n):
        co[i + 1] = co[i] + (o[i + 1] - o[i] + _CHUNK - 1) // _CHUNK
    ch = np.empty((co[n], 4))
    whole = np.empty((n, 4))
    for i in range(n):
        c = co[i]
        for s in range(o[i], o[i + 1], _CHUNK):
            e = min(s + _CHUNK, o[i + 1])
            ch[c, 0] = px[s:e].min()
            ch[c, 1] = px[s:e].max()
            ch[c, 2] = py[s:e].min()
            ch[c, 3] = py[s:e].max()
            c += 1
        whole[i, 0] = ch[co[i]:co[i + 1], 0].min()
        whole[i, 1] = ch[co[i]:co[i + 1], 1].max()
        whole[i, 2] = ch[co[i]:co[i + 1], 2].min()
        whole[i, 3] = ch[co[i]:co[i + 1], 3].max()
    return ch, co, whole


@nb.njit(cache=True, nogil=True)
def _ends_d2(ax: FloatArray, ay: FloatArray, bx: FloatArray, by: FloatArray) -> float:  # pragma: no cover
    """Cost of the two cells every warping path contains: (0, 0) and (n-1, m-1)."""
    dx = ax[0] - bx[0]
    dy = ay[0] - by[0]
    s = dx * dx + dy * dy
    if ax.size > 1 or bx.size > 1:
        dx = ax[ax.size - 1] - bx[bx.size - 1]
        dy = ay[ay.size - 1] - by[by.size - 1]
        s += dx * dx + dy * dy
    return s


@nb.njit(cache=True, nogil=True)
def _linear_path_sq(ax: FloatArray, ay: FloatArray, bx: FloatArray, by: FloatArray) -> float:  # pragma: no cover
    """Cost of one valid warping path (the straight line from (0, 0) to (n-1, m-1)):
    an upper bound of the squared DTW."""
    n = ax.size
    m = bx.size
    s = 0.0
    if n == 1:
        for j in range(m):
            dx = ax[0] - bx[j]
            dy = ay[0] - by[j]
            s += dx * dx + dy * dy
        return s
    j0 = 0
    for i in range(n):
        j1 = (i + 1) * (m - 1) // (n - 1) if i < n - 1 else m
        hi = j1 - 1 if j1 - 1 > j0 else j0
        for j in range(j0, hi + 1):
            dx = ax[i] - bx[j]
            dy = ay[i] - by[j]
            s += dx * dx + dy * dy
        j0 = j1 if i < n - 1 else j0
    return s


@nb.njit(cache=True, parallel=True)
def _coarse_bounds(  # pragma: no cover - jitted
    ax: FloatArray, ay: FloatArray, oa: IntArray, bx: FloatArray, by: FloatArray, ob: IntArray,
    wa: FloatArray, wb: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """(N_A, N_B) lower and upper bounds of squared DTW. Lower: the end cells plus
    every inner point's squared distance to the other track's bounding box (both
    ways, max). Upper: the cost of the straight-line warping path."""
    na = oa.size - 1
    nb_ = ob.size - 1
    lb = np.empty((na, nb_))
    ub = np.empty((na, nb_))
    for i in nb.prange(na):
        sa = oa[i]
        ea = oa[i + 1]
        for j in range(nb_):
            sb = ob[j]
            eb = ob[j + 1]
            base = _ends_d2(ax[sa:ea], ay[sa:ea], bx[sb:eb], by[sb:eb])
            s1 = base
            for k in range(sa + 1, ea - 1):
                s1 += _box_d2(ax[k], ay[k], wb[j, 0], wb[j, 1], wb[j, 2], wb[j, 3])
            s2 = base
            for k in range(sb + 1, eb - 1):
                s2 += _box_d2(bx[k], by[k], wa[i, 0], wa[i, 1], wa[i, 2], wa[i, 3])
            lb[i, j] = s1 if s1 > s2 else s2
            ub[i, j] = _linear_path_sq(ax[sa:ea], ay[sa:ea], bx[sb:eb], by[sb:eb])
    return lb, ub


@nb.njit(cache=True, nogil=True)
def _chunk_lb(  # pragma: no cover - jitted
    n_pts: int, ca: FloatArray, cb: FloatArray, thr_sq: float, suffix: FloatArray
) -> float:
    """Each point of a chunk of A is at least as far from B as its chunk box is
    from B's nearest chunk box. Fills ``suffix[k]`` (length n_pts + 1) with the
    resulting bound on rows k.. of a DP and returns the total (or a partial sum
    above ``thr_sq``, leaving ``suffix`` unusable)."""
    nca = ca.shape[0]
    suffix[n_pts] = 0.0
    for c in range(nca - 1, -1, -1):
        best = _INF
        for e in range(cb.shape[0]):
            ex = cb[e, 0] - ca[c, 1] if ca[c, 1] < cb[e, 0] else (ca[c, 0] - cb[e, 1] if ca[c, 0] > cb[e, 1] else 0.0)
            ey = cb[e, 2] - ca[c, 3] if ca[c, 3] < cb[e, 2] else (ca[c, 2] - cb[e, 3] if ca[c, 2] > cb[e, 3] else 0.0)
            v = ex * ex + ey * ey
            if v < best:
                best = v
                if v == 0.0:
                    break
        hi = min((c + 1) * _CHUNK, n_pts)
        for k in range(hi - 1, c * _CHUNK - 1, -1):
            suffix[k] = suffix[k + 1] + best
        if suffix[c * _CHUNK] > thr_sq:
            return suffix[c * _CHUNK]
    return suffix[0]


@nb.njit(cache=True, nogil=True)
def _point_suffix(  # pragma: no cover - jitted
    ax: FloatArray, ay: FloatArray, cb: FloatArray, out: FloatArray
) -> None:
    """out[k] = sum over points i >= k of a of the squared distance to the nearest
    chunk box of b (out[n] = 0): what rows k.. of a DP must at least cost."""
    n = ax.size
    out[n] = 0.0
    for k in range(n - 1, -1, -1):
        best = _INF
        for e in range(cb.shape[0]):
            v = _box_d2(ax[k], ay[k], cb[e, 0], cb[e, 1], cb[e, 2], cb[e, 3])
            if v < best:
                best = v
                if v == 0.0:
                    break
        out[k] = out[k + 1] + best


@nb.njit(cache=True, nogil=True)
def _eval_pair(  # pragma: no cover - jitted
    q: int, t: int, swap: bool, prune: bool, thr: float,
    qx: FloatArray, qy: FloatArray, oq: IntArray, qch: FloatArray, qco: IntArray,
    tx: FloatArray, ty: FloatArray, ot: IntArray, tch: FloatArray, tco: IntArray,
) -> float:
    """Squared DTW of query q and target t if it is at most ``thr``; inf if the DP
    was abandoned above ``thr``; -1 if a box bound already exceeds ``thr``. The DP
    always runs with A as rows (``swap`` says the queries are B), so both passes
    give bit-identical values."""
    sq = oq[q]
    eq = oq[q + 1]
    st = ot[t]
    et = ot[t + 1]
    suf_q = np.zeros(eq - sq + 1)
    suf_t = np.zeros(et - st + 1)
    if prune:
        qc = qch[qco[q]:qco[q + 1]]
        tc = tch[tco[t]:tco[t + 1]]
        if _chunk_lb(eq - sq, qc, tc, thr, suf_q) > thr:
            return -1.0
        if _chunk_lb(et - st, tc, qc, thr, suf_t) > thr:
            return -1.0
    if swap:
        return _dtw_sq(tx[st:et], ty[st:et], qx[sq:eq], qy[sq:eq], thr, suf_t)
    return _dtw_sq(qx[sq:eq], qy[sq:eq], tx[st:et], ty[st:et], thr, suf_q)


@nb.njit(cache=True, nogil=True)
def _query_bounds(  # pragma: no cover - jitted
    q: int, prune: bool, lb: FloatArray, ub: FloatArray, exact: FloatArray, known: FloatArray
) -> tuple[FloatArray, float]:
    """Best lower bound per target (exact value where known) and the starting
    threshold (smallest upper bound or known exact value)."""
    nt = lb.shape[1]
    bnd = np.empty(nt)
    best = _INF
    if prune:
        for t in range(nt):
            if ub[q, t] < best:
                best = ub[q, t]
    for t in range(nt):
        v = lb[q, t]
        if known[q, t] > v:
            v = known[q, t]
        e = exact[q, t]
        if e == e:  # already exact
            v = e
            if e < best:
                best = e
        bnd[t] = v
    return bnd, best


@nb.njit(cache=True, parallel=True)
def _nn_pass(  # pragma: no cover - jitted
    queries: IntArray, swap: bool, prune: bool,
    qx: FloatArray, qy: FloatArray, oq: IntArray, qch: FloatArray, qco: IntArray,
    tx: FloatArray, ty: FloatArray, ot: IntArray, tch: FloatArray, tco: IntArray,
    lb: FloatArray, ub: FloatArray, exact: FloatArray, known: FloatArray,
) -> IntArray:
    """Nearest target of each query (queries in parallel) by squared DTW.

    ``lb[q, t]`` / ``ub[q, t]`` bound the squared DTW, ``exact[q, t]`` holds it
    where known (NaN otherwise) and ``known[q, t]`` a lower bound learnt from an
    abandoned DP; both are updated in place. Per query, targets are visited in
    increasing bound order, so the search stops at the first bound above the
    best distance so far. Returns the DP count per query.
    """
    nt = ot.size - 1
    counts = np.zeros(queries.size, dtype=np.int64)
    for r in nb.prange(queries.size):
        q = queries[r]
        bnd, best = _query_bounds(q, prune, lb, ub, exact, known)
        order = np.argsort(bnd, kind="mergesort")
        for k in range(nt):
            t = order[k]
            if exact[q, t] == exact[q, t]:
                continue
            thr = _INF
            if prune:
                thr = best * (1.0 + _SLACK) + 1e-300
                if bnd[t] > thr:
                    break  # sorted: no later target can be as close
            d = _eval_pair(q, t, swap, prune, thr, qx, qy, oq, qch, qco, tx, ty, ot, tch, tco)
            if d < 0.0:
                continue
            counts[r] += 1
            if d == _INF:
                known[q, t] = thr  # abandoned: the exact value exceeds thr
            else:
                exact[q, t] = d
                if d < best:
                    best = d
    return counts


@nb.njit(cache=True, parallel=True)
def _nn_wide(  # pragma: no cover - jitted
    q: int, swap: bool, prune: bool, batch: int,
    qx: FloatArray, qy: FloatArray, oq: IntArray, qch: FloatArray, qco: IntArray,
    tx: FloatArray, ty: FloatArray, ot: IntArray, tch: FloatArray, tco: IntArray,
    lb: FloatArray, ub: FloatArray, exact: FloatArray, known: FloatArray,
) -> int:
    """Like :func:`_nn_pass` for one (long) query, with its candidates evaluated
    ``batch`` at a time in parallel. Each batch uses the threshold of its start,
    so the outcome does not depend on thread timing."""
    nt = ot.size - 1
    bnd, best = _query_bounds(q, prune, lb, ub, exact, known)
    order = np.argsort(bnd, kind="mergesort")
    cand = np.empty(batch, dtype=np.int64)
    res = np.empty(batch)
    count = 0
    k = 0
    while k < nt:
        thr = best * (1.0 + _SLACK) + 1e-300 if prune else _INF
        c = 0
        while k < nt and c < batch:
            t = order[k]
            k += 1
            if exact[q, t] == exact[q, t]:
                continue
            if prune and bnd[t] > thr:
                k = nt  # sorted: no later target can be as close
                break
            cand[c] = t
            c += 1
        for r in nb.prange(c):
            res[r] = _eval_pair(q, cand[r], swap, prune, thr, qx, qy, oq, qch, qco, tx, ty, ot, tch, tco)
        for r in range(c):
            d = res[r]
            t = cand[r]
            if d < 0.0:
                continue
            count += 1
            if d == _INF:
                known[q, t] = thr
            else:
                exact[q, t] = d
                if d < best:
                    best = d
    return count


@dataclass(frozen=True)
class MinDTW:
    """Row and column minima of the DTW matrix between track sets A and B.

    Attributes:
        a_to_b: (N_A,) for each track of A, DTW to its nearest track of B
            (metres x frames^(1/2), i.e. not yet divided by fps).
        a_to_b_arg: (N_A,) index in B of that nearest track (lowest index on ties).
        b_to_a: (N_B,) for each track of B, DTW to its nearest track of A.
        b_to_a_arg: (N_B,) index in A of that nearest track.
        n_evaluated: number of pairs whose DP was run (of N_A x N_B).
    """

    a_to_b: FloatArray
    a_to_b_arg: IntArray
    b_to_a: FloatArray
    b_to_a_arg: IntArray
    n_evaluated: int


def _pack(tracks: list[FloatArray]) -> tuple[FloatArray, IntArray]:
    offs = np.zeros(len(tracks) + 1, dtype=np.int64)
    offs[1:] = np.cumsum([t.shape[0] for t in tracks])
    pts = np.concatenate(tracks, axis=0) if tracks else np.zeros((0, 2))
    return np.asarray(pts, dtype=np.float64), offs


def min_pairwise_dtw(
    a: list[FloatArray] | tuple[FloatArray, IntArray],
    b: list[FloatArray] | tuple[FloatArray, IntArray],
    *,
    prune: bool = True,
    progress: Callable[[int], object] | None = None,
    block: int = 64,
) -> MinDTW:
    """Nearest-neighbour DTW in both directions between two sets of 2-D tracks.

    Memory is O(N_A x N_B + total points) (two float matrices of pair values
    and bounds); no per-pair DP table is kept.

    Args:
        a: list of (L_i, 2) tracks, or ``(points (sum L, 2), offsets (N + 1,))``.
        b: same for the other set.
        prune: skip pairs that cannot be a row/column minimum (exact either way).
        progress: called with the number of tracks (of ``a`` then ``b``) done so far.
        block: tracks per compiled call (granularity of ``progress``).

    Returns:
        A :class:`MinDTW` with distances in the tracks' unit (not squared).

    >>> t = [np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([[5.0, 5.0], [6.0, 5.0]])]
    >>> r = min_pairwise_dtw(t, t[::-1])
    >>> r.a_to_b.tolist(), r.a_to_b_arg.tolist()
    ([0.0, 0.0], [1, 0])
    """
    pa, oa = a if isinstance(a, tuple) else _pack(a)
    pb, ob = b if isinstance(b, tuple) else _pack(b)
    na, nb_ = oa.size - 1, ob.size - 1
    if na == 0 or nb_ == 0:
        raise MetricError(f"DTW between empty track sets ({na} and {nb_} tracks)")
    for name, o in (("a", oa), ("b", ob)):
        if np.any(np.diff(o) < 1):
            raise MetricError(f"DTW: a track of set {name} has no points")
    ax, ay = np.ascontiguousarray(pa[:, 0]), np.ascontiguousarray(pa[:, 1])
    bx, by = np.ascontiguousarray(pb[:, 0]), np.ascontiguousarray(pb[:, 1])
    cha, coa, wa = _boxes(ax, ay, oa)
    chb, cob, wb = _boxes(bx, by, ob)
    lb, ub = _coarse_bounds(ax, ay, oa, bx, by, ob, wa, wb)
    exact = np.full((na, nb_), np.nan)
    known = np.zeros((na, nb_))
    n_eval = 0
    done = 0
    # pass 1: each track of A finds its nearest track of B; pass 2: the other way,
    # reusing every exact value and every bound learnt in pass 1 (transposed views)
    passes = (
        (False, (ax, ay, oa, cha, coa), (bx, by, ob, chb, cob), lb, ub, exact, known, na),
        (True, (bx, by, ob, chb, cob), (ax, ay, oa, cha, coa), lb.T, ub.T, exact.T, known.T, nb_),
    )
    threads = nb.get_num_threads()
    for swap, qs, ts, lbm, ubm, ex, kn, n_q in passes:
        lens = np.diff(qs[2])
        # long queries dominate: give each of them all threads (candidate batches)
        wide = lens * float(np.mean(np.diff(ts[2]))) > _WIDE_CELLS if threads > 1 else np.zeros(n_q, bool)
        narrow = np.flatnonzero(~wide)
        for q0 in range(0, narrow.size, block):
            chunk = narrow[q0:q0 + block]
            cnt = _nn_pass(chunk, swap, prune, *qs, *ts, lbm, ubm, ex, kn)
            n_eval += int(cnt.sum())
            done += chunk.size
            if progress is not None:
                progress(done)
        for q in np.flatnonzero(wide):
            n_eval += int(_nn_wide(int(q), swap, prune, 2 * threads, *qs, *ts, lbm, ubm, ex, kn))
            done += 1
            if progress is not None:
                progress(done)
    filled = np.where(np.isnan(exact), np.inf, exact)
    row_arg = np.argmin(filled, axis=1)
    row_min = filled[np.arange(na), row_arg]
    col_arg = np.argmin(filled, axis=0)
    col_min = filled[col_arg, np.arange(nb_)]
    return MinDTW(
        a_to_b=np.sqrt(row_min),
        a_to_b_arg=row_arg,
        b_to_a=np.sqrt(col_min),
        b_to_a_arg=col_arg,
        n_evaluated=n_eval,
    )


def dtw(a: FloatArray, b: FloatArray) -> float:
    """DTW distance between two (L, 2) tracks: sqrt of the minimal summed
    squared point distances over warping paths.

    >>> dtw(np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([[0.0, 1.0]]))
    1.7320508075688772
    """
    aa = np.asarray(a, dtype=np.float64)
    bb = np.asarray(b, dtype=np.float64)
    if aa.ndim != 2 or bb.ndim != 2 or aa.shape[1] != 2 or bb.shape[1] != 2 or not len(aa) or not len(bb):
        raise MetricError(f"dtw expects two non-empty (L, 2) arrays, got shapes {aa.shape} and {bb.shape}")
    sx, sy = np.ascontiguousarray(aa[:, 0]), np.ascontiguousarray(aa[:, 1])
    tx, ty = np.ascontiguousarray(bb[:, 0]), np.ascontiguousarray(bb[:, 1])
    return float(np.sqrt(_dtw_sq(sx, sy, tx, ty, _INF, np.zeros(aa.shape[0] + 1))))
