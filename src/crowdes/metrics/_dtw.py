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
j. Each track searches its nearest neighbour in increasing lower-bound order
with the best value so far as threshold; a pair whose lower bound exceeds it
is skipped and a DP that must exceed it is abandoned. The bounds, cheapest
first:

1. end cells + every inner point's distance to the other track's bounding box
   (both ways), from boxes of _CHUNK consecutive points (all pairs);
2. each chunk box's distance to the other track's nearest chunk box (both ways);
3. a DP over (point of the longer track, chunk box of the shorter one) with
   moves inside a chunk free (:func:`_future_table`); it also gives, for every
   DP cell, a bound on what the rest of the path costs, so the exact DP
   (:func:`_dtw_sq`) drops every cell that cannot lead to a path under the
   threshold.

DTW is symmetric bit for bit (the same minima of the same sums in either
orientation), so the DP always runs with the longer track as rows and both
search directions share exact values. The exact DP computes two rows at a
time (the second one column behind) so that the CPU overlaps their
dependency chains; the arithmetic of every cell is unchanged.
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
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
_CHUNK_SHIFT = 3
_CHUNK = 1 << _CHUNK_SHIFT  # points per box of the box lower bounds
# largest bound table per pair (floats); longer pairs use coarser blocks
_TABLE_CELLS = 1 << 20
# the future bounds of the DP are used shrunk by this factor, so that their rounding
# (relative n x 1e-16) can never make a cell on the optimal path look dead
_KEEP = 1.0 - 1e-9
# queries whose DP tables (length x mean target length) exceed this many cells are
# searched with their candidates in parallel rather than beside other queries
_WIDE_CELLS = 1_000_000
_WIDE_THREADS = 3  # ... when at least this many threads run (with 2, longest first balances better)
_SEEDS = 4  # straight-path upper bounds tried per query (of its best-bounded targets)


@nb.njit(cache=True, nogil=True, boundscheck=False)
def _dtw_sq(  # pragma: no cover - jitted
    ax: FloatArray, ay: FloatArray, bx: FloatArray, by: FloatArray, thr_sq: float, lims: FloatArray, sh: int
) -> float:
    """Squared DTW cost of track a (rows) against track b (columns).

    Returns inf as soon as the cost must exceed ``thr_sq``. ``lims[i, J]``
    (from :func:`_future_table`) is ``thr_sq`` minus a lower bound of what a
    path still costs after a cell of row i in column block J. A cell whose
    prefix cost exceeds that limit is dead and left out, and so is a cell reached only
    through dead ones, so each row is computed only over the column range its
    live predecessors reach. Every computed value is the cost of a real path,
    so it is at least the exact one; if the DTW is at most ``thr_sq`` no cell
    of an optimal path is dead, so those cells, and the result, are exact.
    Rows are computed two at a time (see :func:`_rows2`).
    """
    n = ax.size
    m = bx.size
    if thr_sq == _INF:
        return _dtw_sq_full(ax, ay, bx, by)
    prev = np.empty(m)
    c1 = np.empty(m)
    c2 = np.empty(m)
    lim1 = lims[0]
    x = ax[0]
    y = ay[0]
    acc = 0.0
    hi = -1
    for j in range(m):
        dx = x - bx[j]
        dy = y - by[j]
        acc += dx * dx + dy * dy
        if acc > lim1[j >> sh]:
            break  # every later cell of row 0 is reached through this dead one
        prev[j] = acc
        hi = j
    if hi < 0:
        return _INF
    lo = 0
    i = 1
    while i < n:
        if i + 1 < n:
            lo, hi = _rows2(ax[i], ay[i], ax[i + 1], ay[i + 1], bx, by, prev, c1, c2, lo, hi, lims[i], lims[i + 1], sh)
            prev, c1, c2 = c2, prev, c1
            i += 2
        else:
            lo, hi = _row1(ax[i], ay[i], bx, by, prev, c1, lo, hi, lims[i], sh)
            prev, c1 = c1, prev
            i += 1
        if lo < 0:
            return _INF
    if hi != m - 1:
        return _INF
    return prev[m - 1]


@nb.njit(cache=True, nogil=True, boundscheck=False)
def _row1(  # pragma: no cover - jitted
    x: float, y: float, bx: FloatArray, by: FloatArray, prev: FloatArray, cur: FloatArray,
    lo: int, hi: int, lim: FloatArray, sh: int,
) -> tuple[int, int]:
    """One DP row (point (x, y)) from the previous row ``prev``, live on
    columns lo..hi; cells above ``lim[j >> sh]`` are dead. Returns the new
    live range ((-1, -1) if none)."""
    m = bx.size
    new_lo = -1
    new_hi = -1
    # column lo: only the vertical predecessor (left neighbour is dead)
    dx = x - bx[lo]
    dy = y - by[lo]
    v = prev[lo] + (dx * dx + dy * dy)
    if v > lim[lo >> sh]:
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
        if v > lim[j >> sh]:
            v = _INF
        else:
            if new_lo < 0:
                new_lo = j
            new_hi = j
        cur[j] = v
        left = v
    # beyond it: the diagonal from prev[hi] once, then only the horizontal chain
    if hi + 1 < m:
        first, last = _chain(x, y, bx, by, cur, prev[hi] if prev[hi] < left else left, hi + 1, lim, sh)
        if first >= 0:
            if new_lo < 0:
                new_lo = first
            new_hi = last
    return new_lo, new_hi


