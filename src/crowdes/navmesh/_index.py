"""Search structures a :class:`NavMesh` precomputes from its triangles (private).

Islands, border edges, the point-location grid, the reflex corners (the
only points where shortest paths bend), their visibility graph with
all-pairs shortest distances, and the border-ring representatives of the
visibility classification. Pure functions of the mesh arrays: ``V`` (n, 2)
float64 vertices (world units), ``T`` (F, 3) int64 counter-clockwise
triangles, ``N`` (F, 3) int64 neighbours (-1 on the border).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.sparse.csgraph import shortest_path as _csgraph_shortest_path

from crowdes._types import FloatArray, IntArray
from crowdes.errors import NavMeshError
from crowdes.navmesh import _kernels as K

__all__: list[str] = []

Grid = tuple[float, float, float, int, int, IntArray, IntArray]
"""``(x0, y0, cell size, nx, ny, CSR start, CSR triangle items)`` of the point-location grid."""


class Corners(NamedTuple):
    """The reflex corners of the walkable domain (interior angle >= pi, with slack for collinear ones).

    Attributes:
        nv: (R,) vertex index of each corner.
        wedge_of: (R,) index of each corner's border wedge in ``fan_start``.
        pos: (R, 2) corner positions.
        prev: (R, 2) previous border vertex of each corner (walkable side on the left).
        next: (R, 2) next border vertex of each corner.
        comp: (R,) island id of each corner.
        fan_start: (W + 1,) CSR start of each border wedge's triangle fan.
        fan: triangles of the fans, in order around their vertex.
        vn_start: (n_vertices + 1,) CSR start of each vertex's corners (a pinch vertex has two).
        vn: corner indices, grouped by vertex.
    """

    nv: IntArray
    wedge_of: IntArray
    pos: FloatArray
    prev: FloatArray
    next: FloatArray
    comp: IntArray
    fan_start: IntArray
    fan: IntArray
    vn_start: IntArray
    vn: IntArray


def triangle_areas(V: FloatArray, T: IntArray) -> FloatArray:
    """(F,) signed triangle areas (square world units).

    Raises:
        NavMeshError: a triangle is clockwise or degenerate.
    """
    a, b, c = V[T[:, 0]], V[T[:, 1]], V[T[:, 2]]
    area: FloatArray = 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))
    if np.any(area <= 0):
        raise NavMeshError("triangles must be counter-clockwise with positive area")
    return area


def islands(N: IntArray) -> tuple[int, IntArray]:
    """``(number of islands, (F,) int64 island id of each triangle)`` from the neighbours."""
    F = len(N)
    ti = np.repeat(np.arange(F), 3)
    tj = N.ravel()
    ok = tj >= 0
    graph = coo_matrix((np.ones(int(ok.sum())), (ti[ok], tj[ok])), shape=(F, F)).tocsr()
    n_comp, labels = connected_components(graph, directed=False)
    return int(n_comp), labels.astype(np.int64)


def border(T: IntArray, N: IntArray, comp: IntArray) -> tuple[IntArray, IntArray, IntArray]:
    """Border edges: ``(E, 2)`` vertex pairs (interior on the left), their (E,) triangles and islands."""
    bt, bi = np.nonzero(N < 0)
    bedges = np.ascontiguousarray(np.stack([T[bt, (bi + 1) % 3], T[bt, (bi + 2) % 3]], axis=1).astype(np.int64))
    btri = np.ascontiguousarray(bt.astype(np.int64))
    return bedges, btri, np.ascontiguousarray(comp[bt])


def extent(V: FloatArray) -> tuple[FloatArray, FloatArray, float]:
    """``(lower corner (2,), upper corner (2,), scale)``: the bounding box and its longer side (> 0)."""
    lo = V.min(axis=0)
    hi = V.max(axis=0)
    return lo, hi, float(max(hi[0] - lo[0], hi[1] - lo[1], 1e-300))


def point_grid(V: FloatArray, T: IntArray, lo: FloatArray, hi: FloatArray, scale: float, eps: float) -> Grid:
    """The point-location grid over the bounding box ``lo``..``hi``: about two cells per triangle."""
    F = len(T)
    ext = np.maximum(hi - lo, 1e-12 * scale)
    cs = math.sqrt(float(ext[0] * ext[1]) / (2.0 * F)) if F > 0 else scale
    cs = max(cs, scale / 4096.0)
    x0 = float(lo[0] - 2 * eps)
    y0 = float(lo[1] - 2 * eps)
    nx = int((hi[0] + 2 * eps - x0) / cs) + 1
    ny = int((hi[1] + 2 * eps - y0) / cs) + 1
    start, items = K.build_grid(V, T, x0, y0, cs, nx, ny, 2 * eps)
    return (x0, y0, cs, nx, ny, start, items)


def reflex_corners(V: FloatArray, T: IntArray, N: IntArray, comp: IntArray) -> Corners:
    """The reflex corners of the mesh (see :class:`Corners`); ``comp`` is the (F,) island of each triangle."""
    wv, wp, wn, wa, fan_start, fan = K.boundary_wedges(V, T, N)
    keep = np.flatnonzero(wa >= math.pi - 1e-9)
    nv = np.ascontiguousarray(wv[keep])
    fan_first = fan[fan_start[keep]] if len(keep) else np.zeros(0, np.int64)
    # corners of each vertex (CSR): a pinch vertex has two
    order = np.argsort(nv, kind="stable")
    counts = np.bincount(nv, minlength=len(V))
    return Corners(
        nv=nv,
        wedge_of=np.ascontiguousarray(keep.astype(np.int64)),
        pos=np.ascontiguousarray(V[nv]),
        prev=np.ascontiguousarray(V[wp[keep]]),
        next=np.ascontiguousarray(V[wn[keep]]),
        comp=np.ascontiguousarray(comp[fan_first].astype(np.int64)),
        fan_start=fan_start,
        fan=fan,
        vn_start=np.concatenate([[0], np.cumsum(counts)]).astype(np.int64),
        vn=np.ascontiguousarray(order.astype(np.int64)),
    )


def all_on_border(n_vertices: int, T: IntArray, bedges: IntArray) -> bool:
    """Whether every vertex the triangles use lies on the border (no Steiner points).

    Triangular expansion needs this (true for meshes built here); other
    meshes use straight walks.
    """
    on_border = np.zeros(n_vertices, bool)
    on_border[bedges.ravel()] = True
    used = np.zeros(n_vertices, bool)
    used[T.ravel()] = True
    return bool(np.all(on_border[used]))


def corner_graph(
    c: Corners, use_expansion: bool, V: FloatArray, T: IntArray, N: IntArray
) -> tuple[FloatArray, np.ndarray, int]:
    """All-pairs shortest distances over the corners' visibility graph.

    Returns:
        ``(D, nxt, E)``: (R, R) float distances (inf across islands); (R, R)
        int32 ``nxt[a, b]``, the corner after ``a`` on the path ``a -> b``;
        the number of graph edges.
    """
    R = len(c.nv)
    if not R:
        return np.zeros((0, 0)), np.zeros((0, 0), np.int32), 0
    ei, ej, ew = K.node_graph(
        c.nv, c.pos, c.prev, c.next, c.comp, c.fan_start, c.fan,
        c.wedge_of, c.vn_start, c.vn, use_expansion, V, T, N,
    )
    ew = np.maximum(ew, 1e-300)  # csgraph drops explicit zeros
    g = coo_matrix((ew, (ei, ej)), shape=(R, R)).tocsr()
    D, pred = _csgraph_shortest_path(g, method="D", directed=False, return_predecessors=True)
    # next corner after a on the path a -> b is a's predecessor on b -> a
    return np.ascontiguousarray(D), np.ascontiguousarray(pred.T.astype(np.int32)), len(ei)


def ring_representatives(bedges: IntArray, n_vertices: int) -> IntArray:
    """A few vertices of every border ring (all of a ring that has a pinch vertex).

    The (triangle, corner) visibility classification must detect a hole
    lying wholly inside a convex region; testing five vertices per ring
    suffices, since at most four of them can be excluded as the region's own
    corners.
    """
    if len(bedges) == 0:
        return np.zeros(0, np.int64)
    a, b = bedges[:, 0], bedges[:, 1]
    g = coo_matrix((np.ones(len(a)), (a, b)), shape=(n_vertices, n_vertices))
    _, lab = connected_components(g, directed=False)
    verts = np.unique(bedges)
    deg = np.bincount(bedges.ravel(), minlength=n_vertices)
    out: list[np.ndarray] = []
    ring_of = lab[verts]
    order = np.argsort(ring_of, kind="stable")
    verts = verts[order]
    ring_of = ring_of[order]
    cuts = np.flatnonzero(np.diff(ring_of)) + 1
    for group in np.split(verts, cuts):
        out.append(group if np.any(deg[group] > 2) else group[:5])
    return np.ascontiguousarray(np.concatenate(out).astype(np.int64))
