"""Numba kernels of the navigation mesh (private).

Conventions: ``V`` (n_vertices, 2) float64 vertex coordinates; ``T`` (F, 3)
int64 counter-clockwise triangles; ``N`` (F, 3) int64 neighbours, ``N[t, i]``
being the triangle across the edge opposite ``T[t, i]`` (``-1`` on the
boundary). "Nodes" are the reflex corners of the walkable domain (interior
angle >= pi), the only places where a Euclidean shortest path can bend.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__: list[str] = []

_INF = np.inf


@njit(cache=True, inline="always")
def _orient(ax: float, ay: float, bx: float, by: float, cx: float, cy: float) -> float:
    # > 0 when c is left of the directed line a->b (counter-clockwise turn).
    return (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)


# ------------------------------------------------------------------ building
@njit(cache=True)
def delaunay_flip(V: np.ndarray, T: np.ndarray, N: np.ndarray, max_passes: int, hmin: float) -> int:
    """Lawson edge flips in place until every interior edge is locally Delaunay.

    Boundary edges (``N == -1``) are the constraints, so the result is the
    constrained Delaunay triangulation of the polygon; its well-shaped
    triangles keep point location and straight walks short. A flip is only
    made when both new triangles are higher than ``hmin``.
    """
    total = 0
    for _ in range(max_passes):
        flips = 0
        for t in range(T.shape[0]):
            for i in range(3):
                u = N[t, i]
                if u < 0:
                    continue
                a = T[t, i]
                b = T[t, (i + 1) % 3]
                c = T[t, (i + 2) % 3]
                j = -1
                for k in range(3):
                    if N[u, k] == t:
                        j = k
                if j < 0:
                    continue
                d = T[u, j]
                adx = V[a, 0] - V[d, 0]
                ady = V[a, 1] - V[d, 1]
                bdx = V[b, 0] - V[d, 0]
                bdy = V[b, 1] - V[d, 1]
                cdx = V[c, 0] - V[d, 0]
                cdy = V[c, 1] - V[d, 1]
                det = (
                    (adx * adx + ady * ady) * (bdx * cdy - cdx * bdy)
                    + (bdx * bdx + bdy * bdy) * (cdx * ady - adx * cdy)
                    + (cdx * cdx + cdy * cdy) * (adx * bdy - bdx * ady)
                )
                s = max(abs(adx), abs(ady), abs(bdx), abs(bdy), abs(cdx), abs(cdy))
                if det <= 1e-10 * s * s * s * s:
                    continue
                # The flip must give two proper counter-clockwise triangles.
                o1 = _orient(V[a, 0], V[a, 1], V[b, 0], V[b, 1], V[d, 0], V[d, 1])
                o2 = _orient(V[a, 0], V[a, 1], V[d, 0], V[d, 1], V[c, 0], V[c, 1])
                if o1 <= 3.0 * hmin * s or o2 <= 3.0 * hmin * s:
                    continue
                n_ca = N[t, (i + 1) % 3]
                n_ab = N[t, (i + 2) % 3]
                n_bd = N[u, (j + 1) % 3]
                n_dc = N[u, (j + 2) % 3]
                T[t, 0] = a
                T[t, 1] = b
                T[t, 2] = d
                N[t, 0] = n_bd
                N[t, 1] = u
                N[t, 2] = n_ab
                T[u, 0] = a
                T[u, 1] = d
                T[u, 2] = c
                N[u, 0] = n_dc
                N[u, 1] = n_ca
                N[u, 2] = t
                if n_bd >= 0:
                    for k in range(3):
                        if N[n_bd, k] == u:
                            N[n_bd, k] = t
                if n_ca >= 0:
                    for k in range(3):
                        if N[n_ca, k] == t:
                            N[n_ca, k] = u
                flips += 1
                break  # triangle t changed: continue with the next one
        total += flips
        if flips == 0:
            break
    return total


@njit(cache=True)
def split_t_junctions(V: np.ndarray, T: np.ndarray, N: np.ndarray, eps: float) -> tuple[np.ndarray, int]:
    """Make a triangulation conforming: split every triangle whose unpaired edge
    passes through another vertex (ear-clipping engines drop collinear ring
    points and leave such T-junctions). One split per triangle per call;
    returns the new (F', 3) triangles and the number of splits."""
    F = T.shape[0]
    cand = np.zeros(V.shape[0], np.bool_)
    for t in range(F):
        for i in range(3):
            if N[t, i] < 0:
                cand[T[t, (i + 1) % 3]] = True
                cand[T[t, (i + 2) % 3]] = True
    cv = np.flatnonzero(cand)
    # candidates sorted by x: each edge only scans those inside its x-range
    cv = cv[np.argsort(V[cv, 0])]
    cx = V[cv, 0].copy()
    out = np.empty((2 * F, 3), np.int64)
    m_out = 0
    n_split = 0
    for t in range(F):
        done = False
        for i in range(3):
            if done or N[t, i] >= 0:
                continue
            c = T[t, i]
            a = T[t, (i + 1) % 3]
            b = T[t, (i + 2) % 3]
            ax, ay = V[a, 0], V[a, 1]
            dx = V[b, 0] - ax
            dy = V[b, 1] - ay
            ll = dx * dx + dy * dy
            if ll <= 0.0:
                continue
            length = np.sqrt(ll)
            best = -1
            bestd = 2.0
            k0 = np.searchsorted(cx, min(ax, V[b, 0]) - eps)
            k1 = np.searchsorted(cx, max(ax, V[b, 0]) + eps, side="right")
            for k in range(k0, k1):
                m = cv[k]
                if m == a or m == b or m == c:
                    continue
                px = V[m, 0] - ax
                py = V[m, 1] - ay
                s = (px * dx + py * dy) / ll
                if s <= 0.0 or s >= 1.0:
                    continue
                if abs(dx * py - dy * px) > eps * length:
                    continue
                dm = abs(s - 0.5)
                if dm < bestd:
                    bestd = dm
                    best = m
            if best >= 0:
                out[m_out, 0] = c
                out[m_out, 1] = a
                out[m_out, 2] = best
                out[m_out + 1, 0] = c
                out[m_out + 1, 1] = best
                out[m_out + 1, 2] = b
                m_out += 2
                n_split += 1
                done = True
        if not done:
            out[m_out, 0] = T[t, 0]
            out[m_out, 1] = T[t, 1]
            out[m_out, 2] = T[t, 2]
            m_out += 1
    return out[:m_out].copy(), n_split


@njit(cache=True)
def _seg_dist(px: float, py: float, ax: float, ay: float, bx: float, by: float) -> float:
    dx = bx - ax
    dy = by - ay
    ll = dx * dx + dy * dy
    t = 0.0
    if ll > 0.0:
        t = min(1.0, max(0.0, ((px - ax) * dx + (py - ay) * dy) / ll))
    ex = ax + t * dx - px
    ey = ay + t * dy - py
    d: float = np.sqrt(ex * ex + ey * ey)
    return d


@njit(cache=True)
def douglas_peucker_ring(P: np.ndarray, tol: float) -> np.ndarray:
    """Keep-mask of Douglas-Peucker on a closed ring ``P`` (n, 2), no repeated
    closing point: every dropped vertex is within ``tol`` of the kept chord
    (segment distance) that replaces it, so the two rings are within ``tol``
    of each other (Hausdorff)."""
    n = P.shape[0]
    keep = np.zeros(n, np.bool_)
    if n <= 3:
        keep[:] = True
        return keep
    # split the ring at vertex 0 and the vertex farthest from it
    f = 1
    best = -1.0
    for k in range(1, n):
        d = (P[k, 0] - P[0, 0]) ** 2 + (P[k, 1] - P[0, 1]) ** 2
        if d > best:
            best = d
            f = k
    keep[0] = True
    keep[f] = True
    stack = np.empty((2 * n + 4, 2), np.int64)
    stack[0, 0] = 0
    stack[0, 1] = f
    stack[1, 0] = f
    stack[1, 1] = n  # n stands for vertex 0 again
    top = 2
    while top > 0:
        top -= 1
        i = stack[top, 0]
        j = stack[top, 1]
        if j - i < 2:
            continue
        jj = j % n
        dmax = -1.0
        kmax = -1
        for k in range(i + 1, j):
            d = _seg_dist(P[k, 0], P[k, 1], P[i, 0], P[i, 1], P[jj, 0], P[jj, 1])
            if d > dmax:
                dmax = d
                kmax = k
        if dmax > tol:
            keep[kmax] = True
            stack[top, 0] = i
            stack[top, 1] = kmax
            stack[top + 1, 0] = kmax
            stack[top + 1, 1] = j
            top += 2
    return keep


@njit(cache=True)
def boundary_wedges(V: np.ndarray, T: np.ndarray, N: np.ndarray) -> tuple[np.ndarray, ...]:
    """Corners of the domain: one wedge per boundary vertex (per pinch side).

    Returns ``(vertex, prev, next, angle, fan_start, fan_tris)``: for wedge k,
    its vertex, the boundary neighbours before/after it (interior on the
    left of prev->vertex->next), the interior angle (radians) and the CSR
    list of the triangles of its fan.
    """
    F = T.shape[0]
    n_b = 0
    for t in range(F):
        for i in range(3):
            if N[t, i] < 0:
                n_b += 1
    wv = np.empty(n_b, np.int64)
    wp = np.empty(n_b, np.int64)
    wn = np.empty(n_b, np.int64)
    wa = np.empty(n_b, np.float64)
    fan_start = np.zeros(n_b + 1, np.int64)
    fan = np.empty(3 * F + n_b, np.int64)
    nf = 0
    k = 0
    for t0 in range(F):
        for i0 in range(3):
            if N[t0, i0] >= 0:
                continue
            # boundary edge b -> v (counter-clockwise in t0): walk v's fan.
            b = T[t0, (i0 + 1) % 3]
            v = T[t0, (i0 + 2) % 3]
            t = t0
            prev = b
            ang = 0.0
            fan_start[k] = nf
            w = -1
            for _ in range(F + 1):
                # in t: vertices prev, v, x counter-clockwise
                iv = 0
                for q in range(3):
                    if T[t, q] == v:
                        iv = q
                x = T[t, (iv + 1) % 3]
                ux = V[x, 0] - V[v, 0]
                uy = V[x, 1] - V[v, 1]
                px = V[prev, 0] - V[v, 0]
                py = V[prev, 1] - V[v, 1]
                ang += np.arctan2(ux * py - uy * px, ux * px + uy * py)
                fan[nf] = t
                nf += 1
                nb = N[t, (iv + 2) % 3]  # across edge (v, x)
                if nb < 0:
                    w = x
                    break
                t = nb
                prev = x
            wv[k] = v
            wp[k] = b
            wn[k] = w
            wa[k] = ang
            k += 1
    fan_start[k] = nf
    return wv, wp, wn, wa, fan_start, fan[:nf]


@njit(cache=True)
def build_grid(V: np.ndarray, T: np.ndarray, x0: float, y0: float, cs: float, nx: int, ny: int, pad: float) -> tuple[np.ndarray, ...]:
    """Uniform-grid bucket index of triangles (CSR ``start``/``items``)."""
    F = T.shape[0]
    counts = np.zeros(nx * ny + 1, np.int64)
    lo = np.empty((F, 4), np.int64)
    for t in range(F):
        xmin = min(V[T[t, 0], 0], V[T[t, 1], 0], V[T[t, 2], 0]) - pad
        xmax = max(V[T[t, 0], 0], V[T[t, 1], 0], V[T[t, 2], 0]) + pad
        ymin = min(V[T[t, 0], 1], V[T[t, 1], 1], V[T[t, 2], 1]) - pad
        ymax = max(V[T[t, 0], 1], V[T[t, 1], 1], V[T[t, 2], 1]) + pad
        i0 = max(0, min(nx - 1, int((xmin - x0) / cs)))
        i1 = max(0, min(nx - 1, int((xmax - x0) / cs)))
        j0 = max(0, min(ny - 1, int((ymin - y0) / cs)))
        j1 = max(0, min(ny - 1, int((ymax - y0) / cs)))
        lo[t, 0] = i0
        lo[t, 1] = i1
        lo[t, 2] = j0
        lo[t, 3] = j1
        for j in range(j0, j1 + 1):
            for i in range(i0, i1 + 1):
                counts[j * nx + i + 1] += 1
    start = np.cumsum(counts)
    fill = start[:-1].copy()
    items = np.empty(start[-1], np.int64)
    for t in range(F):
        for j in range(lo[t, 2], lo[t, 3] + 1):
            for i in range(lo[t, 0], lo[t, 1] + 1):
                c = j * nx + i
                items[fill[c]] = t
                fill[c] += 1
    return start, items


@njit(cache=True, inline="always")
def _in_tri(V: np.ndarray, T: np.ndarray, t: int, px: float, py: float, eps: float) -> bool:
    for e in range(3):
        a = T[t, e]
        b = T[t, (e + 1) % 3]
        dx = V[b, 0] - V[a, 0]
        dy = V[b, 1] - V[a, 1]
        o = dx * (py - V[a, 1]) - dy * (px - V[a, 0])
        if o < -eps * np.sqrt(dx * dx + dy * dy):
            return False
    return True


@njit(cache=True)
def locate(P: np.ndarray, V: np.ndarray, T: np.ndarray, x0: float, y0: float, cs: float,
           nx: int, ny: int, start: np.ndarray, items: np.ndarray, eps: float) -> np.ndarray:
    """(N,) triangle containing each point (closed, tolerance ``eps`` metres), -1 outside."""
    out = np.full(P.shape[0], -1, np.int64)
    for n in range(P.shape[0]):
        px = P[n, 0]
        py = P[n, 1]
        if not (np.isfinite(px) and np.isfinite(py)):
            continue
        fi = (px - x0) / cs
        fj = (py - y0) / cs
        if fi < 0.0 or fj < 0.0 or fi >= nx or fj >= ny:
            continue
        c = int(fj) * nx + int(fi)
        for k in range(start[c], start[c + 1]):
            t = items[k]
            if _in_tri(V, T, t, px, py, eps):
                out[n] = t
                break
    return out


@njit(cache=True)
def nudge_inside(P: np.ndarray, loc: np.ndarray, V: np.ndarray, T: np.ndarray, rel: float) -> np.ndarray:
    """Copy of P where points on (or within ``rel`` of) their triangle's border are
    moved a relative ``rel`` towards the triangle's centroid, so that they lie
    strictly inside it (makes straight walks free of degenerate starts)."""
    Q = P.copy()
    for n in range(P.shape[0]):
        t = loc[n]
        if t < 0:
            continue
        cx = (V[T[t, 0], 0] + V[T[t, 1], 0] + V[T[t, 2], 0]) / 3.0
        cy = (V[T[t, 0], 1] + V[T[t, 1], 1] + V[T[t, 2], 1]) / 3.0
        ax, ay = V[T[t, 0], 0], V[T[t, 0], 1]
        bx, by = V[T[t, 1], 0], V[T[t, 1], 1]
        qx, qy = V[T[t, 2], 0], V[T[t, 2], 1]
        area2 = _orient(ax, ay, bx, by, qx, qy)
        px, py = P[n, 0], P[n, 1]
        l0 = _orient(bx, by, qx, qy, px, py) / area2
        l1 = _orient(qx, qy, ax, ay, px, py) / area2
        l2 = _orient(ax, ay, bx, by, px, py) / area2
        m = min(l0, l1, l2)
        if m < rel:
            # move to the barycentric point with min coordinate = rel
            f = (rel - m) / (1.0 / 3.0 - m)
            Q[n, 0] = px + f * (cx - px)
            Q[n, 1] = py + f * (cy - py)
    return Q


@njit(cache=True)
def nearest_on_boundary(P: np.ndarray, V: np.ndarray, bedges: np.ndarray, btri: np.ndarray,
                        bcomp: np.ndarray, comp: np.ndarray, T: np.ndarray, rel: float) -> tuple[np.ndarray, ...]:
    """Closest boundary point of each point (restricted to island ``comp[n]``
    when ``comp[n] >= 0``), pulled a relative ``rel`` into the triangle of that
    boundary edge so it is strictly walkable. Returns (points, triangle)."""
    out = np.empty_like(P)
    tri = np.full(P.shape[0], -1, np.int64)
    for n in range(P.shape[0]):
        px = P[n, 0]
        py = P[n, 1]
        best = _INF
        bx = px
        by = py
        bt = -1
        for e in range(bedges.shape[0]):
            if comp[n] >= 0 and bcomp[e] != comp[n]:
                continue
            a = bedges[e, 0]
            b = bedges[e, 1]
            ax = V[a, 0]
            ay = V[a, 1]
            dx = V[b, 0] - ax
            dy = V[b, 1] - ay
            ll = dx * dx + dy * dy
            s = 0.0
            if ll > 0.0:
                s = ((px - ax) * dx + (py - ay) * dy) / ll
                s = min(1.0, max(0.0, s))
            qx = ax + s * dx
            qy = ay + s * dy
            d2 = (qx - px) ** 2 + (qy - py) ** 2
            if d2 < best:
                best = d2
                bx = qx
                by = qy
                bt = btri[e]
        if bt >= 0:
            cx = (V[T[bt, 0], 0] + V[T[bt, 1], 0] + V[T[bt, 2], 0]) / 3.0
            cy = (V[T[bt, 0], 1] + V[T[bt, 1], 1] + V[T[bt, 2], 1]) / 3.0
            bx = bx + rel * (cx - bx)
            by = by + rel * (cy - by)
        out[n, 0] = bx
        out[n, 1] = by
        tri[n] = bt
    return out, tri


# ------------------------------------------------------------------ visibility
@njit(cache=True)
def _walk_code(px: float, py: float, t: int, qx: float, qy: float, qv: int, tq: int,
               V: np.ndarray, T: np.ndarray, N: np.ndarray) -> int:
    """Straight walk from triangle ``t`` along the line p->q.

    Returns -1 on reaching the triangle ``tq`` (point target, ``qv < 0``) or
    any triangle incident to vertex ``qv``; else the border edge the segment
    leaves the domain through, coded ``3 * triangle + slot`` (-2 if the walk
    degenerated). Vertices exactly on the line count as left of it (a
    consistent symbolic perturbation), so the walk never cycles.
    """
    F = T.shape[0]
    for _ in range(F + 1):
        if qv >= 0:
            if T[t, 0] == qv or T[t, 1] == qv or T[t, 2] == qv:
                return -1
        elif t == tq:
            return -1
        s0 = _orient(px, py, qx, qy, V[T[t, 0], 0], V[T[t, 0], 1]) >= 0.0
        s1 = _orient(px, py, qx, qy, V[T[t, 1], 0], V[T[t, 1], 1]) >= 0.0
        s2 = _orient(px, py, qx, qy, V[T[t, 2], 0], V[T[t, 2], 1]) >= 0.0
        # forward exit edge: from a vertex right of the line to one left of it
        if (not s0) and s1:
            slot = 2
        elif (not s1) and s2:
            slot = 0
        elif (not s2) and s0:
            slot = 1
        else:
            return -2
        nb = N[t, slot]
        if nb < 0:
            return 3 * t + slot
        t = nb
    return -2


@njit(cache=True)
def _walk(px: float, py: float, t: int, qx: float, qy: float, qv: int, tq: int,
          V: np.ndarray, T: np.ndarray, N: np.ndarray) -> bool:
    ok: bool = _walk_code(px, py, t, qx, qy, qv, tq, V, T, N) == -1
    return ok


@njit(cache=True)
def _from_vertex_code(v: int, fan_start: np.ndarray, fan: np.ndarray, wedge: int,
                      qx: float, qy: float, qv: int, tq: int,
                      V: np.ndarray, T: np.ndarray, N: np.ndarray) -> int:
    """Walk from wedge corner ``v`` to q: -1 visible, -3 q lies outside the
    wedge at v (blocked at v itself), else the blocking code of :func:`_walk_code`."""
    px = V[v, 0]
    py = V[v, 1]
    for k in range(fan_start[wedge], fan_start[wedge + 1]):
        t = fan[k]
        iv = 0
        for q in range(3):
            if T[t, q] == v:
                iv = q
        b = T[t, (iv + 1) % 3]
        c = T[t, (iv + 2) % 3]
        if b == qv or c == qv or (qv < 0 and t == tq):
            return -1
        if _orient(px, py, qx, qy, V[b, 0], V[b, 1]) < 0.0 and _orient(px, py, qx, qy, V[c, 0], V[c, 1]) >= 0.0:
            nb = N[t, iv]
            if nb < 0:
                edge: int = 3 * t + iv
                return edge
            code: int = _walk_code(px, py, nb, qx, qy, qv, tq, V, T, N)
            return code
    return -3


@njit(cache=True)
def visible_from_vertex(v: int, fan_start: np.ndarray, fan: np.ndarray, wedge: int,
                        qx: float, qy: float, qv: int, tq: int,
                        V: np.ndarray, T: np.ndarray, N: np.ndarray) -> bool:
    """Whether the segment from wedge corner ``v`` to q stays in the domain."""
    ok: bool = _from_vertex_code(v, fan_start, fan, wedge, qx, qy, qv, tq, V, T, N) == -1
    return ok


@njit(cache=True, inline="always")
def _in_tri_pts(ax: float, ay: float, bx: float, by: float, cx: float, cy: float,
                px: float, py: float, tol: float) -> bool:
    o = _orient(ax, ay, bx, by, cx, cy)
    if o < 0.0:
        bx, by, cx, cy = cx, cy, bx, by
    return (
        _orient(ax, ay, bx, by, px, py) >= -tol
        and _orient(bx, by, cx, cy, px, py) >= -tol
        and _orient(cx, cy, ax, ay, px, py) >= -tol
    )


@njit(cache=True)
def corner_state(t: int, k: int, nv: np.ndarray, fan_start: np.ndarray, fan: np.ndarray,
                 wedge_of: np.ndarray, bverts: np.ndarray, V: np.ndarray, T: np.ndarray,
                 N: np.ndarray) -> np.int8:
    """Visibility of corner ``k`` from the interior of triangle ``t``:
    0 = from no interior point, 1 = from every interior point, 2 = mixed.

    0: the rays to the three triangle corners leave the domain through the
    same border edge (or the corner's own exterior wedge); that edge's
    shadow is convex, so it holds the whole triangle. 1: the three rays are
    clear and none of ``bverts`` (a few vertices of every border ring) lies
    in the closed hull of the corner and the triangle: with clear rays a
    border ring cannot cross the hull's boundary, so an obstacle inside the
    hull is a whole ring inside it.
    """
    v = nv[k]
    codes = np.empty(3, np.int64)
    for i in range(3):
        c = T[t, i]
        if c == v:
            codes[i] = -1
        else:
            codes[i] = _from_vertex_code(v, fan_start, fan, wedge_of[k], V[c, 0], V[c, 1], c, -1, V, T, N)
    if codes[0] >= -3 and codes[0] != -1 and codes[0] != -2 and codes[0] == codes[1] and codes[0] == codes[2]:
        return np.int8(0)
    if codes[0] != -1 or codes[1] != -1 or codes[2] != -1:
        return np.int8(2)
    a0, a1, a2 = T[t, 0], T[t, 1], T[t, 2]
    vx, vy = V[v, 0], V[v, 1]
    xs = (V[a0, 0], V[a1, 0], V[a2, 0])
    ys = (V[a0, 1], V[a1, 1], V[a2, 1])
    xmin = min(vx, xs[0], xs[1], xs[2])
    xmax = max(vx, xs[0], xs[1], xs[2])
    ymin = min(vy, ys[0], ys[1], ys[2])
    ymax = max(vy, ys[0], ys[1], ys[2])
    sc = max(xmax - xmin, ymax - ymin)
    tol = 1e-9 * sc * sc
    for j in range(bverts.shape[0]):
        q = bverts[j]
        if q == v or q == a0 or q == a1 or q == a2:
            continue
        px, py = V[q, 0], V[q, 1]
        if px < xmin - 1e-9 * sc or px > xmax + 1e-9 * sc or py < ymin - 1e-9 * sc or py > ymax + 1e-9 * sc:
            continue
        if (
            _in_tri_pts(vx, vy, xs[0], ys[0], xs[1], ys[1], px, py, tol)
            or _in_tri_pts(vx, vy, xs[1], ys[1], xs[2], ys[2], px, py, tol)
            or _in_tri_pts(vx, vy, xs[2], ys[2], xs[0], ys[0], px, py, tol)
        ):
            return np.int8(2)
    return np.int8(1)


@njit(cache=True)
def _sees(px: float, py: float, t: int, k: int, state: np.ndarray, use_state: bool,
          nv: np.ndarray, NP: np.ndarray, fan_start: np.ndarray, fan: np.ndarray,
          wedge_of: np.ndarray, bverts: np.ndarray, V: np.ndarray, T: np.ndarray,
          N: np.ndarray) -> bool:
    """Whether a point strictly inside triangle t sees corner k (lazily cached
    per-triangle classification, straight walk only when it is mixed)."""
    if use_state:
        st = state[t, k]
        if st < 0:
            st = corner_state(t, k, nv, fan_start, fan, wedge_of, bverts, V, T, N)
            state[t, k] = st
        if st == 0:
            return False
        if st == 1:
            return True
    ok: bool = _walk_code(px, py, t, NP[k, 0], NP[k, 1], nv[k], -1, V, T, N) == -1
    return ok


@njit(cache=True)
def _third(T: np.ndarray, t: int, x: int, y: int) -> int:
    for i in range(3):
        v = T[t, i]
        if v != x and v != y:
            return i
    return -1


@njit(cache=True)
def _expand(px: float, py: float, stack: np.ndarray, n0: int, V: np.ndarray, T: np.ndarray,
            N: np.ndarray, mark: np.ndarray, stamp: int, out: np.ndarray, n_out: int) -> tuple[np.ndarray, int]:
    """Triangular expansion: every vertex visible from p (closed visibility).

    ``stack[:n0]`` holds the initial windows ``(triangle, edge right, edge left,
    ray right, ray left)`` (vertex ids; "right"/"left" as seen from p). Each
    window is pushed through the triangle beyond its edge, split at the
    triangle's third vertex when that vertex is inside it, and stops at border
    edges. Zero-width windows are dropped: since every mesh vertex is a
    border vertex, seeing past a grazed vertex only matters when that vertex
    is a corner, which carries the path itself. Found vertices are appended
    to ``out`` (deduplicated with ``mark == stamp``); returns (stack, count).
    """
    top = n0
    while top > 0:
        top -= 1
        t = stack[top, 0]
        ea = stack[top, 1]
        eb = stack[top, 2]
        wr = stack[top, 3]
        wl = stack[top, 4]
        ic = _third(T, t, ea, eb)
        if ic < 0:
            continue
        c = T[t, ic]
        cx = V[c, 0]
        cy = V[c, 1]
        o_r = _orient(px, py, V[wr, 0], V[wr, 1], cx, cy)
        o_l = _orient(px, py, V[wl, 0], V[wl, 1], cx, cy)
        # up to two children: (edge right, edge left, ray right, ray left)
        k0 = -1
        k1 = -1
        if o_r >= 0.0 and o_l <= 0.0:
            if mark[c] != stamp:
                mark[c] = stamp
                out[n_out] = c
                n_out += 1
            if o_r > 0.0:
                k0 = 0  # edge (ea, c), window (wr, c)
            if o_l < 0.0:
                k1 = 1  # edge (c, eb), window (c, wl)
        elif o_r < 0.0:
            k1 = 2  # edge (c, eb), window unchanged
        else:
            k0 = 3  # edge (ea, c), window unchanged
        for kind in (k0, k1):
            if kind < 0:
                continue
            if kind == 0 or kind == 3:
                x = ea
                y = c
            else:
                x = c
                y = eb
            nb = N[t, _third(T, t, x, y)]
            if nb < 0:
                continue
            if top + 1 >= stack.shape[0]:
                bigger = np.empty((2 * stack.shape[0], 5), np.int64)
                bigger[: stack.shape[0]] = stack
                stack = bigger
            stack[top, 0] = nb
            stack[top, 1] = x
            stack[top, 2] = y
            if kind == 0:
                stack[top, 3] = wr
                stack[top, 4] = c
            elif kind == 1:
                stack[top, 3] = c
                stack[top, 4] = wl
            else:
                stack[top, 3] = wr
                stack[top, 4] = wl
            top += 1
    return stack, n_out


@njit(cache=True)
def visible_from_point(px: float, py: float, t0: int, V: np.ndarray, T: np.ndarray, N: np.ndarray,
                       stack: np.ndarray, mark: np.ndarray, stamp: int,
                       out: np.ndarray) -> tuple[np.ndarray, int]:
    """Vertices visible from p strictly inside triangle t0 (see :func:`_expand`)."""
    n0 = 0
    n_out = 0
    for i in range(3):
        a = T[t0, i]
        b = T[t0, (i + 1) % 3]
        if mark[a] != stamp:
            mark[a] = stamp
            out[n_out] = a
            n_out += 1
        nb = N[t0, (i + 2) % 3]
        if nb >= 0:
            stack[n0, 0] = nb
            stack[n0, 1] = a
            stack[n0, 2] = b
            stack[n0, 3] = a
            stack[n0, 4] = b
            n0 += 1
    return _expand(px, py, stack, n0, V, T, N, mark, stamp, out, n_out)


@njit(cache=True)
def visible_from_corner(v: int, fan_start: np.ndarray, fan: np.ndarray, wedge: int,
                        V: np.ndarray, T: np.ndarray, N: np.ndarray, stack: np.ndarray,
                        mark: np.ndarray, stamp: int, out: np.ndarray) -> tuple[np.ndarray, int]:
    """Vertices visible from corner v through its wedge (see :func:`_expand`)."""
    n0 = 0
    n_out = 0
    mark[v] = stamp
    for k in range(fan_start[wedge], fan_start[wedge + 1]):
        t = fan[k]
        iv = 0
        for q in range(3):
            if T[t, q] == v:
                iv = q
        b = T[t, (iv + 1) % 3]
        c = T[t, (iv + 2) % 3]
        for x in (b, c):
            if mark[x] != stamp:
                mark[x] = stamp
                out[n_out] = x
                n_out += 1
        nb = N[t, iv]
        if nb >= 0:
            if n0 + 1 >= stack.shape[0]:
                bigger = np.empty((2 * stack.shape[0], 5), np.int64)
                bigger[: stack.shape[0]] = stack
                stack = bigger
            stack[n0, 0] = nb
            stack[n0, 1] = b
            stack[n0, 2] = c
            stack[n0, 3] = b
            stack[n0, 4] = c
            n0 += 1
    return _expand(V[v, 0], V[v, 1], stack, n0, V, T, N, mark, stamp, out, n_out)


@njit(cache=True, inline="always")
def _tangent(sx: float, sy: float, k: int, NP: np.ndarray, NPrev: np.ndarray, NNext: np.ndarray) -> bool:
    # A taut path through corner k from s has both corner edges on one side of line s-k.
    ax = NP[k, 0]
    ay = NP[k, 1]
    o1 = _orient(sx, sy, ax, ay, NPrev[k, 0], NPrev[k, 1])
    o2 = _orient(sx, sy, ax, ay, NNext[k, 0], NNext[k, 1])
    tol = 1e-12 * ((ax - sx) ** 2 + (ay - sy) ** 2 + 1e-300)
    return not ((o1 > tol and o2 < -tol) or (o1 < -tol and o2 > tol))


@njit(cache=True)
def node_graph(nv: np.ndarray, NP: np.ndarray, NPrev: np.ndarray, NNext: np.ndarray,
               ncomp: np.ndarray, fan_start: np.ndarray, fan: np.ndarray, wedge_of: np.ndarray,
               vn_start: np.ndarray, vn: np.ndarray, use_expansion: bool,
               V: np.ndarray, T: np.ndarray, N: np.ndarray) -> tuple[np.ndarray, ...]:
    """Edges (i, j, length) of the reduced visibility graph over the nodes
    (pairs that see each other and are taut at both ends)."""
    R = nv.shape[0]
    cap = 1024
    ei = np.empty(cap, np.int64)
    ej = np.empty(cap, np.int64)
    ew = np.empty(cap, np.float64)
    m = 0
    stack = np.empty((4 * T.shape[0] + 16, 5), np.int64)
    mark = np.full(V.shape[0], -1, np.int64)
    out = np.empty(V.shape[0], np.int64)
    cand = np.empty(R, np.int64)
    for i in range(R):
        nc = 0
        if use_expansion:
            stack, n_vis = visible_from_corner(nv[i], fan_start, fan, wedge_of[i], V, T, N, stack,
                                               mark, i, out)
            for q in range(n_vis):
                x = out[q]
                for kk in range(vn_start[x], vn_start[x + 1]):
                    j = vn[kk]
                    if j > i:
                        cand[nc] = j
                        nc += 1
            # other wedges at the same (pinch) vertex
            for kk in range(vn_start[nv[i]], vn_start[nv[i] + 1]):
                j = vn[kk]
                if j > i:
                    cand[nc] = j
                    nc += 1
        else:
            for j in range(i + 1, R):
                if ncomp[i] != ncomp[j]:
                    continue
                if nv[i] == nv[j] or visible_from_vertex(nv[i], fan_start, fan, wedge_of[i], NP[j, 0],
                                                         NP[j, 1], nv[j], -1, V, T, N):
                    cand[nc] = j
                    nc += 1
        for q in range(nc):
            j = cand[q]
            if nv[i] != nv[j]:
                if not _tangent(NP[i, 0], NP[i, 1], j, NP, NPrev, NNext):
                    continue
                if not _tangent(NP[j, 0], NP[j, 1], i, NP, NPrev, NNext):
                    continue
            if m == cap:
                cap *= 2
                ei2 = np.empty(cap, np.int64)
                ej2 = np.empty(cap, np.int64)
                ew2 = np.empty(cap, np.float64)
                ei2[:m] = ei[:m]
                ej2[:m] = ej[:m]
                ew2[:m] = ew[:m]
                ei, ej, ew = ei2, ej2, ew2
            ei[m] = i
            ej[m] = j
            ew[m] = np.sqrt((NP[i, 0] - NP[j, 0]) ** 2 + (NP[i, 1] - NP[j, 1]) ** 2)
            m += 1
    return ei[:m], ej[:m], ew[:m]


@njit(cache=True)
def direct_visible(S: np.ndarray, TS: np.ndarray, G: np.ndarray, TG: np.ndarray,
                   V: np.ndarray, T: np.ndarray, N: np.ndarray) -> np.ndarray:
    """(N,) whether each start sees its goal (both located, strictly inside)."""
    out = np.zeros(S.shape[0], np.bool_)
    for n in range(S.shape[0]):
        if TS[n] < 0 or TG[n] < 0:
            continue
        out[n] = _walk(S[n, 0], S[n, 1], TS[n], G[n, 0], G[n, 1], -1, TG[n], V, T, N)
    return out


@njit(cache=True)
def goal_tables(G: np.ndarray, TG: np.ndarray, gcomp: np.ndarray, nv: np.ndarray, NP: np.ndarray,
                NPrev: np.ndarray, NNext: np.ndarray, ncomp: np.ndarray, D: np.ndarray,
                vn_start: np.ndarray, vn: np.ndarray, use_expansion: bool,
                state: np.ndarray, use_state: bool, fan_start: np.ndarray, fan: np.ndarray,
                wedge_of: np.ndarray, bverts: np.ndarray,
                V: np.ndarray, T: np.ndarray, N: np.ndarray) -> tuple[np.ndarray, ...]:
    """Per goal u and node a: ``dg[u, a]`` = shortest length a -> goal through a
    node b that sees the goal, and ``last[u, a]`` = that b (-1 if none)."""
    U = G.shape[0]
    R = nv.shape[0]
    dg = np.full((U, R), _INF)
    last = np.full((U, R), -1, np.int64)
    vis = np.empty(R, np.int64)
    vd = np.empty(R, np.float64)
    stack = np.empty((4 * T.shape[0] + 16, 5), np.int64)
    mark = np.full(V.shape[0], -1, np.int64)
    out = np.empty(V.shape[0], np.int64)
    for u in range(U):
        gx = G[u, 0]
        gy = G[u, 1]
        nvis = 0
        if use_expansion:
            # one triangular expansion from the goal (strictly inside its triangle)
            stack, n_out = visible_from_point(gx, gy, TG[u], V, T, N, stack, mark, u, out)
            for q in range(n_out):
                x = out[q]
                for kk in range(vn_start[x], vn_start[x + 1]):
                    b = vn[kk]
                    if _tangent(gx, gy, b, NP, NPrev, NNext):
                        vis[nvis] = b
                        vd[nvis] = np.sqrt((NP[b, 0] - gx) ** 2 + (NP[b, 1] - gy) ** 2)
                        nvis += 1
        else:
            for b in range(R):
                if ncomp[b] != gcomp[u]:
                    continue
                if not _tangent(gx, gy, b, NP, NPrev, NNext):
                    continue
                if _sees(gx, gy, TG[u], b, state, use_state, nv, NP, fan_start, fan, wedge_of,
                         bverts, V, T, N):
                    vis[nvis] = b
                    vd[nvis] = np.sqrt((NP[b, 0] - gx) ** 2 + (NP[b, 1] - gy) ** 2)
                    nvis += 1
        # D is symmetric: row b holds D[a, b] for all a (contiguous, vectorises).
        # Other islands are at D = inf and never win.
        for k in range(nvis):
            b = vis[k]
            w = vd[k]
            for a in range(R):
                c = D[b, a] + w
                if c < dg[u, a]:
                    dg[u, a] = c
                    last[u, a] = b
    return dg, last


@njit(cache=True)
def first_hops(S: np.ndarray, TS: np.ndarray, scomp: np.ndarray, gidx: np.ndarray,
               dg: np.ndarray, last: np.ndarray, nv: np.ndarray, NP: np.ndarray,
               NPrev: np.ndarray, NNext: np.ndarray, ncomp: np.ndarray,
               state: np.ndarray, use_state: bool, fan_start: np.ndarray, fan: np.ndarray,
               wedge_of: np.ndarray, bverts: np.ndarray,
               V: np.ndarray, T: np.ndarray, N: np.ndarray) -> tuple[np.ndarray, ...]:
    """For starts that do not see their goal: best first corner ``a`` (visible
    from s, minimising |s-a| + dg[a]), last corner ``b`` and total length."""
    M = S.shape[0]
    R = nv.shape[0]
    A = np.full(M, -1, np.int64)
    B = np.full(M, -1, np.int64)
    L = np.full(M, _INF)
    keys = np.empty(R, np.float64)
    cand = np.empty(R, np.int64)
    for n in range(M):
        if TS[n] < 0:
            continue
        sx = S[n, 0]
        sy = S[n, 1]
        u = gidx[n]
        nc = 0
        for a in range(R):
            if ncomp[a] != scomp[n]:
                continue
            d = dg[u, a]
            if d == _INF:
                continue
            if not _tangent(sx, sy, a, NP, NPrev, NNext):
                continue
            keys[nc] = np.sqrt((NP[a, 0] - sx) ** 2 + (NP[a, 1] - sy) ** 2) + d
            cand[nc] = a
            nc += 1
        if nc == 0:
            continue
        # cheapest candidate first; usually the first one or two are visible
        for _ in range(nc):
            kb = 0
            for k in range(1, nc):
                if keys[k] < keys[kb]:
                    kb = k
            if keys[kb] == _INF:
                break
            a = cand[kb]
            if _sees(sx, sy, TS[n], a, state, use_state, nv, NP, fan_start, fan, wedge_of,
                     bverts, V, T, N):
                A[n] = a
                B[n] = last[u, a]
                L[n] = keys[kb]
                break
            keys[kb] = _INF
    return A, B, L


@njit(cache=True)
def control_along(S: np.ndarray, G: np.ndarray, A: np.ndarray, B: np.ndarray, dist: np.ndarray,
                  NP: np.ndarray, nxt: np.ndarray) -> np.ndarray:
    """Point at arc length ``dist`` along s -> a -> ... -> b -> g (``A < 0``:
    straight s -> g), extrapolated past g along the last segment."""
    M = S.shape[0]
    out = np.empty((M, 2))
    for n in range(M):
        rem = dist[n]
        px = S[n, 0]
        py = S[n, 1]
        gx = G[n, 0]
        gy = G[n, 1]
        cur = A[n]
        dx = 0.0
        dy = 0.0
        done = False
        for _ in range(nxt.shape[0] + 2):
            if cur >= 0:
                qx = NP[cur, 0]
                qy = NP[cur, 1]
            else:
                qx = gx
                qy = gy
            sx = qx - px
            sy = qy - py
            seg = np.sqrt(sx * sx + sy * sy)
            if seg > 0.0:
                dx = sx / seg
                dy = sy / seg
                if seg >= rem:
                    out[n, 0] = px + dx * rem
                    out[n, 1] = py + dy * rem
                    done = True
                    break
                rem -= seg
            px = qx
            py = qy
            if cur < 0:
                break
            if cur == B[n]:
                cur = -1
            else:
                cur = nxt[cur, B[n]]
        if not done:
            out[n, 0] = gx + dx * rem
            out[n, 1] = gy + dy * rem
    return out