@nb.njit(cache=True, nogil=True, boundscheck=False, inline="always")
def _chain(  # pragma: no cover - jitted
    x: float, y: float, bx: FloatArray, by: FloatArray, cur: FloatArray, d: float, j: int,
    lim: FloatArray, sh: int,
) -> tuple[int, int]:
    """A row's horizontal chain from column ``j`` (entered with cost ``d``)
    past the previous row's live range, where each cell is reached only from
    its left neighbour. Returns the first and last column written ((-1, -1) if none)."""
    m = bx.size
    first = -1
    last = -1
    while j < m and d != _INF:
        dx = x - bx[j]
        dy = y - by[j]
        v = d + (dx * dx + dy * dy)
        if v > lim[j >> sh]:
            break
        if first < 0:
            first = j
        last = j
        cur[j] = v
        d = v
        j += 1
    return first, last


@nb.njit(cache=True, nogil=True, boundscheck=False)
def _rows2(  # pragma: no cover - jitted
    x1: float, y1: float, x2: float, y2: float, bx: FloatArray, by: FloatArray,
    prev: FloatArray, c1: FloatArray, c2: FloatArray, lo: int, hi: int, lim1: FloatArray, lim2: FloatArray,
    sh: int,
) -> tuple[int, int]:
    """Two DP rows at once, as :func:`_row1` twice: the second row runs one
    column behind the first, so the two dependency chains (each cell waits for
    its left neighbour) overlap in the CPU. Same operations on the same values,
    so bit-identical. Returns the live range of the second row."""
    m = bx.size
    lo1 = -1
    dx = x1 - bx[lo]
    dy = y1 - by[lo]
    v1 = prev[lo] + (dx * dx + dy * dy)
    if v1 > lim1[lo >> sh]:
        v1 = _INF
    else:
        lo1 = lo
    c1[lo] = v1
    left1 = v1
    up = v1  # row 1 at the column row 2 computes next
    dg = _INF  # row 1 one column before that
    left2 = _INF
    lo2 = -1
    hi2 = -1
    for j in range(lo + 1, hi + 1):
        # row 1, column j
        p = prev[j - 1]
        q = prev[j]
        d = p if p < q else q
        if left1 < d:
            d = left1
        dx = x1 - bx[j]
        dy = y1 - by[j]
        v1 = d + (dx * dx + dy * dy)
        if v1 > lim1[j >> sh]:
            v1 = _INF
        elif lo1 < 0:
            lo1 = j
        c1[j] = v1
        left1 = v1
        # row 2, column j - 1
        e = dg if dg < up else up
        if left2 < e:
            e = left2
        dx = x2 - bx[j - 1]
        dy = y2 - by[j - 1]
        v2 = e + (dx * dx + dy * dy)
        if v2 > lim2[(j - 1) >> sh]:
            v2 = _INF
        else:
            if lo2 < 0:
                lo2 = j - 1
            hi2 = j - 1
        c2[j - 1] = v2
        left2 = v2
        dg = up
        up = v1
    # row 1 beyond hi: the diagonal from prev[hi] once, then the horizontal chain
    e1 = hi  # last column of row 1 written
    if hi + 1 < m:
        first, last = _chain(x1, y1, bx, by, c1, prev[hi] if prev[hi] < left1 else left1, hi + 1, lim1, sh)
        if first >= 0:
            if lo1 < 0:
                lo1 = first
            e1 = last
    if lo1 < 0:
        return -1, -1
    # row 2 from column hi on (row 1 is dead beyond e1)
    j = hi
    while j < m:
        e = dg if dg < up else up
        if left2 < e:
            e = left2
        if e == _INF and j > e1:
            break
        dx = x2 - bx[j]
        dy = y2 - by[j]
        v2 = e + (dx * dx + dy * dy)
        if v2 > lim2[j >> sh]:
            if j > e1:
                break  # later cells are reached only through this dead one
            v2 = _INF
        else:
            if lo2 < 0:
                lo2 = j
            hi2 = j
        c2[j] = v2
        left2 = v2
        dg = up
        up = c1[j + 1] if j + 1 <= e1 else _INF
        j += 1
    return lo2, hi2


@nb.njit(cache=True, nogil=True, boundscheck=False)
def _dist_row(  # pragma: no cover - jitted
    x: float, y: float, x0: FloatArray, x1: FloatArray, y0: FloatArray, y1: FloatArray, out: FloatArray
) -> None:
    """Squared distance of point (x, y) to every box (x0, x1, y0, y1)."""
    for c in range(out.size):
        ex = max(max(x0[c] - x, x - x1[c]), 0.0)
        ey = max(max(y0[c] - y, y - y1[c]), 0.0)
        out[c] = ex * ex + ey * ey


