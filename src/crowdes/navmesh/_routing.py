"""Exact shortest-path routing of a :class:`NavMesh` (private).

A query pair that sees each other walks straight; any other pair goes
start -> first corner -> ... -> last corner -> goal, where the corners are
the mesh's reflex corners, the start's visible corners are found by
straight walks / triangular expansion and each goal's table of distances
(goal -> every corner) is cached per goal (an LRU on the mesh). All points
are world coordinates, (M, 2) float64, already located (``TS`` / ``TG``
their triangles) and on one island per pair.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from crowdes._types import FloatArray, IntArray
from crowdes.navmesh import _kernels as K

if TYPE_CHECKING:
    from crowdes.navmesh._mesh import NavMesh

__all__: list[str] = []

_CHUNK = 8192  # queries per kernel call (bounds the per-goal table memory)
_NUDGE = 1e-9  # relative barycentric margin that keeps query points off edges


def route(
    nav: NavMesh, S: FloatArray, G: FloatArray, TS: IntArray, TG: IntArray
) -> tuple[IntArray, IntArray, FloatArray, FloatArray, FloatArray]:
    """Located, same-island pairs -> ``(first corner, last corner, length, S', G')``.

    Args:
        nav: The mesh.
        S: (M, 2) starts.
        G: (M, 2) goals.
        TS: (M,) triangle of each start.
        TG: (M,) triangle of each goal.

    Returns:
        (M,) int64 first and last corner of each path (-1 for a straight one),
        (M,) path lengths (world units), and the (M, 2) starts and goals
        nudged off triangle edges (the points the lengths are measured from).
    """
    V, T, N = nav.vertices, nav.triangles, nav.neighbors
    S = K.nudge_inside(S, TS, V, T, _NUDGE)
    G = K.nudge_inside(G, TG, V, T, _NUDGE)
    M = len(S)
    A = np.full(M, -1, np.int64)
    B = np.full(M, -1, np.int64)
    L = np.hypot(G[:, 0] - S[:, 0], G[:, 1] - S[:, 1])
    direct = K.direct_visible(S, TS, G, TG, V, T, N)
    idx = np.flatnonzero(~direct)
    for c0 in range(0, len(idx), _CHUNK):
        sub = idx[c0 : c0 + _CHUNK]
        a, b, ln = _route_blocked(nav, S[sub], TS[sub], G[sub], TG[sub])
        A[sub] = a
        B[sub] = b
        L[sub] = ln
    return A, B, L, S, G


def _route_blocked(
    nav: NavMesh, S: FloatArray, TS: IntArray, G: FloatArray, TG: IntArray
) -> tuple[IntArray, IntArray, FloatArray]:
    """Pairs that do not see each other -> (first corner, last corner, length)."""
    R = len(nav._nv)
    if R == 0:  # convex islands: every pair sees each other (numerically blocked: inf)
        return np.full(len(S), -1), np.full(len(S), -1), np.full(len(S), np.inf)
    # distinct goals by their bytes (np.unique(axis=0) costs ~3x more at rollout sizes);
    # their order does not matter: each goal's table is computed on its own
    rows = np.ascontiguousarray(G).view(np.dtype((np.void, 2 * G.itemsize))).reshape(-1)
    _, first, inv = np.unique(rows, return_index=True, return_inverse=True)
    G_u = G[first]
    inv = inv.reshape(-1)
    TG_u = np.empty(len(G_u), np.int64)
    TG_u[inv] = TG
    rows_dg, rows_last = _goal_rows(nav, G_u, TG_u)
    scomp = nav.triangle_components[TS]
    A, B, L = K.first_hops(
        S, TS, scomp, inv.astype(np.int64), rows_dg, rows_last, nav._nv, nav._np,
        nav._nprev, nav._nnext, nav._ncomp, *vis_args(nav),
    )
    return A, B, L


def _goal_rows(nav: NavMesh, G_u: FloatArray, TG_u: IntArray) -> tuple[FloatArray, IntArray]:
    """Each distinct goal's table: (U, R) distance to every corner and (U, R) int64 last corner.

    Tables come from the mesh's goal cache when there; the others are
    computed in one kernel call and cached (least recently used dropped first).
    """
    R = len(nav._nv)
    rows_dg = np.empty((len(G_u), R))
    rows_last = np.empty((len(G_u), R), np.int64)
    missing = []
    for u in range(len(G_u)):
        key = G_u[u].tobytes()
        hit = nav._goal_cache.get(key)
        if hit is None:
            missing.append(u)
        else:
            nav._goal_cache.move_to_end(key)
            rows_dg[u], rows_last[u] = hit
    if missing:
        mi = np.asarray(missing, np.int64)
        gcomp = nav.triangle_components[TG_u[mi]]
        dg, last = K.goal_tables(
            np.ascontiguousarray(G_u[mi]), np.ascontiguousarray(TG_u[mi]), gcomp, nav._nv,
            nav._np, nav._nprev, nav._nnext, nav._ncomp, nav._D,
            nav._vn_start, nav._vn, nav._use_expansion, *vis_args(nav),
        )
        rows_dg[mi] = dg
        rows_last[mi] = last
        for k, u in enumerate(mi):
            nav._goal_cache[G_u[u].tobytes()] = (dg[k].copy(), last[k].copy())  # no views: free the batch
        while len(nav._goal_cache) > nav._goal_cache_max:
            nav._goal_cache.popitem(last=False)
    return rows_dg, rows_last


def vis_args(nav: NavMesh) -> tuple[Any, ...]:
    """The visibility-test arguments every routing kernel takes, in their order."""
    return (
        nav._cstate, nav._use_state, nav._fan_start, nav._fan, nav._wedge_of, nav._bverts,
        nav.vertices, nav.triangles, nav.neighbors,
    )


def polyline(nav: NavMesh, start: FloatArray, goal: FloatArray, a: int, b: int) -> FloatArray:
    """(K, 2) the path ``start`` -> corners ``a`` .. ``b`` -> ``goal`` (K >= 2).

    Args:
        nav: The mesh.
        start: (2,) routed start (as :func:`route` returns it).
        goal: (2,) routed goal.
        a: First corner of the path, -1 for a straight one.
        b: Last corner of the path.

    Returns:
        The vertices with consecutive duplicates dropped (the goal always
        kept); a start equal to its goal gives that point twice.
    """
    pts = [start]
    if a >= 0:
        cur = a
        for _ in range(len(nav._nv) + 1):
            pts.append(nav._np[cur])
            if cur == b:
                break
            cur = int(nav._nxt[cur, b])
    pts.append(goal)
    path = np.asarray(pts, dtype=np.float64)
    keep = np.ones(len(path), bool)
    keep[1:] = np.any(np.diff(path, axis=0) != 0, axis=1)
    keep[-1] = True
    path = path[keep]
    if len(path) == 1:
        path = np.vstack([path, path])
    return path