@nb.njit(cache=True, nogil=True, boundscheck=False)
def _future_table(  # pragma: no cover - jitted
    ax: FloatArray, ay: FloatArray, cb: FloatArray, m: int, thr_sq: float, floor: FloatArray, out: FloatArray,
    sh: int,
) -> float:
    """Limits for the cells of :func:`_dtw_sq`, from lower bounds on what a
    warping path still costs after each cell.

    Rows are the n points of a, columns the m points of b in blocks of
    ``1 << sh`` points with boxes ``cb``. Every cell of a path is either the first cell of its row
    or a horizontal step; a path that enters row i + 1 in a later block than
    it was in on row i walks every block in between along row i. Bounding each
    cell cost by the squared distance from a's point to the box of b's block,
    with moves inside a block free, gives a DP over (row, block) for ``F(i, J)``,
    a bound on what a path costs after a cell of row i in block J (the rest of
    row i and rows i + 1..; row n - 1 must still walk to column m - 1).
    ``out[i, J] = thr_sq - F(i, J)`` (F shrunk by _KEEP against rounding).

    ``floor[k]`` (length n + 1, non-increasing, ``floor[n] == 0``) bounds what
    rows k.. cost, so rows 0..i-1 cost at least ``floor[0] - floor[i]``: the
    table is abandoned once that plus the best bound of rows i.. exceeds
    ``thr_sq``. Returns a lower bound of the whole squared DTW (above
    ``thr_sq`` if abandoned, ``out`` then unusable). Costs about 1/block of the DP.
    """
    n = ax.size
    nc = cb.shape[0]
    blk = 1 << sh
    # boxes as columns, point counts as floats: the distance loop below vectorises
    x0 = np.ascontiguousarray(cb[:, 0])
    x1 = np.ascontiguousarray(cb[:, 1])
    y0 = np.ascontiguousarray(cb[:, 2])
    y1 = np.ascontiguousarray(cb[:, 3])
    cnt = np.empty(nc)
    for c in range(nc):
        cnt[c] = min(blk, m - c * blk)
    nxt = np.empty(nc)  # bound on rows i+1.. given their first cell is in block J
    d1 = np.empty(nc)  # squared distances of row i's point to the blocks
    d2 = np.empty(nc)  # ... and of row i - 1's
    _dist_row(ax[n - 1], ay[n - 1], x0, x1, y0, y1, d1)
    walk = 0.0  # the last row walks to column m - 1
    low = _INF
    for c in range(nc - 1, -1, -1):
        d = d1[c]
        out[n - 1, c] = thr_sq - _KEEP * walk
        nxt[c] = d + walk
        low = min(low, d + walk)
        walk += cnt[c] * d
    i = n - 2
    while i >= 0:
        if low + _KEEP * (floor[0] - floor[i + 1]) > thr_sq:
            return low + _KEEP * (floor[0] - floor[i + 1])
        _dist_row(ax[i], ay[i], x0, x1, y0, y1, d1)
        if i == 0:
            far = _INF  # enter row i+1 in a block after c (walking the ones in between)
            low = _INF
            for c in range(nc - 1, -1, -1):
                d = d1[c]
                f = nxt[c]
                e = f if f < far else far
                out[i, c] = thr_sq - _KEEP * e
                w = cnt[c] * d + far
                far = f if f < w else w
                nxt[c] = d + e
                low = min(low, d + e)
            break
        _dist_row(ax[i - 1], ay[i - 1], x0, x1, y0, y1, d2)
        # rows two at a time, the second (i - 1) one block behind the first (i), so
        # that the CPU overlaps their dependency chains (the "far" recursion)
        far = _INF
        far2 = _INF
        low = _INF
        low2 = _INF
        pend = 0.0  # F(i, c + 1), waiting for row i - 1
        for c in range(nc - 1, -1, -1):
            d = d1[c]
            f = nxt[c]
            e = f if f < far else far
            out[i, c] = thr_sq - _KEEP * e
            w = cnt[c] * d + far
            far = f if f < w else w
            fi = d + e
            low = min(low, fi)
            if c + 1 < nc:
                k = c + 1
                dd = d2[k]
                e2 = pend if pend < far2 else far2
                out[i - 1, k] = thr_sq - _KEEP * e2
                w2 = cnt[k] * dd + far2
                far2 = pend if pend < w2 else w2
                nxt[k] = dd + e2
                low2 = min(low2, dd + e2)
            pend = fi
        dd = d2[0]
        e2 = pend if pend < far2 else far2
        out[i - 1, 0] = thr_sq - _KEEP * e2
        nxt[0] = dd + e2
        low2 = min(low2, dd + e2)
        if low + _KEEP * (floor[0] - floor[i]) > thr_sq:
            return low + _KEEP * (floor[0] - floor[i])
        low = low2
        i -= 2
    return nxt[0]


@nb.njit(cache=True, nogil=True, boundscheck=False)
def _dtw_sq_full(ax: FloatArray, ay: FloatArray, bx: FloatArray, by: FloatArray) -> float:  # pragma: no cover
    """Plain squared DTW (no threshold), same arithmetic as the pruned DP, two
    rows at a time (the second one column behind, for instruction-level
    parallelism)."""
    n = ax.size
    m = bx.size
    prev = np.empty(m)
    c1 = np.empty(m)
    c2 = np.empty(m)
    acc = 0.0
    for j in range(m):
        dx = ax[0] - bx[j]
        dy = ay[0] - by[j]
        acc += dx * dx + dy * dy
        prev[j] = acc
    i = 1
    while i + 1 < n:
        x1 = ax[i]
        y1 = ay[i]
        x2 = ax[i + 1]
        y2 = ay[i + 1]
        dx = x1 - bx[0]
        dy = y1 - by[0]
        v1 = prev[0] + (dx * dx + dy * dy)
        c1[0] = v1
        left1 = v1
        up = v1
        dg = _INF
        left2 = _INF
        for j in range(1, m):
            p = prev[j - 1]
            q = prev[j]
            d = p if p < q else q
            if left1 < d:
                d = left1
            dx = x1 - bx[j]
            dy = y1 - by[j]
            v1 = d + (dx * dx + dy * dy)
            c1[j] = v1
            left1 = v1
            e = dg if dg < up else up
            if left2 < e:
                e = left2
            dx = x2 - bx[j - 1]
            dy = y2 - by[j - 1]
            left2 = e + (dx * dx + dy * dy)
            c2[j - 1] = left2
            dg = up
            up = v1
        e = dg if dg < up else up
        if left2 < e:
            e = left2
        dx = x2 - bx[m - 1]
        dy = y2 - by[m - 1]
        c2[m - 1] = e + (dx * dx + dy * dy)
        prev, c2 = c2, prev
        i += 2
    if i < n:
        x = ax[i]
        y = ay[i]
        dx = x - bx[0]
        dy = y - by[0]
        left = prev[0] + (dx * dx + dy * dy)
        c1[0] = left
        for j in range(1, m):
            p = prev[j - 1]
            q = prev[j]
            d = p if p < q else q
            if left < d:
                d = left
            dx = x - bx[j]
            dy = y - by[j]
            left = d + (dx * dx + dy * dy)
            c1[j] = left
        prev = c1
    return prev[m - 1]


@nb.njit(cache=True, nogil=True)
def _box_d2(px: float, py: float, x0: float, x1: float, y0: float, y1: float) -> float:  # pragma: no cover
    # branch-free (x0 <= x1): the distance per axis is the positive one of the two gaps
    ex = max(max(x0 - px, px - x1), 0.0)
    ey = max(max(y0 - py, py - y1), 0.0)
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


@nb.njit(cache=True, nogil=True)
def _box_lb(  # pragma: no cover - jitted
    ax: FloatArray, ay: FloatArray, ca: FloatArray, w: FloatArray
) -> float:
    """What the inner points of track a (its chunk boxes ``ca``) cost at least
    against any track inside the box ``w`` (x0, x1, y0, y1): each point is at
    least as far from ``w`` as its chunk box is."""
    n = ax.size
    s = 0.0
    for c in range(ca.shape[0]):
        k = min(_CHUNK, n - c * _CHUNK)  # points in this chunk
        if c == 0:
            k -= 1  # the first point is an end cell, counted exactly
        if (c + 1) * _CHUNK >= n and n > 1:
            k -= 1  # so is the last one
        if k > 0:
            ex = max(max(w[0] - ca[c, 1], ca[c, 0] - w[1]), 0.0)
            ey = max(max(w[2] - ca[c, 3], ca[c, 2] - w[3]), 0.0)
            s += k * (ex * ex + ey * ey)
    return s


@nb.njit(cache=True, nogil=True)
def _coarse_bounds(  # pragma: no cover - jitted
    i0: int, i1: int,
    ax: FloatArray, ay: FloatArray, oa: IntArray, cha: FloatArray, coa: IntArray, wa: FloatArray,
    bx: FloatArray, by: FloatArray, ob: IntArray, chb: FloatArray, cob: IntArray, wb: FloatArray,
    lb: FloatArray,
) -> None:
    """Rows i0..i1-1 of the (N_A, N_B) lower bounds of squared DTW: the two end
    cells every warping path contains, plus what every inner point costs at
    least against the other track's bounding box (both ways, the larger)."""
    nb_ = ob.size - 1
    for i in range(i0, i1):
        sa = oa[i]
        ea = oa[i + 1]
        ca = cha[coa[i]:coa[i + 1]]
        for j in range(nb_):
            sb = ob[j]
            eb = ob[j + 1]
            base = _ends_d2(ax[sa:ea], ay[sa:ea], bx[sb:eb], by[sb:eb])
            s1 = base + _box_lb(ax[sa:ea], ay[sa:ea], ca, wb[j])
            s2 = base + _box_lb(bx[sb:eb], by[sb:eb], chb[cob[j]:cob[j + 1]], wa[i])
            lb[i, j] = s1 if s1 > s2 else s2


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
            # gap between the boxes per axis (branch-free; boxes have min <= max)
            ex = max(max(cb[e, 0] - ca[c, 1], ca[c, 0] - cb[e, 1]), 0.0)
            ey = max(max(cb[e, 2] - ca[c, 3], ca[c, 2] - cb[e, 3]), 0.0)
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
def _table_shift(n: int, m: int) -> tuple[int, int]:  # pragma: no cover - jitted
    """Block size (as a shift) and block count of the (n rows) x (m columns)
    bound table: blocks of _CHUNK points, coarser when the table would exceed
    _TABLE_CELLS (memory stays bounded for very long tracks)."""
    sh = _CHUNK_SHIFT
    nblk = (m + (1 << sh) - 1) >> sh
    while n * nblk > _TABLE_CELLS and nblk > 1:
        sh += 1
        nblk = (m + (1 << sh) - 1) >> sh
    return sh, nblk


@nb.njit(cache=True, nogil=True)
def _buf_size(q: int, oq: IntArray, ot: IntArray) -> int:  # pragma: no cover - jitted
    """Scratch floats :func:`_eval_pair` needs for query q against any target."""
    lq = oq[q + 1] - oq[q]
    need = 0
    for t in range(ot.size - 1):
        lt = ot[t + 1] - ot[t]
        n = max(lq, lt)
        _, nblk = _table_shift(n, min(lq, lt))
        v = n + 1 + n * nblk + 4 * nblk
        if v > need:
            need = v
    return need


@nb.njit(cache=True, nogil=True)
def _merge_boxes(cb: FloatArray, levels: int, out: FloatArray) -> None:  # pragma: no cover - jitted
    """Boxes of ``2**levels`` consecutive boxes of ``cb``, into ``out``."""
    g = 1 << levels
    for c in range(out.shape[0]):
        s = c * g
        e = min(s + g, cb.shape[0])
        out[c, 0] = cb[s:e, 0].min()
        out[c, 1] = cb[s:e, 1].max()
        out[c, 2] = cb[s:e, 2].min()
        out[c, 3] = cb[s:e, 3].max()


@nb.njit(cache=True, nogil=True)
def _eval_pair(  # pragma: no cover - jitted
    q: int, t: int, prune: bool, thr: float,
    qx: FloatArray, qy: FloatArray, oq: IntArray, qch: FloatArray, qco: IntArray,
    tx: FloatArray, ty: FloatArray, ot: IntArray, tch: FloatArray, tco: IntArray,
    buf: FloatArray,
) -> tuple[float, float]:
    """Squared DTW of query q and target t if it is at most ``thr``.

    Returns ``(d, lb)``: d is the squared DTW, inf if the DP was abandoned above
    ``thr``, or -1 if a lower bound already exceeds ``thr``; lb is the best
    lower bound found (0 if none). The DP runs with the longer track as rows
    (DTW is symmetric bit for bit: the same minima of the same sums). ``buf``
    is scratch space of at least :func:`_buf_size` floats.
    """
    sq = oq[q]
    eq = oq[q + 1]
    st = ot[t]
    et = ot[t + 1]
    qc = qch[qco[q]:qco[q + 1]]
    tc = tch[tco[t]:tco[t + 1]]
    if eq - sq >= et - st:
        ax, ay, ach, bx, by, bch = qx[sq:eq], qy[sq:eq], qc, tx[st:et], ty[st:et], tc
    else:
        ax, ay, ach, bx, by, bch = tx[st:et], ty[st:et], tc, qx[sq:eq], qy[sq:eq], qc
    if not prune:
        return _dtw_sq_full(ax, ay, bx, by), 0.0
    floor = buf[:ax.size + 1]
    lbv = _chunk_lb(bx.size, bch, ach, thr, floor)  # what the columns cost at least
    if lbv > thr:
        return -1.0, lbv
    v = _chunk_lb(ax.size, ach, bch, thr, floor)  # the rows (floor kept for the table)
    if v > lbv:
        lbv = v
    if lbv > thr:
        return -1.0, lbv
    n = ax.size
    sh, nblk = _table_shift(n, bx.size)
    fut = buf[n + 1:n + 1 + n * nblk].reshape((n, nblk))
    if sh > _CHUNK_SHIFT:
        cbk = buf[n + 1 + n * nblk:n + 1 + n * nblk + 4 * nblk].reshape((nblk, 4))
        _merge_boxes(bch, sh - _CHUNK_SHIFT, cbk)
    else:
        cbk = bch
    v = _future_table(ax, ay, cbk, bx.size, thr, floor, fut, sh)
    if v > lbv:
        lbv = v
    if lbv > thr:
        return -1.0, lbv
    return _dtw_sq(ax, ay, bx, by, thr, fut, sh), lbv


@nb.njit(cache=True, nogil=True)
def _query_bounds(  # pragma: no cover - jitted
    q: int, prune: bool, lb: FloatArray, exact: FloatArray, known: FloatArray,
    qx: FloatArray, qy: FloatArray, oq: IntArray, tx: FloatArray, ty: FloatArray, ot: IntArray,
) -> tuple[FloatArray, IntArray, float]:
    """Best lower bound per target (exact value where known), the targets in
    increasing bound order, and the starting threshold: the smallest known
    exact value or straight-path upper bound of the first few targets."""
    nt = lb.shape[1]
    bnd = np.empty(nt)
    best = _INF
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
    order = np.argsort(bnd, kind="mergesort")
    if prune:
        sq = oq[q]
        eq = oq[q + 1]
        for k in range(min(_SEEDS, nt)):
            t = order[k]
            v = _linear_path_sq(qx[sq:eq], qy[sq:eq], tx[ot[t]:ot[t + 1]], ty[ot[t]:ot[t + 1]])
            if v < best:
                best = v
    return bnd, order, best


@nb.njit(cache=True, nogil=True)
def _work_estimate(  # pragma: no cover - jitted
    queries: IntArray, lb: FloatArray, exact: FloatArray, known: FloatArray,
    qx: FloatArray, qy: FloatArray, oq: IntArray, tx: FloatArray, ty: FloatArray, ot: IntArray,
) -> FloatArray:
    """Rough cost of each query's search, to share the queries among threads:
    the DP cells of the targets whose bound is below its starting threshold."""
    est = np.zeros(queries.size)
    for r in range(queries.size):
        q = queries[r]
        bnd, _, best = _query_bounds(q, True, lb, exact, known, qx, qy, oq, tx, ty, ot)
        lq = oq[q + 1] - oq[q]
        for t in range(ot.size - 1):
            if bnd[t] <= best and exact[q, t] != exact[q, t]:
                est[r] += lq * (ot[t + 1] - ot[t])
    return est


@nb.njit(cache=True, nogil=True)
def _nn_many(  # pragma: no cover - jitted
    queries: IntArray, prune: bool,
    qx: FloatArray, qy: FloatArray, oq: IntArray, qch: FloatArray, qco: IntArray,
    tx: FloatArray, ty: FloatArray, ot: IntArray, tch: FloatArray, tco: IntArray,
    lb: FloatArray, exact: FloatArray, known: FloatArray, buf: FloatArray,
) -> int:
    """Nearest target of each of ``queries`` by squared DTW, one after the other
    (without the GIL: worker threads run these concurrently).

    ``lb[q, t]`` bounds the squared DTW, ``exact[q, t]`` holds it where known
    (NaN otherwise) and ``known[q, t]`` a lower bound learnt from an abandoned
    DP; both are updated in place, each query only in its own row, so the
    result does not depend on which thread runs which query when. Per query,
    targets are visited in increasing bound order, so the search stops at the
    first bound above the best distance so far. ``buf``: at least
    :func:`_buf_size` floats for every query. Returns the number of DPs run.
    """
    n_dp = 0
    for r in range(queries.size):
        n_dp += _nn_query(queries[r], prune, qx, qy, oq, qch, qco, tx, ty, ot, tch, tco, lb, exact, known, buf)
    return n_dp


@nb.njit(cache=True, nogil=True)
def _max_buf_size(queries: IntArray, oq: IntArray, ot: IntArray) -> int:  # pragma: no cover - jitted
    """:func:`_buf_size` of the neediest of ``queries``."""
    need = 0
    for r in range(queries.size):
        need = max(need, _buf_size(queries[r], oq, ot))
    return need


@nb.njit(cache=True, nogil=True)
def _nn_query(  # pragma: no cover - jitted
    q: int, prune: bool,
    qx: FloatArray, qy: FloatArray, oq: IntArray, qch: FloatArray, qco: IntArray,
    tx: FloatArray, ty: FloatArray, ot: IntArray, tch: FloatArray, tco: IntArray,
    lb: FloatArray, exact: FloatArray, known: FloatArray, buf: FloatArray,
) -> int:
    """The nearest-neighbour search of one query (see :func:`_nn_many`);
    returns the number of DPs run."""
    nt = ot.size - 1
    n_dp = 0
    bnd, order, best = _query_bounds(q, prune, lb, exact, known, qx, qy, oq, tx, ty, ot)
    for k in range(nt):
        t = order[k]
        if exact[q, t] == exact[q, t]:
            continue
        thr = _INF
        if prune:
            thr = best * (1.0 + _SLACK) + 1e-300
            if bnd[t] > thr:
                break  # sorted: no later target can be as close
        d, lbv = _eval_pair(q, t, prune, thr, qx, qy, oq, qch, qco, tx, ty, ot, tch, tco, buf)
        if lbv > known[q, t]:
            known[q, t] = lbv
        if d < 0.0:
            continue
        n_dp += 1
        if d == _INF:
            known[q, t] = thr  # abandoned: the exact value exceeds thr
        else:
            exact[q, t] = d
            if d < best:
                best = d
    return n_dp


@nb.njit(cache=True, parallel=True)
def _nn_wide(  # pragma: no cover - jitted
    q: int, prune: bool, batch: int,
    qx: FloatArray, qy: FloatArray, oq: IntArray, qch: FloatArray, qco: IntArray,
    tx: FloatArray, ty: FloatArray, ot: IntArray, tch: FloatArray, tco: IntArray,
    lb: FloatArray, exact: FloatArray, known: FloatArray,
) -> int:
    """Like :func:`_nn_pass` for one (long) query, with its candidates evaluated
    ``batch`` at a time in parallel. Each batch uses the threshold of its start,
    so the outcome does not depend on thread timing."""
    nt = ot.size - 1
    bnd, order, best = _query_bounds(q, prune, lb, exact, known, qx, qy, oq, tx, ty, ot)
    cand = np.empty(batch, dtype=np.int64)
    res = np.empty(batch)
    resl = np.empty(batch)
    bufs = np.empty((batch, _buf_size(q, oq, ot)))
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
            res[r], resl[r] = _eval_pair(q, cand[r], prune, thr, qx, qy, oq, qch, qco, tx, ty, ot, tch, tco, bufs[r])
        for r in range(c):
            d = res[r]
            t = cand[r]
            if resl[r] > known[q, t]:
                known[q, t] = resl[r]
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


def _run_queries(
    queries: IntArray, pool: ThreadPoolExecutor | None, threads: int, prune: bool, qs: tuple[FloatArray, FloatArray, IntArray, FloatArray, IntArray],
    ts: tuple[FloatArray, FloatArray, IntArray, FloatArray, IntArray], lb: FloatArray, exact: FloatArray,
    known: FloatArray,
) -> int:
    """Run the searches of ``queries`` on ``threads`` threads (this one and
    ``threads - 1`` of ``pool``) that take the next task as they finish
    (dynamic scheduling: numba's parallel loops split their range statically,
    which leaves a thread idle when one query costs as much as all the others,
    and their waiting threads spin, which costs CPU time on a busy machine). Tasks:
    queries in decreasing estimated work, the big ones alone, small ones grouped.
    Returns the number of DPs run."""
    if queries.size == 0:
        return 0
    need = _max_buf_size(queries, qs[2], ts[2])
    if pool is None or queries.size == 1:
        return int(_nn_many(queries, prune, *qs, *ts, lb, exact, known, np.empty(need)))
    est = _work_estimate(queries, lb, exact, known, qs[0], qs[1], qs[2], ts[0], ts[1], ts[2]) + 1.0
    order = np.argsort(-est, kind="stable")
    target = float(est.sum()) / (16 * threads)
    tasks: list[IntArray] = []
    start = 0
    acc = 0.0
    for k, r in enumerate(order.tolist()):
        acc += float(est[r])
        if acc >= target or k == order.size - 1:
            tasks.append(np.ascontiguousarray(queries[order[start:k + 1]]))
            start = k + 1
            acc = 0.0
    lock = threading.Lock()
    pending = iter(tasks)

    def worker() -> int:
        buf = np.empty(need)
        n = 0
        while True:
            with lock:
                task = next(pending, None)
            if task is None:
                return n
            n += int(_nn_many(task, prune, *qs, *ts, lb, exact, known, buf))

    futures = [pool.submit(worker) for _ in range(threads - 1)]
    n_dp = worker()
    return n_dp + sum(f.result() for f in futures)


_Side = tuple[FloatArray, FloatArray, IntArray, FloatArray, IntArray]


def _packed_sets(
    a: list[FloatArray] | tuple[FloatArray, IntArray],
    b: list[FloatArray] | tuple[FloatArray, IntArray],
) -> tuple[FloatArray, IntArray, FloatArray, IntArray]:
    """Both track sets as ``(points (sum L, 2), offsets (N + 1,))``, checked non-empty.

    Raises:
        MetricError: a set has no track, or one of its tracks has no point.
    """
    pa, oa = a if isinstance(a, tuple) else _pack(a)
    pb, ob = b if isinstance(b, tuple) else _pack(b)
    na, nb_ = oa.size - 1, ob.size - 1
    if na == 0 or nb_ == 0:
        raise MetricError(f"DTW between empty track sets ({na} and {nb_} tracks)")
    for name, o in (("a", oa), ("b", ob)):
        if np.any(np.diff(o) < 1):
            raise MetricError(f"DTW: a track of set {name} has no points")
    return pa, oa, pb, ob


def _fill_coarse_bounds(
    lb: FloatArray, sa: _Side, wa: FloatArray, sb: _Side, wb: FloatArray,
    pool: ThreadPoolExecutor | None, threads: int,
) -> None:
    """Fill ``lb`` (N_A, N_B) with the all-pairs coarse lower bounds, rows split over the pool.

    ``sa`` / ``sb`` are a set's ``(x, y, offsets, chunk boxes, chunk offsets)``
    and ``wa`` / ``wb`` its per-track bounding boxes, from :func:`_boxes`.
    """
    na = lb.shape[0]
    rows = np.linspace(0, na, min(na, 4 * threads) + 1).astype(np.int64)
    coarse = (*sa, wa, *sb, wb, lb)
    if pool is None:
        _coarse_bounds(0, na, *coarse)
    else:
        list(pool.map(lambda k: _coarse_bounds(int(rows[k]), int(rows[k + 1]), *coarse), range(rows.size - 1)))


def _search_pass(
    qs: _Side, ts: _Side, lbm: FloatArray, ex: FloatArray, kn: FloatArray,
    pool: ThreadPoolExecutor | None, threads: int, prune: bool, block: int,
    progress: Callable[[int], object] | None, done: int,
) -> tuple[int, int]:
    """Each query track of ``qs`` finds its nearest track of ``ts``.

    ``lbm`` / ``ex`` / ``kn`` are the (N_q, N_t) bounds, exact squared values
    (NaN = not computed) and known-bound tables, updated in place; ``done``
    is the count of tracks finished before this pass (for ``progress``).

    Returns:
        ``(DPs run, tracks finished including earlier passes)``.
    """
    n_eval = 0
    lens = np.diff(qs[2])
    # a long query can dominate a pass: with many threads, give it all of them
    # (candidate batches); with few, the dynamic task queue balances better
    wide = lens * float(np.mean(np.diff(ts[2]))) > _WIDE_CELLS
    if threads < _WIDE_THREADS:
        wide[:] = False
    narrow = np.flatnonzero(~wide)
    step = block if progress is not None else max(narrow.size, 1)
    for q0 in range(0, narrow.size, step):
        chunk = narrow[q0:q0 + step]
        n_eval += _run_queries(chunk, pool, threads, prune, qs, ts, lbm, ex, kn)
        done += chunk.size
        if progress is not None:
            progress(done)
    for q in np.flatnonzero(wide):
        n_eval += int(_nn_wide(int(q), prune, 2 * threads, *qs, *ts, lbm, ex, kn))
        done += 1
        if progress is not None:
            progress(done)
    return n_eval, done


def _nearest(exact: FloatArray, n_eval: int) -> MinDTW:
    """Row and column minima of the (N_A, N_B) squared DTW table (NaN = pruned) as a :class:`MinDTW`."""
    na, nb_ = exact.shape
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
    pa, oa, pb, ob = _packed_sets(a, b)
    na, nb_ = oa.size - 1, ob.size - 1
    ax, ay = np.ascontiguousarray(pa[:, 0]), np.ascontiguousarray(pa[:, 1])
    bx, by = np.ascontiguousarray(pb[:, 0]), np.ascontiguousarray(pb[:, 1])
    cha, coa, wa = _boxes(ax, ay, oa)
    chb, cob, wb = _boxes(bx, by, ob)
    sa: _Side = (ax, ay, oa, cha, coa)
    sb: _Side = (bx, by, ob, chb, cob)
    torch_threads = _torch_threads()
    threads = nb.get_num_threads()
    pool = ThreadPoolExecutor(max_workers=threads - 1) if threads > 1 else None
    try:
        lb = np.empty((na, nb_))
        _fill_coarse_bounds(lb, sa, wa, sb, wb, pool, threads)
        exact = np.full((na, nb_), np.nan)
        known = np.zeros((na, nb_))
        n_eval = 0
        done = 0
        # pass 1: each track of A finds its nearest track of B; pass 2: the other way,
        # reusing every exact value and every bound learnt in pass 1 (transposed views)
        for qs, ts, lbm, ex, kn in ((sa, sb, lb, exact, known), (sb, sa, lb.T, exact.T, known.T)):
            n, done = _search_pass(qs, ts, lbm, ex, kn, pool, threads, prune, block, progress, done)
            n_eval += n
    finally:
        if pool is not None:
            pool.shutdown()
        _restore_torch_threads(torch_threads)
    return _nearest(exact, n_eval)


def _torch_threads() -> int | None:
    """torch's intra-op thread count if torch is loaded (never imported here: metrics are torch-free)."""
    torch = sys.modules.get("torch")
    return None if torch is None else int(torch.get_num_threads())


def _restore_torch_threads(n: int | None) -> None:
    """Undo what numba's OpenMP threading layer does to torch: launching it sets the process's OpenMP
    thread count (shared with torch) to numba's, which changed a caller's ``torch.set_num_threads(1)``
    to 2 on this machine, and with it the last bits of every later ``generate`` in the process."""
    torch = sys.modules.get("torch")
    if n is not None and torch is not None and torch.get_num_threads() != n:
        torch.set_num_threads(n)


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
    return float(np.sqrt(_dtw_sq_full(sx, sy, tx, ty)))
